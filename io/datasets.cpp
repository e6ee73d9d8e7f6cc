#include "vkflow/io/datasets.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <optional>

namespace vkflow::io {

namespace fs = std::filesystem;

namespace {

bool path_exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec);
}

bool is_dir(const fs::path& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

void require_dir(const fs::path& path, const std::string& what) {
  if (!is_dir(path)) fail(ErrorCode::kIo, what + ": no folder " + path.string());
}

// Sorted names of the entries of `dir` that are folders (or files when `files`).
std::vector<std::string> entries(const fs::path& dir, bool files) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const bool want = files ? entry.is_regular_file(ec) : entry.is_directory(ec);
    if (want) names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// ROOT/training when it exists (the official archives' top level), else ROOT itself.
fs::path training_dir(const fs::path& root) {
  return is_dir(root / "training") ? root / "training" : root;
}

std::vector<FlowSample> sorted_nonempty(std::vector<FlowSample> samples, const std::string& what,
                                        const fs::path& root) {
  if (samples.empty())
    fail(ErrorCode::kFormat,
         what + ": no samples under " + root.string() + " (layout not recognised)");
  std::sort(samples.begin(), samples.end(),
            [](const FlowSample& a, const FlowSample& b) { return a.name < b.name; });
  return samples;
}

// The integer in `name` between `prefix` and `suffix`, or nullopt.
std::optional<int> number_between(const std::string& name, const std::string& prefix,
                                  const std::string& suffix) {
  if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
      !ends_with(name, suffix))
    return std::nullopt;
  const std::string digits =
      name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
  if (digits.empty() || !std::all_of(digits.begin(), digits.end(), ::isdigit)) return std::nullopt;
  return std::stoi(digits);
}

std::string padded(int value, int width) {
  char text[32];
  std::snprintf(text, sizeof text, "%0*d", width, value);
  return text;
}

fs::path if_exists(const fs::path& path) {
  return path_exists(path) ? path : fs::path();
}

}  // namespace

Result<std::vector<FlowSample>> sintel_samples(const fs::path& root, const std::string& pass,
                                               bool use_invalid_mask) {
  return capture([&] {
    if (pass != "clean" && pass != "final")
      fail(ErrorCode::kInvalidArgument, "Sintel pass must be clean or final, got '" + pass + "'");
    const fs::path base = training_dir(root);
    require_dir(base / pass, "Sintel");
    std::vector<FlowSample> samples;
    for (const auto& scene : entries(base / pass, false)) {
      std::vector<int> frames;
      for (const auto& file : entries(base / pass / scene, true))
        if (const auto n = number_between(file, "frame_", ".png")) frames.push_back(*n);
      std::sort(frames.begin(), frames.end());
      for (size_t i = 0; i + 1 < frames.size(); ++i) {
        if (frames[i + 1] != frames[i] + 1) continue;
        const std::string stem = "frame_" + padded(frames[i], 4);
        FlowSample s;
        s.name = pass + "/" + scene + "/" + stem;
        s.image1 = base / pass / scene / (stem + ".png");
        s.image2 = base / pass / scene / ("frame_" + padded(frames[i + 1], 4) + ".png");
        s.flow = if_exists(base / "flow" / scene / (stem + ".flo"));
        s.occlusion_mask = if_exists(base / "occlusions" / scene / (stem + ".png"));
        if (use_invalid_mask)
          s.invalid_mask = if_exists(base / "invalid" / scene / (stem + ".png"));
        samples.push_back(std::move(s));
      }
    }
    return sorted_nonempty(std::move(samples), "Sintel " + pass, root);
  });
}

Result<std::vector<FlowSample>> kitti15_samples(const fs::path& root, bool non_occluded) {
  return capture([&] {
    const fs::path base = training_dir(root);
    require_dir(base / "image_2", "KITTI 2015");
    const fs::path flow_dir = base / (non_occluded ? "flow_noc" : "flow_occ");
    std::vector<FlowSample> samples;
    for (const auto& file : entries(base / "image_2", true)) {
      if (!ends_with(file, "_10.png")) continue;
      const std::string id = file.substr(0, file.size() - 7);
      FlowSample s;
      s.name = id;
      s.image1 = base / "image_2" / file;
      s.image2 = base / "image_2" / (id + "_11.png");
      if (!path_exists(s.image2)) continue;
      s.flow = if_exists(flow_dir / file);
      samples.push_back(std::move(s));
    }
    return sorted_nonempty(std::move(samples), "KITTI 2015", root);
  });
}

