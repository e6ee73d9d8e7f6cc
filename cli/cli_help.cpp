#include <string_view>

#include "cli/cli_commands.hpp"

namespace vkflow::cli {

namespace {

constexpr const char* kOverview = R"(vkflow: dense optical flow (RAFT) on Vulkan

usage: vkflow COMMAND [ARGS]
  flow            estimate the flow between two images
  epe             score a flow file against a ground-truth flow file (EPE, Fl-all)
  viz             render a flow file as the Middlebury colour coding
  video           flow for every consecutive pair of a video, folder or glob
  devices         list the Vulkan devices
  bench           per-stage and per-iteration GPU latency of a model on this device
  warmup          compile every pipeline for an input size ahead of the first frame
  eval            evaluate weights on datasets (Table 2 layout, CSV, JSON)
  fisheye-convert a pinhole pair or data set as a fisheye camera sees it, with exact flow
  flow-direction  whether a flow file maps IMG1 to IMG2 or back, by warping error
  golden record   record the outputs of a model on given inputs (a regression baseline)
  golden check    re-run a recording on this device and compare
  help [COMMAND]  this text, or a command's options (also COMMAND --help)
  --version       print the version

Iterations: flow and video refine 12 times unless --iters says otherwise (RAFT's default at
inference); eval follows RAFT's published protocol per dataset (32 Sintel, 24 KITTI/Chairs).

Exit status: 0 success, 1 error (files, weights, device), 2 wrong command line,
3 golden check over the tolerance.
)";

constexpr const char* kFlow = R"(usage: vkflow flow IMG1 IMG2 -o OUT.flo [options]

Estimates the flow from IMG1 to IMG2 (u right, v down, in pixels). Both images must have
the same size, at least 128x128.

outputs (at least one):
  -o, --output OUT      flow file by extension: .flo (Middlebury), .pfm, or .png, which is
                        the KITTI 16-bit flow format (1/64 px steps, +-512 px), not a
                        picture: use --viz for one
  --kitti-png OUT.png   the flow as a KITTI 16-bit PNG, whatever -o is
  --viz OUT.png         Middlebury colour coding of the flow (PNG only)
  --figure OUT.png      2x2 figure: IMG1 | IMG2 over colour coding (with legend) | arrows
                        (PNG only)
  --gt FLOW             score the flow against the ground-truth flow file FLOW (.flo, .pfm,
                        KITTI .png) and print EPE, Fl-all and the <1/3/5 px shares
  --backward OUT        also the backward flow, IMG2 to IMG1, by extension as for -o (one
                        run for both directions: the feature encoder is shared)
  --consistency M.png   forward-backward consistency mask: white where
                        |f + b(p+f)|^2 < alpha (|f|^2 + |b(p+f)|^2) + beta, black where not
                        (occluded or mismatched) or where p + f(p) leaves the image; prints
                        the consistent share
options:
  --consistency-alpha A, --consistency-beta B
                        the check's thresholds (default 0.01 and 0.5 px^2, which also flag
                        wrong flow); 0.5 and 4 make it an occlusion mask
  --scale S             run the network on the pair resized by S (0.01 to 8; area averaging
                        when shrinking) and bring the flow back to the input's size
                        (bilinear, vectors rescaled): for inputs too large for the device
  --max-side N          the same, with the longer side brought down to N pixels (never
                        enlarged); not with --scale
  --weights W           vkflow .safetensors weights (default: $VKFLOW_WEIGHTS, then
                        <exe dir>/../share/vkflow/default.safetensors, then the source
                        tree's weights/default.safetensors). An official RAFT .pth or
                        a torchvision state dict is converted once with a Python that has
                        PyTorch ($VKFLOW_PYTHON, python3, /usr/bin/python3) and cached in
                        ~/.cache/vkflow; by hand: python3 -m weights.convert X.pth -o W
  --model large|small   fail unless the weights are of this architecture
  --iters N             refinement iterations, 1 to 1000 (default 12, RAFT's default at
                        inference; its benchmark protocol uses 24 KITTI/Chairs, 32 Sintel)
  --corr MODE           correlation: auto (default; the full volume when it fits the
                        device), volume, onthefly (less memory, for large images)
  --kitti               pad at the bottom only (KITTI evaluation) instead of centred
  --precision P         fp32 (default) or fp16: the correlation volume pyramid and the
                        encoders' activations kept as 16-bit floats (about a third less
                        device memory; arithmetic stays fp32), on devices with 16-bit storage
  --device N|UUID       Vulkan device by index or UUID (see `vkflow devices`;
                        $VKFLOW_DEVICE overrides)
  --timing              print per-stage GPU milliseconds and the total
  --warmup              run once before the timed run (pipeline compilation excluded)
  --memory-budget MIB   refuse device allocations past MIB mebibytes in all (weights
                        included): an error naming the budget instead of exhausting the
                        device
  --validation          enable the Vulkan validation layer (any message fails the run)
)";

