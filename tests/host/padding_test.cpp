#include "vkflow/io/padding.hpp"

#include "host_test_util.hpp"
#include "support/test_support.hpp"

namespace vkflow::host {
namespace {

TEST(Padding, MatchesTheAuthorsInputPadder) {
  // Sintel 436×1024: 4 rows, split 2 / 2; no columns.
  EXPECT_EQ(compute_padding(436, 1024, 8, false), (Padding{2, 2, 0, 0}));
  // Odd amounts put the extra pixel at the bottom / right: 381 → 3 rows, 1241 → 7 columns.
  EXPECT_EQ(compute_padding(381, 1241, 8, false), (Padding{1, 2, 3, 4}));
  // KITTI 375×1242, KITTI mode: [pad_wd//2, pad_wd − pad_wd//2, 0, pad_ht].
  EXPECT_EQ(compute_padding(375, 1242, 8, true), (Padding{0, 1, 3, 3}));
  EXPECT_EQ(compute_padding(381, 1241, 8, true), (Padding{0, 3, 3, 4}));
  EXPECT_EQ(compute_padding(384, 512, 8, false), (Padding{}));
  EXPECT_EQ(compute_padding(0, 512, 8, false), (Padding{}));
  for (int n = 128; n < 200; ++n) {
    const Padding p = compute_padding(n, n + 3, 8, false);
    EXPECT_EQ((n + p.top + p.bottom) % 8, 0) << n;
    EXPECT_EQ((n + 3 + p.left + p.right) % 8, 0) << n;
    EXPECT_LE(p.bottom - p.top, 1);
    EXPECT_GE(p.bottom - p.top, 0);
  }
}

TEST(Padding, PadReplicatesEdgesAndCropUndoesIt) {
  Image image = make_image(2, 2);
  image.rgb = {1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4};
  auto padded = pad_image(image, Padding{1, 2, 1, 0});
  ASSERT_TRUE(padded.ok());
  ASSERT_EQ(padded->width, 3);
  ASSERT_EQ(padded->height, 5);
  auto at = [&](int x, int y) { return padded->rgb[(static_cast<size_t>(y) * 3 + x) * 3]; };
  EXPECT_EQ(at(0, 0), 1);  // corner replicates the top-left pixel
  EXPECT_EQ(at(2, 0), 2);
  EXPECT_EQ(at(1, 1), 1);
  EXPECT_EQ(at(2, 2), 4);
  EXPECT_EQ(at(0, 4), 3);

  const FlowField flow = vkflow::testing::asymmetric_flow(6, 5);
  FlowField big = make_flow_field(9, 8);
  const Padding pad{1, 2, 2, 1};
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 6; ++x) {
      const size_t src = static_cast<size_t>(y) * 6 + x;
      const size_t dst = static_cast<size_t>(y + 1) * 9 + x + 2;
      big.uv[2 * dst] = flow.uv[2 * src];
      big.uv[2 * dst + 1] = flow.uv[2 * src + 1];
      big.valid[dst] = flow.valid[src];
    }
  }
  auto cropped = crop_flow(big, pad);
  ASSERT_TRUE(cropped.ok());
  EXPECT_EQ(cropped->width, 6);
  EXPECT_EQ(cropped->height, 5);
  EXPECT_EQ(cropped->uv, flow.uv);
  EXPECT_EQ(cropped->valid, flow.valid);
}

TEST(Padding, BadArgumentsAreErrors) {
  EXPECT_EQ(crop_flow(make_flow_field(4, 4), Padding{2, 2, 0, 0}).error().code,
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(crop_flow(make_flow_field(4, 4), Padding{-1, 0, 0, 0}).error().code,
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(pad_image(make_image(2, 2), Padding{0, 0, -1, 0}).error().code,
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace vkflow::host
