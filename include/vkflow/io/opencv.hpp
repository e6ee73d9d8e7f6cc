// vkflow from OpenCV code: cv::Mat in, CV_32FC2 flow out, and a cv::DenseOpticalFlow, so a
// program written against cv::DISOpticalFlow::create() switches by one line:
//
//   cv::Ptr<cv::DenseOpticalFlow> of = cv::DISOpticalFlow::create();  // before
//   cv::Ptr<cv::DenseOpticalFlow> of = vkflow::io::create_raft();      // after
//   of->calc(frame0, frame1, flow);  // flow: CV_32FC2, (dx, dy) per pixel
//
// Header-only and for OpenCV programs only (it includes OpenCV's headers; link opencv_core
// and opencv_video besides vkflow::io). The inputs are read where they are, rows `step`
// apart, so a ROI (submatrix) is never copied:
//   CV_8UC3   BGR, OpenCV's order (PixelFormat::kBgr8)
//   CV_8UC1   grayscale, used for R, G and B (kGray8; what DIS takes)
//   CV_16UC3  16-bit BGR (kBgr16), CV_16UC1 16-bit grayscale (kGray16): v / 257 in 8-bit units
// Errors follow OpenCV's convention: they throw cv::Exception whose err is vkflow's message
// ("vkflow: <code>: <message>") and whose code is cv::Error::StsBadArg for invalid arguments
// (a wrong type, size or stride), StsUnsupportedFormat for a Mat type vkflow does not read,
// and StsError otherwise.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <utility>

#include "vkflow/vkflow.hpp"

namespace vkflow::io {

// Throws the cv::Exception for a vkflow error (see above).
[[noreturn]] inline void throw_cv(const Error& error) {
  const int code =
      error.code == ErrorCode::kInvalidArgument ? cv::Error::StsBadArg : cv::Error::StsError;
  throw cv::Exception(code, std::string("vkflow: ") + to_string(error.code) + ": " + error.message,
                      "vkflow", __FILE__, __LINE__);
}
inline void throw_cv_if(const Status& status) {
  if (!status.ok()) throw_cv(status.error());
}

// The pixel format vkflow reads a Mat of `type` as; throws StsUnsupportedFormat for others.
inline PixelFormat pixel_format_of(int type) {
  switch (type) {
    case CV_8UC3:
      return PixelFormat::kBgr8;
    case CV_8UC1:
      return PixelFormat::kGray8;
    case CV_16UC3:
      return PixelFormat::kBgr16;
    case CV_16UC1:
      return PixelFormat::kGray16;
    default:
      throw cv::Exception(cv::Error::StsUnsupportedFormat,
                          "vkflow: a " + cv::typeToString(type) +
                              " image is not an input (CV_8UC3 BGR, CV_8UC1, CV_16UC3 BGR or "
                              "CV_16UC1)",
                          "vkflow", __FILE__, __LINE__);
  }
}

// A view of `image`'s pixels where they are (no copy). `image` must outlive the view.
inline ImageView image_view(const cv::Mat& image) {
  if (image.dims != 2 || image.empty())
    throw cv::Exception(cv::Error::StsBadArg, "vkflow: the input must be a non-empty 2-D image",
                        "vkflow", __FILE__, __LINE__);
  return {image.ptr<uint8_t>(), image.cols, image.rows, image.step[0],
          pixel_format_of(image.type())};
}

// `flow` made (or kept, if it already is) rows x cols CV_32FC2, and a view of it.
inline FlowView flow_view(cv::Mat& flow, int rows, int cols) {
  flow.create(rows, cols, CV_32FC2);
  return {flow.ptr<float>(), cols, rows, flow.step[0] / sizeof(float)};
}

// One pair through a session: the flow from image0 to image1 into `flow` (CV_32FC2, the
// inputs' size), written in place. Throws cv::Exception.
inline void calc_flow(Session& session, const cv::Mat& image0, const cv::Mat& image1, cv::Mat& flow,
                      const EstimateOptions& options = {}) {
  const ImageView a = image_view(image0), b = image_view(image1);
  throw_cv_if(session.estimate_into(a, b, options, flow_view(flow, a.height, a.width)));
}

// RAFT as a cv::DenseOpticalFlow. calc(I0, I1, flow) takes any of the input types above (the
// two of the same size) and writes CV_32FC2; a flow passed in is not used as a start (for
// RAFT's own warm start set EstimateOptions::warm_start). collectGarbage() frees the session's
// device buffers (the next calc makes them again); the engine and its weights stay.
class RaftOpticalFlow : public cv::DenseOpticalFlow {
 public:
  RaftOpticalFlow(std::shared_ptr<Engine> engine, EstimateOptions options)
      : engine_(std::move(engine)), options_(options) {}

  void calc(cv::InputArray I0, cv::InputArray I1, cv::InputOutputArray flow) override {
    const cv::Mat image0 = I0.getMat(), image1 = I1.getMat();
    if (!session_) {
      auto session = engine_->create_session();
      if (!session.ok()) throw_cv(session.error());
      session_ = std::move(*session);
    }
    // Straight into the caller's Mat when it is one (no copy of the result).
    if (flow.kind() == cv::_InputArray::MAT) {
      calc_flow(*session_, image0, image1, flow.getMatRef(), options_);
      return;
    }
    cv::Mat out;
    calc_flow(*session_, image0, image1, out, options_);
    out.copyTo(flow);
  }
  void collectGarbage() override { session_.reset(); }

  const EstimateOptions& options() const { return options_; }
  void set_options(const EstimateOptions& options) { options_ = options; }
  Engine& engine() const { return *engine_; }

 private:
  std::shared_ptr<Engine> engine_;
  EstimateOptions options_;
  std::unique_ptr<Session> session_;
};

// The adapter on an engine already made (several adapters may share one).
inline cv::Ptr<cv::DenseOpticalFlow> create_raft(std::shared_ptr<Engine> engine,
                                                 const EstimateOptions& options = {}) {
  if (!engine)
    throw cv::Exception(cv::Error::StsNullPtr, "vkflow: the engine is null", "vkflow", __FILE__,
                        __LINE__);
  return cv::makePtr<RaftOpticalFlow>(std::move(engine), options);
}
// The adapter on a new engine: `weights` a vkflow safetensors file (empty: the default model,
// Engine::default_weights_path). Throws cv::Exception if the engine cannot be made.
inline cv::Ptr<cv::DenseOpticalFlow> create_raft(const std::string& weights = {},
                                                 const EstimateOptions& options = {},
                                                 const EngineOptions& engine_options = {}) {
  auto engine = weights.empty() ? Engine::create(engine_options)
                                : Engine::create(std::filesystem::path(weights), engine_options);
  if (!engine.ok()) throw_cv(engine.error());
  return create_raft(std::move(*engine), options);
}

}  // namespace vkflow::io
