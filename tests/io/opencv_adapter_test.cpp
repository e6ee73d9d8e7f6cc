// include/vkflow/io/opencv.hpp: cv::Mat inputs read in place, the CV_32FC2 output, and the
// cv::DenseOpticalFlow adapter, each against Session::estimate on the same pixels.
#include "vkflow/io/opencv.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include "api/api_fixtures.hpp"

namespace vkflow::io {
namespace {

using api_test::GoldenCase;

// Few iterations: the equalities below hold bit for bit at any count.
EstimateOptions short_run() {
  EstimateOptions o;
  o.iterations = 3;
  return o;
}

// A golden case's RGB bytes as the BGR Mat OpenCV would hold (a copy, channels swapped).
cv::Mat bgr_mat(const std::vector<uint8_t>& rgb, int width, int height) {
  cv::Mat m(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const uint8_t* p = &rgb[(size_t(y) * width + x) * 3];
      m.at<cv::Vec3b>(y, x) = cv::Vec3b(p[2], p[1], p[0]);
    }
  return m;
}

// The flow as interleaved floats, whatever the Mat's stride.
std::vector<float> values_of(const cv::Mat& flow) {
  EXPECT_EQ(flow.type(), CV_32FC2);
  std::vector<float> out;
  for (int y = 0; y < flow.rows; ++y) {
    const float* row = flow.ptr<float>(y);
    out.insert(out.end(), row, row + 2 * flow.cols);
  }
  return out;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return !a.empty() && a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

class OpenCvAdapter : public ::testing::Test {
 protected:
  void SetUp() override {
    VKFLOW_REQUIRE_GOLDEN();
    c_ = api_test::load_case("raft_small", 128, 160);
    engine_ = api_test::make_engine("raft_small");
    ASSERT_TRUE(engine_);
    auto s = engine_->create_session();
    ASSERT_TRUE(s.ok()) << s.error().message;
    session_ = std::move(*s);
  }
  std::vector<float> session_flow(const ImageView& a, const ImageView& b) {
    auto r = session_->estimate(a, b, short_run());
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? r->uv : std::vector<float>{};
  }
  GoldenCase c_;
  std::shared_ptr<Engine> engine_;
  std::unique_ptr<Session> session_;
};

// (a) A BGR Mat through the adapter = the RGB ImageView through Session::estimate.
TEST_F(OpenCvAdapter, BgrMatEqualsTheRgbImageView) {
  const std::vector<float> want = session_flow(c_.view1(), c_.view2());
  const cv::Mat a = bgr_mat(c_.image1, c_.width, c_.height);
  const cv::Mat b = bgr_mat(c_.image2, c_.width, c_.height);
  cv::Ptr<cv::DenseOpticalFlow> of = create_raft(engine_, short_run());
  cv::Mat flow;
  of->calc(a, b, flow);
  EXPECT_EQ(flow.rows, c_.height);
  EXPECT_EQ(flow.cols, c_.width);
  EXPECT_TRUE(bitwise_equal(values_of(flow), want));
  // calc_flow on the caller's session: the same.
  cv::Mat again;
  calc_flow(*session_, a, b, again, short_run());
  EXPECT_TRUE(bitwise_equal(values_of(again), want));
}

// (b) A ROI of a larger Mat (rows `step` apart, read in place) = the same pixels copied out;
// the flow may go into a ROI too.
TEST_F(OpenCvAdapter, RoiEqualsACopiedInput) {
  const cv::Mat a = bgr_mat(c_.image1, c_.width, c_.height);
  const cv::Mat b = bgr_mat(c_.image2, c_.width, c_.height);
  cv::Mat big_a(c_.height + 9, c_.width + 13, CV_8UC3, cv::Scalar(7, 200, 31));
  cv::Mat big_b(c_.height + 9, c_.width + 13, CV_8UC3, cv::Scalar(250, 3, 90));
  const cv::Rect where(5, 4, c_.width, c_.height);
  a.copyTo(big_a(where));
  b.copyTo(big_b(where));
  const cv::Mat roi_a = big_a(where), roi_b = big_b(where);
  ASSERT_FALSE(roi_a.isContinuous());
  // In place: the view points into the big Mat.
  EXPECT_EQ(image_view(roi_a).data, big_a.ptr<uint8_t>(4) + 5 * 3);
  EXPECT_EQ(image_view(roi_a).row_stride, big_a.step[0]);

  cv::Ptr<cv::DenseOpticalFlow> of = create_raft(engine_, short_run());
  cv::Mat copied_flow;
  of->calc(roi_a.clone(), roi_b.clone(), copied_flow);
  cv::Mat roi_flow;
  of->calc(roi_a, roi_b, roi_flow);
  EXPECT_TRUE(bitwise_equal(values_of(roi_flow), values_of(copied_flow)));

  cv::Mat big_flow(c_.height + 2, c_.width + 3, CV_32FC2, cv::Scalar(-5, -5));
  cv::Mat flow_roi = big_flow(cv::Rect(1, 2, c_.width, c_.height));
  of->calc(roi_a, roi_b, flow_roi);
  EXPECT_EQ(flow_roi.data, big_flow.ptr<uint8_t>(2) + 1 * 8) << "written in place";
  EXPECT_TRUE(bitwise_equal(values_of(flow_roi), values_of(copied_flow)));
  EXPECT_EQ(big_flow.at<cv::Vec2f>(0, 0), cv::Vec2f(-5, -5)) << "outside the ROI untouched";
}

// (c) CV_8UC1 = the three-channel picture with equal channels; CV_16UC1 / CV_16UC3 of n * 257 =
// their 8-bit versions.
TEST_F(OpenCvAdapter, GrayAndSixteenBitMatsEqualTheirEightBitColour) {
  const cv::Mat a = bgr_mat(c_.image1, c_.width, c_.height);
  const cv::Mat b = bgr_mat(c_.image2, c_.width, c_.height);
  cv::Mat gray_a, gray_b;
  cv::extractChannel(a, gray_a, 1);
  cv::extractChannel(b, gray_b, 1);
  cv::Mat three_a, three_b;
  cv::merge(std::vector<cv::Mat>{gray_a, gray_a, gray_a}, three_a);
  cv::merge(std::vector<cv::Mat>{gray_b, gray_b, gray_b}, three_b);

  cv::Ptr<cv::DenseOpticalFlow> of = create_raft(engine_, short_run());
  cv::Mat want_gray, got_gray;
  of->calc(three_a, three_b, want_gray);
  of->calc(gray_a, gray_b, got_gray);
  EXPECT_TRUE(bitwise_equal(values_of(got_gray), values_of(want_gray)));

  cv::Mat gray16_a, gray16_b, got_gray16;
  gray_a.convertTo(gray16_a, CV_16U, 257);
  gray_b.convertTo(gray16_b, CV_16U, 257);
  of->calc(gray16_a, gray16_b, got_gray16);
  EXPECT_TRUE(bitwise_equal(values_of(got_gray16), values_of(want_gray)));

  cv::Mat bgr16_a, bgr16_b, want_colour, got_bgr16;
  a.convertTo(bgr16_a, CV_16U, 257);
  b.convertTo(bgr16_b, CV_16U, 257);
  of->calc(a, b, want_colour);
  of->calc(bgr16_a, bgr16_b, got_bgr16);
  EXPECT_TRUE(bitwise_equal(values_of(got_bgr16), values_of(want_colour)));
}

// (d) Code written for cv::DISOpticalFlow runs unchanged on the adapter: the same function,
// given either cv::Ptr<cv::DenseOpticalFlow>, on the grayscale frames DIS takes.
cv::Mat flow_like_dis_users_do(const cv::Ptr<cv::DenseOpticalFlow>& of, const cv::Mat& gray0,
                               const cv::Mat& gray1) {
  cv::Mat flow;
  of->calc(gray0, gray1, flow);
  of->collectGarbage();
  return flow;
}

TEST_F(OpenCvAdapter, WorksThroughTheDenseOpticalFlowInterfaceAsDisDoes) {
  const cv::Mat a = bgr_mat(c_.image1, c_.width, c_.height);
  const cv::Mat b = bgr_mat(c_.image2, c_.width, c_.height);
  cv::Mat gray_a, gray_b;
  cv::extractChannel(a, gray_a, 1);
  cv::extractChannel(b, gray_b, 1);

  const cv::Mat dis = flow_like_dis_users_do(cv::DISOpticalFlow::create(), gray_a, gray_b);
  cv::Ptr<cv::DenseOpticalFlow> of = create_raft(engine_, short_run());
  const cv::Mat raft = flow_like_dis_users_do(of, gray_a, gray_b);
  EXPECT_EQ(raft.type(), dis.type());
  EXPECT_EQ(raft.size(), dis.size());
  // After collectGarbage the next calc works and gives the same flow.
  const cv::Mat again = flow_like_dis_users_do(of, gray_a, gray_b);
  EXPECT_TRUE(bitwise_equal(values_of(again), values_of(raft)));
  // And that flow is the session's on the gray ImageViews.
  EXPECT_TRUE(bitwise_equal(
      values_of(raft), session_flow({gray_a.data, c_.width, c_.height, 0, PixelFormat::kGray8},
                                    {gray_b.data, c_.width, c_.height, 0, PixelFormat::kGray8})));
}

// Errors throw cv::Exception with vkflow's message and OpenCV's codes.
TEST_F(OpenCvAdapter, ErrorsAreCvExceptions) {
  cv::Ptr<cv::DenseOpticalFlow> of = create_raft(engine_, short_run());
  // calc on `input` twice must throw with `code` and every fragment in its message.
  auto expect_error = [&](const cv::Mat& input, int code, std::vector<std::string> fragments) {
    cv::Mat flow;
    try {
      of->calc(input, input, flow);
      ADD_FAILURE() << "a " << input.cols << "x" << input.rows << " input of type " << input.type()
                    << " was accepted";
    } catch (const cv::Exception& e) {
      EXPECT_EQ(e.code, code);
      for (const auto& f : fragments) EXPECT_NE(e.err.find(f), std::string::npos) << e.err;
    }
  };
  expect_error(cv::Mat(64, 64, CV_8UC3, cv::Scalar::all(0)), cv::Error::StsBadArg,
               {"vkflow: ", "at least 128x128"});
  expect_error(cv::Mat(128, 128, CV_32FC3, cv::Scalar::all(0)), cv::Error::StsUnsupportedFormat,
               {"CV_32FC3"});
  EXPECT_THROW(create_raft("/nonexistent/weights.safetensors"), cv::Exception);
}

}  // namespace
}  // namespace vkflow::io