constexpr const char* kEpe = R"(usage: vkflow epe FLOW GT [--valid MASK]

Scores the flow file FLOW against the ground-truth flow file GT and prints
  EPE      the mean end-point error |f - gt| in pixels
  Fl-all   KITTI's outlier rate: pixels with an error over 3 px and over 5 % of |gt|
  <1px, <3px, <5px  the share of pixels with an error below 1, 3, 5 px
  and how many pixels were scored.
Both files by extension: .flo, .pfm, .png (KITTI 16-bit). Only pixels valid in GT count
(KITTI's valid bit; .flo values over 1e9 and non-finite .pfm values are unknown).

options:
  --valid MASK          an image of GT's size; its black pixels are left out as well
)";

constexpr const char* kViz = R"(usage: vkflow viz FLOW -o OUT.png [--max-flow R]

Renders the flow file FLOW (.flo, .pfm or KITTI .png) as the Middlebury colour coding: hue is
the direction, saturation the length; zero flow is white, unknown pixels black.

options:
  -o, --output OUT.png  the picture (PNG only)
  --max-flow R          the length in pixels drawn at full saturation (default: the
                        largest valid vector of FLOW); longer vectors are dimmed
)";

constexpr const char* kDevices = R"(usage: vkflow devices [--json]

Lists the Vulkan devices: index, name, UUID, type, largest storage buffer and memory.

options:
  --json                one JSON object {"devices": [...]} instead, each device with index,
                        name, uuid, type (discrete-gpu, integrated-gpu, virtual-gpu, cpu,
                        other), is_cpu, api_version, driver_version (vendor-encoded) and
                        driver_version_text (read as VK_MAKE_VERSION), max_storage_buffer_bytes,
                        max_texel_buffer_elements, max_memory_allocation_bytes,
                        max_compute_shared_memory_bytes, subgroup_size, device_memory_bytes
                        (the largest device-local heap), timestamps_supported,
                        storage_16bit (what --precision fp16 needs), driver_name and
                        driver_info (Vulkan 1.2 devices; empty before) and memory_heaps
                        [{bytes, device_local}, ...] (every heap, in the device's order)
)";

constexpr const char* kGolden =
    R"(usage: vkflow golden record DIR [--weights W] [--inputs IMG1 IMG2 [IMG1 IMG2 ...]]
                            [--iters N] [--corr MODE] [--kitti] [--device D]
       vkflow golden check DIR [--tolerance T] [--device D] [--validation]

A regression harness for porting vkflow to a new device.

record: runs the model on the given image pairs (default: a deterministic synthetic pair
  generated in code at 128x160 and 130x197) and writes into DIR
    manifest.json              format, options, weights checksum, the recording's device
    weights.safetensors        a copy of the weights (DIR is self-contained)
    caseN_image1.png, _image2  the inputs, lossless
    caseN_flow_low.flo         the 1/8-resolution flow (padded grid)
    caseN_flow_full.flo        the full-resolution flow
check: re-runs every case with the recorded options on this device and prints the max and
  mean end-point difference |f - f_recorded| per output in pixels; exits with status 3
  when any max is over the tolerance (default 1e-3 px).
)";

constexpr const char* kVideo =
    R"(usage: vkflow video INPUT -o DIR [options]

Flow for every consecutive pair of frames. INPUT is a video file (anything OpenCV opens), a
folder of images (sorted by name) or a glob ('frames/*.png', quoted).

