// `vkflow eval`: weights × datasets, each benchmark averaged by its own convention, printed in
// the layout of the paper's Table 2 and written as CSV and JSON.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/datasets.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/metrics.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

const OptionSpec kEvalOptions[] = {
    {"--dataset", OptionKind::kList, ""},    {"--root", OptionKind::kList, ""},
    {"--weights", OptionKind::kList, ""},    {"--iters", OptionKind::kValue, ""},
    {"--limit", OptionKind::kValue, ""},     {"--csv", OptionKind::kValue, ""},
    {"--json", OptionKind::kValue, ""},      {"--device", OptionKind::kValue, ""},
    {"--precision", OptionKind::kValue, ""}, {"--validation", OptionKind::kFlag, ""},
    {"--keep-going", OptionKind::kFlag, ""},
};

constexpr std::string_view kCsvExtension[] = {".csv"};
constexpr std::string_view kJsonExtension[] = {".json"};

// How a benchmark turns per-pixel errors into one number.
enum class Averaging {
  kPooledPixels,  // Sintel: every valid pixel of the set counts once
  kKitti,         // EPE: mean of per-image means; Fl-all: pooled over valid pixels
  kPerImage,      // the others: mean of per-image values
};

const char* averaging_name(Averaging averaging) {
  switch (averaging) {
    case Averaging::kPooledPixels:
      return "pooled over all valid pixels";
    case Averaging::kKitti:
      return "EPE: mean of per-image means; Fl-all: pooled over valid pixels";
    case Averaging::kPerImage:
      return "mean of per-image values";
  }
  return "?";
}

bool is_kitti(const std::string& dataset) {
  return dataset.rfind("kitti15", 0) == 0;
}

Averaging averaging_of(const std::string& dataset) {
  if (dataset.rfind("sintel", 0) == 0) return Averaging::kPooledPixels;
  if (is_kitti(dataset)) return Averaging::kKitti;
  return Averaging::kPerImage;
}

// The RAFT authors' evaluation iterations: 32 for Sintel and Middlebury, 24 otherwise.
int default_iterations(const std::string& dataset) {
  return dataset.rfind("sintel", 0) == 0 || dataset == "middlebury" ? 32 : 24;
}

struct SampleResult {
  std::string name;
  io::FlowMetrics metrics;
};

// A pair --keep-going left out of the averages, and why.
struct SkippedPair {
  std::string name, reason;
};

struct Score {
  std::string weights, weights_label, dataset, root;
  int iterations = 0;
  std::vector<SampleResult> samples;
  size_t skipped_without_gt = 0;
  io::FlowMetrics total;  // averaged by the dataset's convention
  std::vector<SkippedPair> skipped;
};

// Errors that belong to one pair's files (unreadable, truncated, malformed, mismatched or
// too large for the device): --keep-going skips the pair. Any other (the device lost or
// timed out, a validation message, a bug) ends the run, as it would the next pair too.
bool pair_specific(ErrorCode code) {
  return code == ErrorCode::kIo || code == ErrorCode::kFormat ||
         code == ErrorCode::kInvalidArgument || code == ErrorCode::kTooLarge ||
         code == ErrorCode::kUnsupported;
}

const char* error_kind(const Error& error) {
  return to_string(error.code);
}

void average(Score& score) {
  const Averaging averaging = averaging_of(score.dataset);
  double pixels = 0;
  io::FlowMetrics pooled, per_image;
  for (const auto& s : score.samples) {
    const auto n = static_cast<double>(s.metrics.valid_pixels);
    pixels += n;
    pooled.epe += s.metrics.epe * n;
    pooled.px1 += s.metrics.px1 * n;
    pooled.px3 += s.metrics.px3 * n;
    pooled.px5 += s.metrics.px5 * n;
    pooled.fl_all += s.metrics.fl_all * n;
    per_image.epe += s.metrics.epe;
    per_image.px1 += s.metrics.px1;
    per_image.px3 += s.metrics.px3;
    per_image.px5 += s.metrics.px5;
    per_image.fl_all += s.metrics.fl_all;
  }
  const double count = static_cast<double>(score.samples.size());
  if (count == 0 || pixels == 0) return;
  for (double* v : {&pooled.epe, &pooled.px1, &pooled.px3, &pooled.px5, &pooled.fl_all})
    *v /= pixels;
  for (double* v :
       {&per_image.epe, &per_image.px1, &per_image.px3, &per_image.px5, &per_image.fl_all})
    *v /= count;
  score.total = averaging == Averaging::kPooledPixels ? pooled : per_image;
  if (averaging == Averaging::kKitti) score.total.fl_all = pooled.fl_all;
  score.total.valid_pixels = static_cast<size_t>(pixels);
}

