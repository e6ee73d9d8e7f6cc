// Optical flow between two image files (PNG, JPEG, ...) written as a Middlebury .flo and a
// colour-coded PNG, with vkflow's io library for the files.
//   flow_files IMAGE1 IMAGE2 OUT_PREFIX [WEIGHTS]
#include <vkflow/io.hpp>
#include <vkflow/vkflow.hpp>

#include <cstdio>
#include <string>

namespace {

int report(const vkflow::Error& error) {
  std::fprintf(stderr, "flow_files: %s\n", error.message.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s IMAGE1 IMAGE2 OUT_PREFIX [WEIGHTS]\n", argv[0]);
    return 2;
  }
  const auto image1 = vkflow::io::read_image(argv[1]);
  if (!image1.ok()) return report(image1.error());
  const auto image2 = vkflow::io::read_image(argv[2]);
  if (!image2.ok()) return report(image2.error());

  auto engine =
      vkflow::Engine::create(std::filesystem::path(argc > 4 ? argv[4] : FLOW_FILES_WEIGHTS));
  if (!engine.ok()) return report(engine.error());
  auto session = (*engine)->create_session();
  if (!session.ok()) return report(session.error());
  auto view = [](const vkflow::io::Image& image) {
    return vkflow::ImageView{image.rgb.data(), image.width, image.height, 0,
                             vkflow::PixelFormat::kRgb8};
  };
  auto flow = (*session)->estimate(view(*image1), view(*image2));
  if (!flow.ok()) return report(flow.error());

  vkflow::io::FlowField field = vkflow::io::make_flow_field(flow->width, flow->height);
  field.uv = flow->uv;
  const std::string prefix = argv[3];
  if (auto s = vkflow::io::write_flo(prefix + ".flo", field); !s.ok()) return report(s.error());
  if (auto s = vkflow::io::write_png(prefix + "_color.png", vkflow::io::flow_to_color(field));
      !s.ok())
    return report(s.error());
  std::printf("wrote %s.flo and %s_color.png (%dx%d)\n", prefix.c_str(), prefix.c_str(),
              field.width, field.height);
  return 0;
}
