// Optical flow from OpenCV code with vkflow: the program is written as for OpenCV's DIS, and
// switching to RAFT on Vulkan is the one line that makes `of`.
//
//   opencv_flow FRAME0 FRAME1 [WEIGHTS] [OUT.flo]
//
// Reads two images with OpenCV (BGR, as OpenCV gives them), computes the flow as a CV_32FC2
// Mat, prints its mean length, and writes it as a Middlebury .flo with vkflow::io if asked.
// WEIGHTS: a vkflow safetensors file; omitted or "", the default model.
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>

#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/opencv.hpp"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s FRAME0 FRAME1 [WEIGHTS] [OUT.flo]\n", argv[0]);
    return 2;
  }
  try {
    const cv::Mat frame0 = cv::imread(argv[1], cv::IMREAD_COLOR);
    const cv::Mat frame1 = cv::imread(argv[2], cv::IMREAD_COLOR);
    if (frame0.empty() || frame1.empty()) {
      std::fprintf(stderr, "cannot read %s or %s\n", argv[1], argv[2]);
      return 1;
    }
    const std::string weights = argc > 3 ? argv[3] : "";

    // With OpenCV's DIS (which takes grayscale frames) this line was:
    //   cv::Ptr<cv::DenseOpticalFlow> of = cv::DISOpticalFlow::create();
    cv::Ptr<cv::DenseOpticalFlow> of = vkflow::io::create_raft(weights);

    cv::Mat flow;  // CV_32FC2: (dx, dy) for each pixel of frame0
    of->calc(frame0, frame1, flow);
    of->collectGarbage();

    double length = 0;
    for (int y = 0; y < flow.rows; ++y)
      for (int x = 0; x < flow.cols; ++x) {
        const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
        length += std::hypot(f[0], f[1]);
      }
    std::printf("%dx%d flow, mean length %.3f px\n", flow.cols, flow.rows,
                length / double(flow.total()));

    if (argc > 4) {
      vkflow::io::FlowField field = vkflow::io::make_flow_field(flow.cols, flow.rows);
      for (int y = 0; y < flow.rows; ++y)
        for (int x = 0; x < flow.cols; ++x) {
          const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
          field.uv[2 * (size_t(y) * flow.cols + x)] = f[0];
          field.uv[2 * (size_t(y) * flow.cols + x) + 1] = f[1];
        }
      if (const auto written = vkflow::io::write_flo(argv[4], field); !written.ok()) {
        std::fprintf(stderr, "%s\n", written.error().message.c_str());
        return 1;
      }
    }
  } catch (const cv::Exception& e) {
    // vkflow's errors arrive as cv::Exception, as OpenCV's own do.
    std::fprintf(stderr, "%s\n", e.err.c_str());
    return 1;
  }
  return 0;
}