struct DatasetInput {
  std::string name;
  fs::path root;
  std::vector<io::FlowSample> samples;  // with ground truth only
  size_t without_gt = 0;
};

// Rows = weights, columns = datasets: EPE, and Fl-all (%) for KITTI.
void print_table(const std::vector<Score>& scores, const std::vector<DatasetInput>& datasets,
                 const std::vector<std::string>& weights_labels) {
  std::vector<std::string> headers;
  for (const auto& d : datasets) {
    headers.push_back(d.name + (is_kitti(d.name) ? " EPE" : ""));
    if (is_kitti(d.name)) headers.push_back(d.name + " Fl-all%");
  }
  size_t label_width = 7;
  for (const auto& w : weights_labels) label_width = std::max(label_width, w.size());
  std::printf("%-*s", static_cast<int>(label_width), "weights");
  for (const auto& h : headers)
    std::printf("  %*s", static_cast<int>(std::max<size_t>(8, h.size())), h.c_str());
  std::printf("\n");
  for (const auto& label : weights_labels) {
    std::printf("%-*s", static_cast<int>(label_width), label.c_str());
    size_t column = 0;
    for (const auto& d : datasets) {
      for (const auto& s : scores) {
        if (s.weights_label != label || s.dataset != d.name) continue;
        std::printf("  %*.3f", static_cast<int>(std::max<size_t>(8, headers[column].size())),
                    s.total.epe);
        if (is_kitti(d.name))
          std::printf("  %*.2f", static_cast<int>(std::max<size_t>(8, headers[column + 1].size())),
                      100 * s.total.fl_all);
      }
      column += is_kitti(d.name) ? 2 : 1;
    }
    std::printf("\n");
  }
}

// Written whole to a temporary file and renamed (io::write_file_bytes): a failed write never
// leaves a partial table where a good one was.
void write_text(const fs::path& path, const std::string& text) {
  unwrap(io::write_file_bytes(
      path, std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size())));
}

void write_csv(const fs::path& path, const std::vector<Score>& scores) {
  std::string text = "weights,dataset,samples,epe,px1,px3,px5,fl_all\n";
  char line[512];
  for (const auto& s : scores) {
    std::snprintf(line, sizeof line, "%s,%s,%zu,%.6f,%.6f,%.6f,%.6f,%.6f\n",
                  s.weights_label.c_str(), s.dataset.c_str(), s.samples.size(), s.total.epe,
                  s.total.px1, s.total.px3, s.total.px5, s.total.fl_all);
    text += line;
  }
  write_text(path, text);
}

nlohmann::json metrics_json(const io::FlowMetrics& m) {
  return {{"epe", m.epe}, {"px1", m.px1},       {"px3", m.px3},
          {"px5", m.px5}, {"fl_all", m.fl_all}, {"valid_pixels", m.valid_pixels}};
}

nlohmann::json skipped_json(const std::vector<SkippedPair>& skipped) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& pair : skipped) out.push_back({{"name", pair.name}, {"reason", pair.reason}});
  return out;
}