options:
  -o, --output DIR      output folder (created)
  --step N              use every N-th frame (flow between frames i and i+N)
  --flo                 write a .flo per pair (the default when no output is chosen)
  --png                 write a .png per pair, the colour coding
  --mp4 FILE            an MP4 of the 2x2 figure (frames, colour coding, arrows)
  --fps F               the MP4's frame rate (default: the input video's rate / --step,
                        10 for images)
  --codec FOURCC        the MP4's codec (default mp4v, which every OpenCV build writes;
                        avc1 where OpenCV's FFmpeg has an H.264 encoder); a codec MP4
                        cannot hold falls back to mp4v, with a warning
  --max-flow R          radius of full saturation for the colours (default: the first
                        pair's maximum, kept for the whole video so colours do not flicker)
  --warm-start          start each pair from the previous pair's flow, forward-splatted
  --iters N             refinement iterations per pair (default 12, as for `vkflow flow`)
  --weights W           weights, as for `vkflow flow`
  --corr MODE           auto, volume or onthefly
  --precision P         fp32 (default) or fp16, as for `vkflow flow`
  --device N|UUID       Vulkan device
  --validation          enable the Vulkan validation layer (any message fails the run)

Outputs are named after the pair's first frame for image files (frame_0016.png ->
DIR/flow_frame_0016.flo), by pair number for a video file (DIR/flow_000000.flo).
A progress bar with pairs/s and ETA on a terminal, one log line per pair otherwise. At the
end it prints pairs/s and the device allocations made after the first pair (0: buffers are
reused).
)";

constexpr const char* kEval =
    R"(usage: vkflow eval --dataset NAME [NAME ...] --root DIR [DIR ...] [options]

Evaluates one or more weight files on datasets in their official layouts and prints a table:
one row per weights file, per dataset the EPE (KITTI: also Fl-all, in %).

datasets: sintel-clean, sintel-final, kitti15 (flow_occ), kitti15-noc, chairs (all samples;
  chairs-val / chairs-train with FlyingChairs_train_val.txt), things-clean, things-final,
  hd1k, synwoodscape, middlebury, fisheye-converted (the output of `vkflow fisheye-convert`).
  One --root per dataset, or one for all.
averaging: sintel pools all valid pixels of the set; kitti15 averages per-image EPE and
  pools Fl-all over valid pixels; the others average per-image EPE.

options:
  --weights W [W ...]   weights files (default as for `vkflow flow`)
  --iters N             iterations for every dataset (default: RAFT's published protocol,
                        32 Sintel and Middlebury, 24 KITTI, Chairs and the others)
  --limit N             only the first N samples of each dataset
  --csv FILE            the table as CSV (weights,dataset,samples,epe,px1,px3,px5,fl_all)
  --json FILE           the table and every sample's numbers as JSON
  --keep-going          a pair whose files fail (unreadable, truncated, mismatched) is
                        reported, left out of the averages and listed at the end; the exit
                        status is then 1. Without it the first bad pair stops the run.
  --precision P         fp32 (default) or fp16, as for `vkflow flow`
  --device N|UUID       Vulkan device
  --validation          enable the Vulkan validation layer (any message fails the run)
)";

constexpr const char* kFisheyeConvert =
    R"(usage: vkflow fisheye-convert --camera CALIB.json [--size WxH]
                              [--pinhole-fov DEG | --pinhole fx,fy,cx,cy]
                              IMG1 IMG2 FLOW -o OUTDIR
       vkflow fisheye-convert --camera CALIB.json [...] --dataset NAME ROOT [--limit N] -o OUTDIR

Renders a pinhole pair as a fisheye camera with the same optical centre and axis would see
it, and computes its flow exactly: for a fisheye pixel p, the pinhole point x its ray hits
is moved by the pinhole flow (bilinear over valid neighbours, valid when they carry more than
half the weight) and projected back; the flow is the difference. Pixels whose ray misses the
pinhole image are black in both frames and invalid.

writes OUTDIR/img1.png, img2.png (8-bit RGB, bilinear), flow.flo (invalid pixels unknown),
valid.png (8-bit gray, 255 = valid flow) and mask.png (255 = sees the pinhole image).

options:
  --camera CALIB.json   WoodScape / SynWoodScape radial_poly calibration, or KITTI-360 MEI
                        parameters ("cam_params"); told apart by content
  --size WxH            output size (default: the calibration's); the calibration is resized
                        (k, cx, fx scale by W'/W; cy, fy by H'/H; aspect by the ratio)
  --pinhole-fov DEG     the pinhole camera's horizontal field of view, 0 < DEG < 180
                        (default 90): fx = fy = (W/2)/tan(DEG/2), centre ((W-1)/2, (H-1)/2)
  --pinhole fx,fy,cx,cy the pinhole intrinsics in pixels instead
  --dataset NAME ROOT   every sample with ground truth of sintel (both passes), middlebury,
                        chairs or kitti (KITTI 2015, flow_occ), written to OUTDIR/<sample name>/
  --limit N             with --dataset: only the first N samples
  -o, --output OUTDIR   output folder (created)
)";