Result<std::vector<FlowSample>> chairs_samples(const fs::path& root, const std::string& split) {
  return capture([&] {
    if (!split.empty() && split != "train" && split != "val")
      fail(ErrorCode::kInvalidArgument,
           "FlyingChairs split must be train or val, got '" + split + "'");
    const fs::path data = is_dir(root / "data") ? root / "data" : root;
    require_dir(data, "FlyingChairs");
    std::vector<FlowSample> samples;
    for (const auto& file : entries(data, true)) {
      // The official names (00001_img1.ppm) and the 0-based ones (0000000-img0.ppm).
      for (const auto& [first, second, flow] : {std::tuple<std::string, std::string, std::string>{
                                                    "_img1.ppm", "_img2.ppm", "_flow.flo"},
                                                {"-img0.ppm", "-img1.ppm", "-gt.flo"}}) {
        if (!ends_with(file, first)) continue;
        const std::string id = file.substr(0, file.size() - first.size());
        FlowSample s;
        s.name = id;
        s.image1 = data / file;
        s.image2 = data / (id + second);
        s.flow = if_exists(data / (id + flow));
        if (path_exists(s.image2)) samples.push_back(std::move(s));
      }
    }
    samples = sorted_nonempty(std::move(samples), "FlyingChairs", root);
    if (split.empty()) return samples;

    fs::path split_file = root / "FlyingChairs_train_val.txt";
    if (!path_exists(split_file)) split_file = root.parent_path() / "FlyingChairs_train_val.txt";
    std::ifstream in(split_file);
    if (!in)
      fail(ErrorCode::kIo, "FlyingChairs split " + split + ": cannot read " + split_file.string());
    std::vector<int> labels;
    for (int label; in >> label;) labels.push_back(label);
    if (labels.size() != samples.size())
      fail(ErrorCode::kFormat, split_file.string() + " lists " + std::to_string(labels.size()) +
                                   " samples, the folder holds " + std::to_string(samples.size()));
    const int wanted = split == "train" ? 1 : 2;
    std::vector<FlowSample> chosen;
    for (size_t i = 0; i < samples.size(); ++i) {
      if (labels[i] != 1 && labels[i] != 2)
        fail(ErrorCode::kFormat, split_file.string() + ": line " + std::to_string(i + 1) +
                                     " is neither 1 (train) nor 2 (val)");
      if (labels[i] == wanted) chosen.push_back(samples[i]);
    }
    return sorted_nonempty(std::move(chosen), "FlyingChairs " + split, root);
  });
}

Result<std::vector<FlowSample>> things_samples(const fs::path& root, const ThingsOptions& options) {
  return capture([&] {
    if (options.pass != "clean" && options.pass != "final")
      fail(ErrorCode::kInvalidArgument, "FlyingThings3D pass must be clean or final");
    if (options.camera != "left" && options.camera != "right")
      fail(ErrorCode::kInvalidArgument, "FlyingThings3D camera must be left or right");
    const fs::path frames = root / ("frames_" + options.pass + "pass") / options.split;
    const fs::path flows = root / "optical_flow" / options.split;
    require_dir(frames, "FlyingThings3D");
    const std::string cam = options.camera == "left" ? "L" : "R";
    std::vector<FlowSample> samples;
    for (const auto& letter : entries(frames, false)) {
      for (const auto& sequence : entries(frames / letter, false)) {
        const fs::path image_dir = frames / letter / sequence / options.camera;
        std::vector<int> numbers;
        for (const auto& file : entries(image_dir, true))
          if (const auto n = number_between(file, "", ".png")) numbers.push_back(*n);
        std::sort(numbers.begin(), numbers.end());
        const fs::path flow_base = flows / letter / sequence;
        for (size_t i = 0; i + 1 < numbers.size(); ++i) {
          if (numbers[i + 1] != numbers[i] + 1) continue;
          const fs::path a = image_dir / (padded(numbers[i], 4) + ".png");
          const fs::path b = image_dir / (padded(numbers[i + 1], 4) + ".png");
          const std::string prefix = letter + "/" + sequence + "/" + options.camera + "/";
          if (options.into_future) {
            FlowSample s;
            s.name = prefix + padded(numbers[i], 4) + "_future";
            s.image1 = a;
            s.image2 = b;
            s.flow =
                if_exists(flow_base / "into_future" / options.camera /
                          ("OpticalFlowIntoFuture_" + padded(numbers[i], 4) + "_" + cam + ".pfm"));
            samples.push_back(std::move(s));
          }
          if (options.into_past) {
            FlowSample s;
            s.name = prefix + padded(numbers[i + 1], 4) + "_past";
            s.image1 = b;
            s.image2 = a;
            s.flow = if_exists(
                flow_base / "into_past" / options.camera /
                ("OpticalFlowIntoPast_" + padded(numbers[i + 1], 4) + "_" + cam + ".pfm"));
            samples.push_back(std::move(s));
          }
        }
      }
    }
    return sorted_nonempty(std::move(samples), "FlyingThings3D", root);
  });
}

