// The dataset readers on small trees in each official layout, built here from generated files
// (and, where ../shared has them, links to real files).
#include "vkflow/io/datasets.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "io_test_util.hpp"
#include "support/test_support.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {
namespace {

namespace fs = std::filesystem;
using testing::ScratchDir;

// An empty file standing for an image (readers only list paths).
void touch(const fs::path& path) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << "x";
}

void write_field(const fs::path& path, const FlowField& flow) {
  fs::create_directories(path.parent_path());
  ASSERT_TRUE(write_flow(path, flow).ok()) << path;
}

// A gray mask: `set` pixels white, the others black.
void write_mask(const fs::path& path, int width, int height, const std::vector<int>& set) {
  fs::create_directories(path.parent_path());
  Image image = make_image(width, height);
  for (const int i : set) std::fill_n(image.rgb.begin() + 3 * i, 3, uint8_t{255});
  ASSERT_TRUE(write_png(path, image).ok());
}

std::vector<std::string> names_of(const std::vector<FlowSample>& samples) {
  std::vector<std::string> names;
  for (const auto& s : samples) names.push_back(s.name);
  return names;
}

TEST(Datasets, SintelPairsFramesWithTheirFlowAndMasks) {
  ScratchDir dir;
  const fs::path t = dir / "MPI-Sintel/training";
  for (const char* pass : {"clean", "final"})
    for (int f = 1; f <= 3; ++f)
      touch(t / pass / "alley_1" / ("frame_000" + std::to_string(f) + ".png"));
  write_field(t / "flow/alley_1/frame_0001.flo", testing::asymmetric_flow(4, 3));
  write_mask(t / "invalid/alley_1/frame_0001.png", 4, 3, {0, 5});
  write_mask(t / "occlusions/alley_1/frame_0001.png", 4, 3, {1});

  const auto samples = sintel_samples(dir / "MPI-Sintel", "final");
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  EXPECT_EQ(names_of(*samples),
            (std::vector<std::string>{"final/alley_1/frame_0001", "final/alley_1/frame_0002"}));
  const FlowSample& first = (*samples)[0];
  EXPECT_EQ(first.image1, t / "final/alley_1/frame_0001.png");
  EXPECT_EQ(first.image2, t / "final/alley_1/frame_0002.png");
  EXPECT_EQ(first.flow, t / "flow/alley_1/frame_0001.flo");
  EXPECT_EQ(first.occlusion_mask, t / "occlusions/alley_1/frame_0001.png");
  EXPECT_TRUE(first.invalid_mask.empty()) << "the RAFT evaluation counts every pixel";
  EXPECT_TRUE((*samples)[1].flow.empty()) << "2 -> 3 has no .flo here";

  // With the invalid mask, its white pixels drop out of the ground truth.
  const auto masked = sintel_samples(t, "clean", true);
  ASSERT_TRUE(masked.ok());
  const auto gt = read_ground_truth((*masked)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  const FlowField expected = testing::asymmetric_flow(4, 3);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(gt->valid[i], (i == 0 || i == 5) ? 0 : expected.valid[i]) << "pixel " << i;
    if (expected.valid[i]) {
      EXPECT_EQ(gt->uv[2 * i], expected.uv[2 * i]) << "pixel " << i;
    }
  }
  EXPECT_EQ(read_ground_truth((*masked)[1]).error().code, ErrorCode::kInvalidArgument);

  EXPECT_EQ(sintel_samples(t, "dark").error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(sintel_samples(dir / "nowhere", "clean").error().code, ErrorCode::kIo);
}

TEST(Datasets, KittiReadsTheRealPairInItsOfficialLayout) {
  VKFLOW_REQUIRE_SHARED("data/kitti15/training/flow_occ/000000_10.png");
  const fs::path root = testing::shared_dir() / "data/kitti15";
  const auto samples = kitti15_samples(root);
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  ASSERT_EQ(samples->size(), 1u);
  EXPECT_EQ((*samples)[0].name, "000000");
  EXPECT_EQ((*samples)[0].image2, root / "training/image_2/000000_11.png");
  const auto gt = read_ground_truth((*samples)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  EXPECT_EQ(gt->width, 1242);
  EXPECT_EQ(gt->height, 375);
  // flow_noc is absent from this tree: the pair is listed without ground truth.
  const auto noc = kitti15_samples(root, true);
  ASSERT_TRUE(noc.ok());
  EXPECT_TRUE((*noc)[0].flow.empty());
}

TEST(Datasets, ChairsBothNamingsAndTheSplitFile) {
  ScratchDir dir;
  for (const char* id : {"00001", "00002", "00003"}) {
    touch(dir / "FlyingChairs_release/data" / (std::string(id) + "_img1.ppm"));
    touch(dir / "FlyingChairs_release/data" / (std::string(id) + "_img2.ppm"));
    write_field(dir / "FlyingChairs_release/data" / (std::string(id) + "_flow.flo"),
                make_flow_field(2, 2));
  }
  std::ofstream(dir / "FlyingChairs_release/FlyingChairs_train_val.txt") << "1\n2\n1\n";
  const fs::path root = dir / "FlyingChairs_release";

  const auto all = chairs_samples(root);
  ASSERT_TRUE(all.ok()) << all.error().message;
  EXPECT_EQ(names_of(*all), (std::vector<std::string>{"00001", "00002", "00003"}));
  EXPECT_EQ((*all)[2].flow, root / "data/00003_flow.flo");
  EXPECT_EQ(names_of(*chairs_samples(root, "train")), (std::vector<std::string>{"00001", "00003"}));
  EXPECT_EQ(names_of(*chairs_samples(root, "val")), (std::vector<std::string>{"00002"}));

  std::ofstream(root / "FlyingChairs_train_val.txt") << "1\n2\n";
  EXPECT_EQ(chairs_samples(root, "val").error().code, ErrorCode::kFormat);
  std::ofstream(root / "FlyingChairs_train_val.txt") << "1\n3\n1\n";
  EXPECT_EQ(chairs_samples(root, "val").error().code, ErrorCode::kFormat);
  fs::remove(root / "FlyingChairs_train_val.txt");
  EXPECT_EQ(chairs_samples(root, "train").error().code, ErrorCode::kIo);
  EXPECT_EQ(chairs_samples(dir.path()).error().code, ErrorCode::kFormat) << "no samples";
}

TEST(Datasets, ChairsLinkedFromSharedData) {
  VKFLOW_REQUIRE_SHARED("data/chairs/0000001-gt.flo");
  ScratchDir dir;
  for (const char* file : {"0000001-img0.ppm", "0000001-img1.ppm", "0000001-gt.flo"})
    fs::create_symlink(testing::shared_dir() / "data/chairs" / file, dir / file);
  const auto samples = chairs_samples(dir.path());
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  ASSERT_EQ(samples->size(), 1u);
  const auto gt = read_ground_truth((*samples)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  EXPECT_EQ(gt->width, 512);
  EXPECT_EQ(gt->height, 384);
}

TEST(Datasets, ThingsFutureAndPastFlowsFromPfm) {
  ScratchDir dir;
  const fs::path root = dir / "FlyingThings3D";
  const fs::path frames = root / "frames_finalpass/TRAIN/A/0000/left";
  const fs::path flows = root / "optical_flow/TRAIN/A/0000";
  for (const char* f : {"0006.png", "0007.png", "0009.png"}) touch(frames / f);
  write_field(flows / "into_future/left/OpticalFlowIntoFuture_0006_L.pfm",
              testing::asymmetric_flow(3, 2));
  write_field(flows / "into_past/left/OpticalFlowIntoPast_0007_L.pfm", make_flow_field(3, 2));

  ThingsOptions options;
  options.pass = "final";
  options.into_past = true;
  const auto samples = things_samples(root, options);
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  // 0007 -> 0009 is not consecutive: no pair.
  ASSERT_EQ(names_of(*samples),
            (std::vector<std::string>{"A/0000/left/0006_future", "A/0000/left/0007_past"}));
  EXPECT_EQ((*samples)[0].image1, frames / "0006.png");
  EXPECT_EQ((*samples)[1].image1, frames / "0007.png") << "into_past runs backwards";
  EXPECT_EQ((*samples)[1].image2, frames / "0006.png");
  const auto gt = read_ground_truth((*samples)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  const FlowField expected = testing::asymmetric_flow(3, 2);
  for (int i = 0; i < 6; ++i)
    if (expected.valid[i]) {
      EXPECT_EQ(gt->uv[2 * i], expected.uv[2 * i]) << "pixel " << i;
    }

  EXPECT_EQ(things_samples(root).error().code, ErrorCode::kIo) << "no cleanpass folder";
}

TEST(Datasets, Hd1kSequencesWithKittiPngFlow) {
  ScratchDir dir;
  for (const char* f : {"000000_0000.png", "000000_0001.png", "000001_0005.png", "000001_0006.png"})
    touch(dir / "hd1k_input/image_2" / f);
  fs::create_directories(dir / "hd1k_flow_gt/flow_occ");
  ASSERT_TRUE(
      write_kitti_png(dir / "hd1k_flow_gt/flow_occ/000001_0005.png", testing::asymmetric_flow(5, 4))
          .ok());
  const auto samples = hd1k_samples(dir.path());
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  EXPECT_EQ(names_of(*samples), (std::vector<std::string>{"000000_0000", "000001_0005"}));
  EXPECT_TRUE((*samples)[0].flow.empty());
  EXPECT_EQ((*samples)[1].image2, dir / "hd1k_input/image_2/000001_0006.png");
  const auto gt = read_ground_truth((*samples)[1]);
  ASSERT_TRUE(gt.ok());
  EXPECT_EQ(gt->valid, testing::asymmetric_flow(5, 4).valid);
}

TEST(Datasets, SynWoodScapeDirectionAndImageCircleMask) {
  ScratchDir dir;
  touch(dir / "rgb_images/00012_FV.png");
  touch(dir / "previous_images/00012_FV_prev.png");
  touch(dir / "rgb_images/00013_RV.png");  // no previous frame: skipped
  write_field(dir / "optical_flow/raw_data/00012_FV.flo", make_flow_field(3, 3));
  write_mask(dir / "masks/FV.png", 3, 3, {1, 3, 4, 5, 7});  // the circle: a plus shape

  const auto forward = synwoodscape_samples(dir.path(), true);
  ASSERT_TRUE(forward.ok()) << forward.error().message;
  ASSERT_EQ(forward->size(), 1u);
  EXPECT_EQ((*forward)[0].image1, dir / "previous_images/00012_FV_prev.png");
  EXPECT_EQ((*forward)[0].image2, dir / "rgb_images/00012_FV.png");
  EXPECT_EQ((*forward)[0].valid_mask, dir / "masks/FV.png");
  const auto backward = synwoodscape_samples(dir.path(), false);
  ASSERT_TRUE(backward.ok());
  EXPECT_EQ((*backward)[0].image1, dir / "rgb_images/00012_FV.png");

  const auto gt = read_ground_truth((*forward)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  EXPECT_EQ(gt->valid, (std::vector<uint8_t>{0, 1, 0, 1, 1, 1, 0, 1, 0}));

  write_mask(dir / "masks/FV.png", 4, 3, {});
  EXPECT_EQ(read_ground_truth((*forward)[0]).error().code, ErrorCode::kFormat) << "mask size";
}

TEST(Datasets, MiddleburyOfficialAndFlatLayouts) {
  ScratchDir dir;
  for (const char* scene : {"Venus", "Grove2"}) {
    touch(dir / "official/other-data" / scene / "frame10.png");
    touch(dir / "official/other-data" / scene / "frame11.png");
  }
  write_field(dir / "official/other-gt-flow/Venus/flow10.flo", make_flow_field(2, 2));
  const auto official = middlebury_samples(dir / "official");
  ASSERT_TRUE(official.ok()) << official.error().message;
  EXPECT_EQ(names_of(*official), (std::vector<std::string>{"Grove2", "Venus"}));
  EXPECT_TRUE((*official)[0].flow.empty());
  EXPECT_EQ((*official)[1].flow, dir / "official/other-gt-flow/Venus/flow10.flo");

  VKFLOW_REQUIRE_SHARED("data/middlebury/Venus/flow10.flo");
  const auto flat = middlebury_samples(testing::shared_dir() / "data/middlebury");
  ASSERT_TRUE(flat.ok()) << flat.error().message;
  EXPECT_EQ(names_of(*flat),
            (std::vector<std::string>{"Dimetrodon", "Grove2", "RubberWhale", "Venus"}));
  const auto gt = read_ground_truth((*flat)[2]);
  ASSERT_TRUE(gt.ok());
  // Middlebury marks unknown pixels with values > 1e9; RubberWhale has 7244 of them.
  EXPECT_LT(std::count(gt->valid.begin(), gt->valid.end(), uint8_t{1}),
            static_cast<long>(gt->valid.size()));
}

TEST(Datasets, FisheyeConvertedSetsAreFoldersWithTheirValidMask) {
  ScratchDir dir;
  for (const char* sample : {"clean/alley_1/frame_0002", "clean/alley_1/frame_0001", "Venus"}) {
    touch(dir / "set" / sample / "img1.png");
    touch(dir / "set" / sample / "img2.png");
    write_field(dir / "set" / sample / "flow.flo", make_flow_field(3, 3));
  }
  write_mask(dir / "set/Venus/valid.png", 3, 3, {0, 4, 8});
  touch(dir / "set/half/img1.png");  // no second frame, no flow: not a sample
  const auto samples = dataset_samples("fisheye-converted", dir / "set");
  ASSERT_TRUE(samples.ok()) << samples.error().message;
  EXPECT_EQ(names_of(*samples), (std::vector<std::string>{"Venus", "clean/alley_1/frame_0001",
                                                          "clean/alley_1/frame_0002"}));
  const auto gt = read_ground_truth((*samples)[0]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  EXPECT_EQ(gt->valid, (std::vector<uint8_t>{1, 0, 0, 0, 1, 0, 0, 0, 1}));
  EXPECT_TRUE((*samples)[1].valid_mask.empty());

  // A single converted pair is its own set.
  const auto single = converted_samples(dir / "set/Venus");
  ASSERT_TRUE(single.ok()) << single.error().message;
  EXPECT_EQ(names_of(*single), (std::vector<std::string>{"Venus"}));
  EXPECT_EQ(converted_samples(dir / "set/half").error().code, ErrorCode::kFormat);
}

TEST(Datasets, NamesDispatchToTheReaders) {
  ScratchDir dir;
  touch(dir / "a/frame10.png");
  touch(dir / "a/frame11.png");
  const auto samples = dataset_samples("middlebury", dir.path());
  ASSERT_TRUE(samples.ok());
  EXPECT_EQ(samples->size(), 1u);
  const auto unknown = dataset_samples("imagenet", dir.path());
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.error().message.find("sintel-clean"), std::string::npos);
  for (const auto& name : dataset_names())
    EXPECT_NE(dataset_samples(name, dir / "missing").error().code, ErrorCode::kInvalidArgument)
        << name << " is listed but not dispatched";
}

}  // namespace
}  // namespace vkflow::io