constexpr const char* kFlowDirection = R"(usage: vkflow flow-direction IMG1 IMG2 FLOW

Decides whether FLOW maps IMG1 to IMG2 (forward: IMG1(p) ~ IMG2(p + f)) or IMG2 to IMG1
(backward: IMG2(p) ~ IMG1(p + f)) by the mean absolute warping error of each hypothesis over
the valid pixels whose target lies inside the image (0-255 scale, bilinear). Prints both and
the verdict: forward, backward, or undecided when they are within 5 % of each other.
)";

// Its own delimiter: the text quotes "total (GPU)", whose )" would end R"(...)".
constexpr const char* kBench = R"text(usage: vkflow bench [options]

Times the model on a generated textured pair: warm-up frames first (pipeline compilation,
recording, allocation), then timed frames. Prints the device, its limits, and per stage the
median, 90th percentile (nearest rank) and maximum of the GPU timestamps in milliseconds;
"iteration" pools every refinement iteration of every timed frame; "total (GPU)" sums the
stages of a frame and "frame (wall)" is the host's time per call, transfers included.

options:
  --size WxH            input size (default 1024x440, a KITTI-like frame)
  --weights W           vkflow .safetensors weights (default: the default model, as for flow)
  --model large|small   fail unless the weights are of this architecture
  --iters N             refinement iterations, 1 to 1000 (default 12)
  --corr MODE           auto (default), volume or onthefly
  --precision P         fp32 (default) or fp16, as for `vkflow flow`
  --warmup N            untimed frames first, 0 to 1000 (default 1)
  --repeats N           timed frames, 1 to 100000 (default 5)
  --device N|UUID       Vulkan device by index or UUID
  --memory-budget MIB   refuse device allocations past MIB mebibytes in all
  --json                one JSON object instead of the table: device (the object
                        `vkflow devices --json` prints for it), model, precision,
                        width, height, iterations, correlation, warmup, repeats,
                        stages.<label>, gpu_total and wall,
                        each as {median_ms, p90_ms, max_ms, samples}, and device_memory
                        {reserved_bytes, live_bytes, peak_live_bytes, allocations}: the
                        allocator's blocks and the bytes buffers use, model and session
)text";

constexpr const char* kWarmup = R"(usage: vkflow warmup [options]

Runs one throw-away frame of a generated pair at the given size, so
that every pipeline such a frame needs is created and compiled, then writes the pipeline
cache file. Prints the number of pipelines, the time taken and the cache file. Run it at
install time or on a device's first boot: drivers that compile when a pipeline is created
(NVIDIA, AMD) then load the file in every later process instead of compiling; lavapipe, which
compiles at a pipeline's first use, keeps its shader cache in MESA_SHADER_CACHE_DIR instead.
The cache folder is $VKFLOW_PIPELINE_CACHE_DIR, else $XDG_CACHE_HOME/vkflow, else
~/.cache/vkflow; VKFLOW_PIPELINE_CACHE=0 keeps nothing (every command honours both).

options:
  --size WxH            input size (default 1024x440)
  --weights W           vkflow .safetensors weights (default: the default model, as for flow)
  --model large|small   fail unless the weights are of this architecture
  --iters N             refinement iterations, 1 to 1000 (default 12)
  --corr MODE           auto (default), volume or onthefly: the pipelines differ
  --precision P         fp32 (default) or fp16: the pipelines differ
  --device N|UUID       Vulkan device by index or UUID
)";

}  // namespace

const char* help_text(std::string_view command) {
  if (command.empty() || command == "help") return kOverview;
  if (command == "flow") return kFlow;
  if (command == "epe") return kEpe;
  if (command == "viz") return kViz;
  if (command == "devices") return kDevices;
  if (command == "bench") return kBench;
  if (command == "warmup") return kWarmup;
  if (command == "golden") return kGolden;
  if (command == "video") return kVideo;
  if (command == "eval") return kEval;
  if (command == "fisheye-convert") return kFisheyeConvert;
  if (command == "flow-direction") return kFlowDirection;
  return nullptr;
}

}  // namespace vkflow::cli