Result<std::vector<FlowSample>> hd1k_samples(const fs::path& root) {
  return capture([&] {
    const fs::path images = root / "hd1k_input" / "image_2";
    require_dir(images, "HD1K");
    std::map<std::string, std::vector<int>> sequences;
    for (const auto& file : entries(images, true)) {
      if (file.size() != 15 || file[6] != '_' || !ends_with(file, ".png")) continue;
      if (const auto n = number_between(file.substr(7), "", ".png"))
        sequences[file.substr(0, 6)].push_back(*n);
    }
    std::vector<FlowSample> samples;
    for (auto& [sequence, numbers] : sequences) {
      std::sort(numbers.begin(), numbers.end());
      for (size_t i = 0; i + 1 < numbers.size(); ++i) {
        if (numbers[i + 1] != numbers[i] + 1) continue;
        const std::string stem = sequence + "_" + padded(numbers[i], 4);
        FlowSample s;
        s.name = stem;
        s.image1 = images / (stem + ".png");
        s.image2 = images / (sequence + "_" + padded(numbers[i + 1], 4) + ".png");
        s.flow = if_exists(root / "hd1k_flow_gt" / "flow_occ" / (stem + ".png"));
        samples.push_back(std::move(s));
      }
    }
    return sorted_nonempty(std::move(samples), "HD1K", root);
  });
}

Result<std::vector<FlowSample>> synwoodscape_samples(const fs::path& root,
                                                     bool previous_to_current) {
  return capture([&] {
    require_dir(root / "rgb_images", "SynWoodScape");
    require_dir(root / "previous_images", "SynWoodScape");
    std::vector<FlowSample> samples;
    for (const auto& file : entries(root / "rgb_images", true)) {
      const fs::path current = root / "rgb_images" / file;
      const std::string stem = current.stem().string();
      const std::string ext = current.extension().string();
      fs::path previous = if_exists(root / "previous_images" / file);
      if (previous.empty()) previous = if_exists(root / "previous_images" / (stem + "_prev" + ext));
      if (previous.empty()) continue;
      FlowSample s;
      s.name = stem;
      s.image1 = previous_to_current ? previous : current;
      s.image2 = previous_to_current ? current : previous;
      s.flow = if_exists(root / "optical_flow" / "raw_data" / (stem + ".flo"));
      if (s.flow.empty()) s.flow = if_exists(root / "optical_flow" / (stem + ".flo"));
      s.valid_mask = if_exists(root / "masks" / (stem + ".png"));
      if (const size_t underscore = stem.rfind('_');
          s.valid_mask.empty() && underscore != std::string::npos)
        s.valid_mask = if_exists(root / "masks" / (stem.substr(underscore + 1) + ".png"));
      samples.push_back(std::move(s));
    }
    return sorted_nonempty(std::move(samples), "SynWoodScape", root);
  });
}

Result<std::vector<FlowSample>> middlebury_samples(const fs::path& root) {
  return capture([&] {
    require_dir(root, "Middlebury");
    const bool official = is_dir(root / "other-data");
    const fs::path images = official ? root / "other-data" : root;
    std::vector<FlowSample> samples;
    for (const auto& scene : entries(images, false)) {
      FlowSample s;
      s.name = scene;
      s.image1 = images / scene / "frame10.png";
      s.image2 = images / scene / "frame11.png";
      if (!path_exists(s.image1) || !path_exists(s.image2)) continue;
      s.flow = if_exists((official ? root / "other-gt-flow" : root) / scene / "flow10.flo");
      samples.push_back(std::move(s));
    }
    return sorted_nonempty(std::move(samples), "Middlebury", root);
  });
}

