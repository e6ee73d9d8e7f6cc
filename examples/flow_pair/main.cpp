// The smallest use of vkflow: optical flow between two image files.
//   flow_pair WEIGHTS IMAGE1 IMAGE2 [ITERATIONS]
#include <opencv2/imgcodecs.hpp>
#include <vkflow/vkflow.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s WEIGHTS IMAGE1 IMAGE2 [ITERATIONS]\n", argv[0]);
    return 2;
  }
  // OpenCV decodes to BGR, which vkflow takes as is.
  const cv::Mat image1 = cv::imread(argv[2], cv::IMREAD_COLOR);
  const cv::Mat image2 = cv::imread(argv[3], cv::IMREAD_COLOR);
  if (image1.empty() || image2.empty()) {
    std::fprintf(stderr, "cannot read the images\n");
    return 1;
  }
  auto engine = vkflow::Engine::create(std::filesystem::path(argv[1]));
  if (!engine.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", engine.error().message.c_str());
    return 1;
  }
  auto session = (*engine)->create_session();
  if (!session.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", session.error().message.c_str());
    return 1;
  }
  auto view = [](const cv::Mat& m) {
    return vkflow::ImageView{m.data, m.cols, m.rows, m.step[0], vkflow::PixelFormat::kBgr8};
  };
  vkflow::EstimateOptions options;
  if (argc > 4) options.iterations = std::atoi(argv[4]);
  auto flow = (*session)->estimate(view(image1), view(image2), options);
  if (!flow.ok()) {
    std::fprintf(stderr, "vkflow: %s\n", flow.error().message.c_str());
    return 1;
  }
  double sum_u = 0, sum_v = 0;
  for (size_t i = 0; i < flow->uv.size(); i += 2) {
    sum_u += flow->uv[i];
    sum_v += flow->uv[i + 1];
  }
  const double pixels = double(flow->uv.size() / 2);
  std::printf("vkflow %s on %s: %dx%d, mean flow (%.3f, %.3f) px\n", vkflow::version_string(),
              (*engine)->device().name.c_str(), flow->width, flow->height, sum_u / pixels,
              sum_v / pixels);
  return 0;
}
