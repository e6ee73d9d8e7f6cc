// Readers for the optical-flow datasets in their official directory layouts. Each lists the
// (image1, image2, ground truth) samples under a root directory; read_ground_truth() loads a
// sample's flow with its masks applied.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "vkflow/error.hpp"
#include "vkflow/io/flow_io.hpp"

namespace vkflow::io {

struct FlowSample {
  std::string name;  // unique within the dataset, e.g. "clean/alley_1/frame_0001"
  std::filesystem::path image1, image2;
  std::filesystem::path flow;  // .flo, KITTI .png or .pfm; empty when there is no ground truth
  // Optional masks (8-bit images, read as "pixel > 127"); empty when absent.
  std::filesystem::path invalid_mask;    // set pixels are excluded from the ground truth
  std::filesystem::path valid_mask;      // unset pixels are excluded (a fisheye image circle)
  std::filesystem::path occlusion_mask;  // informational (Sintel): set = occluded; not applied
};

// Every reader: kIo when the root (or a folder the layout requires) does not exist,
// kFormat when the layout holds no sample. Samples are sorted by name.

// MPI-Sintel: ROOT[/training]/{clean,final}/SCENE/frame_NNNN.png, flow/SCENE/frame_NNNN.flo for
// NNNN -> NNNN+1, invalid/ and occlusions/ masks beside. Consecutive frames of each scene; a
// pair whose .flo is missing (or the test split) has no ground truth. The invalid mask is
// attached only when `use_invalid_mask` (the RAFT authors' evaluation counts every pixel).
Result<std::vector<FlowSample>> sintel_samples(const std::filesystem::path& root,
                                               const std::string& pass,
                                               bool use_invalid_mask = false);

// KITTI 2015: ROOT[/training]/image_2/NNNNNN_10.png, _11.png, flow_occ (or flow_noc)/NNNNNN_10.png.
Result<std::vector<FlowSample>> kitti15_samples(const std::filesystem::path& root,
                                                bool non_occluded = false);

// FlyingChairs: ROOT[/data]/NNNNN_img1.ppm, NNNNN_img2.ppm, NNNNN_flow.flo (also the
// NNNNNNN-img0.ppm, -img1.ppm, -gt.flo naming). split: "" (all), "train" or "val", from
// FlyingChairs_train_val.txt (one line per sample in order: 1 train, 2 val) in ROOT or beside
// it; kIo when a split is asked for and the file is missing, kFormat when it does not match.
Result<std::vector<FlowSample>> chairs_samples(const std::filesystem::path& root,
                                               const std::string& split = "");

// FlyingThings3D: ROOT/frames_{cleanpass,finalpass}/{TRAIN,TEST}/{A,B,C}/NNNN/{left,right}/
// FFFF.png, ROOT/optical_flow/.../into_future/left/OpticalFlowIntoFuture_FFFF_L.pfm. into_future:
// frame F -> F+1 with F's future flow; into_past: F+1 -> F with F+1's past flow.
struct ThingsOptions {
  std::string pass = "clean";   // clean | final
  std::string split = "TRAIN";  // TRAIN | TEST
  bool into_future = true, into_past = false;
  std::string camera = "left";  // left | right
};
Result<std::vector<FlowSample>> things_samples(const std::filesystem::path& root,
                                               const ThingsOptions& options = {});

// HD1K: ROOT/hd1k_input/image_2/SSSSSS_FFFF.png, ROOT/hd1k_flow_gt/flow_occ/SSSSSS_FFFF.png
// (KITTI PNG) for FFFF -> FFFF+1 of sequence SSSSSS.
Result<std::vector<FlowSample>> hd1k_samples(const std::filesystem::path& root);

// SynWoodScape: ROOT/rgb_images/NAME.png (frame t), ROOT/previous_images/NAME.png (or
// NAME_prev.png, frame t-1), ROOT/optical_flow/raw_data/NAME.flo (or optical_flow/NAME.flo).
// The flow's direction is undocumented: `previous_to_current` makes image1 the previous frame
// (the default), otherwise the current one. Pixels outside the fisheye image circle are
// invalid when a mask exists: ROOT/masks/CAM.png for NAME ending in _CAM (FV, MVL, MVR, RV),
// or ROOT/masks/NAME.png.
Result<std::vector<FlowSample>> synwoodscape_samples(const std::filesystem::path& root,
                                                     bool previous_to_current = true);

// Middlebury: ROOT/other-data/SCENE/frame10.png, frame11.png with ROOT/other-gt-flow/SCENE/
// flow10.flo, or everything in ROOT/SCENE/.
Result<std::vector<FlowSample>> middlebury_samples(const std::filesystem::path& root);

// The output of `vkflow fisheye-convert`: every folder at or below ROOT holding img1.png,
// img2.png and flow.flo (valid.png, 255 = valid flow, applied when present) is a sample named
// by its path below ROOT.
Result<std::vector<FlowSample>> converted_samples(const std::filesystem::path& root);

// The names the tools use: sintel-clean, sintel-final, kitti15, kitti15-noc, chairs,
// chairs-train, chairs-val, things-clean, things-final, hd1k, synwoodscape, middlebury,
// fisheye-converted.
// kInvalidArgument for an unknown name.
Result<std::vector<FlowSample>> dataset_samples(const std::string& name,
                                                const std::filesystem::path& root);
const std::vector<std::string>& dataset_names();

// The sample's flow (by extension) with its invalid and valid masks applied. kInvalidArgument
// when the sample has no ground truth, kFormat when a mask's size differs from the flow's.
Result<FlowField> read_ground_truth(const FlowSample& sample);

}  // namespace vkflow::io