Result<std::vector<FlowSample>> converted_samples(const fs::path& root) {
  return capture([&] {
    require_dir(root, "fisheye-converted set");
    std::vector<FlowSample> samples;
    std::error_code ec;
    const auto add = [&](const fs::path& dir) {
      if (!path_exists(dir / "img1.png") || !path_exists(dir / "img2.png") ||
          !path_exists(dir / "flow.flo"))
        return;
      FlowSample s;
      s.name = dir == root ? dir.filename().string() : fs::relative(dir, root, ec).generic_string();
      s.image1 = dir / "img1.png";
      s.image2 = dir / "img2.png";
      s.flow = dir / "flow.flo";
      s.valid_mask = if_exists(dir / "valid.png");
      samples.push_back(std::move(s));
    };
    add(root);
    for (const auto& entry : fs::recursive_directory_iterator(root, ec))
      if (entry.is_directory(ec)) add(entry.path());
    return sorted_nonempty(std::move(samples), "fisheye-converted set", root);
  });
}

const std::vector<std::string>& dataset_names() {
  static const std::vector<std::string> kNames = {
      "sintel-clean", "sintel-final", "kitti15",          "kitti15-noc",  "chairs",
      "chairs-train", "chairs-val",   "things-clean",     "things-final", "hd1k",
      "synwoodscape", "middlebury",   "fisheye-converted"};
  return kNames;
}

Result<std::vector<FlowSample>> dataset_samples(const std::string& name, const fs::path& root) {
  if (name == "sintel-clean") return sintel_samples(root, "clean");
  if (name == "sintel-final") return sintel_samples(root, "final");
  if (name == "kitti15") return kitti15_samples(root, false);
  if (name == "kitti15-noc") return kitti15_samples(root, true);
  if (name == "chairs") return chairs_samples(root, "");
  if (name == "chairs-train") return chairs_samples(root, "train");
  if (name == "chairs-val") return chairs_samples(root, "val");
  if (name == "things-clean" || name == "things-final") {
    ThingsOptions options;
    options.pass = name == "things-clean" ? "clean" : "final";
    return things_samples(root, options);
  }
  if (name == "hd1k") return hd1k_samples(root);
  if (name == "synwoodscape") return synwoodscape_samples(root, true);
  if (name == "middlebury") return middlebury_samples(root);
  if (name == "fisheye-converted") return converted_samples(root);
  std::string known;
  for (const auto& n : dataset_names()) known += (known.empty() ? "" : ", ") + n;
  return Error{ErrorCode::kInvalidArgument,
               "unknown dataset '" + name + "' (known: " + known + ")"};
}

namespace {

// Clears `flow.valid` where the mask is set (when `set_means_invalid`) or unset (otherwise).
void apply_mask(FlowField& flow, const fs::path& mask_path, bool set_means_invalid) {
  const cv::Mat mask = cv::imread(mask_path.string(), cv::IMREAD_GRAYSCALE);
  if (mask.empty()) fail(ErrorCode::kFormat, "cannot read mask " + mask_path.string());
  if (mask.cols != flow.width || mask.rows != flow.height)
    fail(ErrorCode::kFormat, "mask " + mask_path.string() + " is " + std::to_string(mask.cols) +
                                 "x" + std::to_string(mask.rows) + ", the flow " +
                                 std::to_string(flow.width) + "x" + std::to_string(flow.height));
  for (int y = 0; y < flow.height; ++y)
    for (int x = 0; x < flow.width; ++x) {
      const bool set = mask.at<uint8_t>(y, x) > 127;
      if (set == set_means_invalid) flow.valid[static_cast<size_t>(y) * flow.width + x] = 0;
    }
}

}  // namespace

Result<FlowField> read_ground_truth(const FlowSample& sample) {
  return capture([&] {
    if (sample.flow.empty())
      fail(ErrorCode::kInvalidArgument, "sample " + sample.name + " has no ground-truth flow");
    FlowField flow = unwrap(read_flow(sample.flow));
    if (!sample.invalid_mask.empty()) apply_mask(flow, sample.invalid_mask, true);
    if (!sample.valid_mask.empty()) apply_mask(flow, sample.valid_mask, false);
    return flow;
  });
}

}  // namespace vkflow::io