void write_json(const fs::path& path, const std::vector<Score>& scores) {
  nlohmann::json results = nlohmann::json::array();
  for (const auto& s : scores) {
    nlohmann::json per_sample = nlohmann::json::array();
    for (const auto& sample : s.samples) {
      nlohmann::json entry = metrics_json(sample.metrics);
      entry["name"] = sample.name;
      per_sample.push_back(std::move(entry));
    }
    nlohmann::json entry = metrics_json(s.total);
    entry.update({{"weights", s.weights},
                  {"weights_label", s.weights_label},
                  {"dataset", s.dataset},
                  {"root", s.root},
                  {"iterations", s.iterations},
                  {"averaging", averaging_name(averaging_of(s.dataset))},
                  {"samples", s.samples.size()},
                  {"skipped_without_ground_truth", s.skipped_without_gt},
                  {"skipped", skipped_json(s.skipped)},
                  {"per_sample", std::move(per_sample)}});
    results.push_back(std::move(entry));
  }
  write_text(path, nlohmann::json{{"results", results}}.dump(2) + "\n");
}

}  // namespace

int run_eval(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kEvalOptions);
  expect_positionals(args, {});
  const auto& names = args.list("--dataset");
  const auto& roots = args.list("--root");
  if (names.empty()) usage_error("give --dataset NAME [NAME ...]");
  if (roots.empty()) usage_error("give --root DIR (one per dataset, or one for all)");
  if (roots.size() != 1 && roots.size() != names.size())
    usage_error("give one --root per dataset (" + std::to_string(names.size()) +
                ") or a single one, got " + std::to_string(roots.size()));
  const auto iterations = args.integer("--iters", 1, 1000);
  const auto limit = args.integer("--limit", 1, 1 << 30);
  const bool keep_going = args.has("--keep-going");
  // The outputs are checked before anything is computed.
  if (const auto csv = args.value("--csv")) check_output_file("--csv", *csv, kCsvExtension);
  if (const auto json = args.value("--json")) check_output_file("--json", *json, kJsonExtension);

  // Every dataset is listed before the device is opened: a wrong root fails at once.
  std::vector<DatasetInput> datasets;
  for (size_t i = 0; i < names.size(); ++i) {
    const auto& known = io::dataset_names();
    if (std::find(known.begin(), known.end(), names[i]) == known.end()) {
      std::string list;
      for (const auto& n : known) list += (list.empty() ? "" : ", ") + n;
      usage_error("unknown dataset '" + names[i] + "' (known: " + list + ")");
    }
    DatasetInput input{names[i], roots.size() == 1 ? roots[0] : roots[i], {}, 0};
    for (auto& sample :
         unwrap_with(io::dataset_samples(input.name, input.root), "cannot read " + input.name)) {
      if (sample.flow.empty()) {
        ++input.without_gt;
      } else if (!limit || static_cast<int>(input.samples.size()) < *limit) {
        input.samples.push_back(std::move(sample));
      }
    }
    if (input.samples.empty())
      fail(ErrorCode::kFormat,
           input.name + " under " + input.root.string() + " has no sample with ground truth");
    datasets.push_back(std::move(input));
  }

  std::vector<fs::path> weights;
  for (const auto& w : args.list("--weights")) weights.emplace_back(w);
  if (weights.empty()) weights.push_back(resolve_weights(std::nullopt));
  std::vector<std::string> labels;
  // Rows are named by file stem, by the whole path where two stems coincide.
  for (const auto& w : weights) {
    const auto same_stem = std::count_if(weights.begin(), weights.end(),
                                         [&](const fs::path& o) { return o.stem() == w.stem(); });
    labels.push_back(same_stem > 1 ? w.string() : w.stem().string());
  }

  size_t total_pairs = 0;
  for (const auto& d : datasets) total_pairs += d.samples.size();
  Progress progress(total_pairs * weights.size(), "pairs", "pairs");
  size_t done = 0;
  std::vector<Score> scores;
  for (size_t w = 0; w < weights.size(); ++w) {
    EngineRequest request;
    request.weights = weights[w];
    request.device = args.value("--device").value_or("");
    if (const auto precision = args.choice("--precision", kPrecisions))
      request.precision = *parse_precision(*precision);
    request.validation = args.has("--validation");
    const auto engine = open_engine(request);
    for (const auto& dataset : datasets) {
      Score score{weights[w].string(),
                  labels[w],
                  dataset.name,
                  dataset.root.string(),
                  iterations.value_or(default_iterations(dataset.name)),
                  {},
                  dataset.without_gt,
                  {}};
      EstimateOptions estimate;
      estimate.iterations = score.iterations;
      if (is_kitti(dataset.name)) estimate.padding = PaddingMode::kKittiBottom;
      auto session = unwrap_with(engine->create_session(), "cannot create a session");
      for (const auto& sample : dataset.samples) {
        const auto start = std::chrono::steady_clock::now();
        // The pair's name leads any error, so a bad file is found without a search.
        const std::string pair = dataset.name + " pair " + sample.name;
        Result<SampleResult> result = capture([&] {
          const io::Image image1 = read_input_image(sample.image1);
          const io::Image image2 = read_input_image(sample.image2);
          check_same_size(image1, sample.image1.string(), image2, sample.image2.string());
          const io::FlowField gt =
              unwrap_with(io::read_ground_truth(sample), "cannot read the ground truth");
          const Flow flow = unwrap_with(
              session->estimate(view_of(image1), view_of(image2), estimate), "flow estimation");
          return SampleResult{sample.name, unwrap_with(io::evaluate_flow(to_flow_field(flow), gt),
                                                       "cannot evaluate it")};
        });
        char line[512];
        if (!result.ok()) {
          if (!keep_going || !pair_specific(result.error().code))
            fail(result.error().code, pair + ": " + result.error().message, result.error().hint);
          score.skipped.push_back({sample.name, result.error().message});
          std::snprintf(line, sizeof line, "[%zu/%zu] %s %s %s: skipped (%s)", done + 1,
                        total_pairs * weights.size(), score.weights_label.c_str(),
                        score.dataset.c_str(), sample.name.c_str(), error_kind(result.error()));
          progress.update(++done, line);
          continue;
        }
        std::snprintf(
            line, sizeof line, "[%zu/%zu] %s %s %s: EPE %.3f, Fl-all %.2f %% (%.1f s)", done + 1,
            total_pairs * weights.size(), score.weights_label.c_str(), score.dataset.c_str(),
            result->name.c_str(), result->metrics.epe, 100 * result->metrics.fl_all,
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
        progress.update(++done, line);
        score.samples.push_back(std::move(result).value());
      }
      average(score);
      scores.push_back(std::move(score));
    }
  }
  progress.finish();

  print_table(scores, datasets, labels);
  for (const auto& d : datasets) {
    size_t bad = 0;  // the most any weights skipped (a bad file fails for all of them)
    for (const auto& s : scores)
      if (s.dataset == d.name) bad = std::max(bad, s.skipped.size());
    std::printf("%s: %zu pairs (%zu without ground truth skipped%s), %d iterations, %s\n",
                d.name.c_str(), d.samples.size() - bad, d.without_gt,
                bad ? (", " + std::to_string(bad) + " bad skipped").c_str() : "",
                iterations.value_or(default_iterations(d.name)),
                averaging_name(averaging_of(d.name)));
  }
  if (const auto csv = args.value("--csv")) write_csv(*csv, scores);
  if (const auto json = args.value("--json")) write_json(*json, scores);
  // What --keep-going left out, after the table; the status says the table is incomplete.
  size_t skipped = 0;
  for (const auto& s : scores) skipped += s.skipped.size();
  if (skipped == 0) return kExitOk;
  std::fprintf(stderr, "vkflow eval: %zu pair(s) skipped, not in the averages:\n", skipped);
  for (const auto& s : scores)
    for (const auto& pair : s.skipped)
      std::fprintf(stderr, "  %s %s %s: %s\n", s.weights_label.c_str(), s.dataset.c_str(),
                   pair.name.c_str(), pair.reason.c_str());
  return kExitError;
}

}  // namespace vkflow::cli
