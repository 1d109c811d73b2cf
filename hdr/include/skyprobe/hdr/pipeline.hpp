// One probe end to end: run an exposure strategy on a camera, merge each frame as it arrives,
// develop the merged mosaic into a calibrated probe. The CLI (`skyprobe capture`), the daemon
// and the benchmark all capture through this one function.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

enum class DemosaicMode { half_size, full_size };

struct PipelineOptions {
    std::string strategy = "predictive";  // fixed | paper | predictive | bracket1 (1-stop reference)
    StrategyLimits limits;                // thresholds, max exposure, ISO, ...
    DemosaicMode demosaic = DemosaicMode::half_size;
    Site site;
    // The previous probe's planning summary (predictive); empty falls back to `paper`.
    std::optional<SkyRadianceSummary> previous;
};

// The merge's sun region (merge.hpp MergeOptions::sun_region), where the shortest frame wins motion
// disagreements: the disc's whole path during the bracket, centred on the sun at the capture's start,
// with half the disc, kSunRegionMarginDeg and the sun's fastest motion (15.05 deg/h) over
// kSunRegionBracketAllowanceS (the paper's 2004 timing takes ~50 s for seven frames). Within it a
// probe shows sun_reference_time (probe.hpp), beyond it sky_reference_time. A longer bracket only
// loses the sun rule at the far end of the disc's path.
inline constexpr double kSunRegionBracketAllowanceS = 100.0;
inline constexpr double kMergeSunRegionMarginDeg = kSunRegionMarginDeg + 15.05 / 3600.0 * kSunRegionBracketAllowanceS;
inline constexpr double kProbeSunRegionDeg = 0.265 + kMergeSunRegionMarginDeg;

struct MergedMosaic;

// The middle of the frame with the smallest exposure factor (the earliest of equals), the only one
// that can see the disc. Throws std::invalid_argument for no frames.
UtcTime shortest_frame_middle(const std::vector<FrameRecord>& frames);

// Sets m.sky_reference_time and m.sun_reference_time (probe.hpp) from m.frames (not empty: throws
// std::invalid_argument) and the moments the merge measured. `sun_in_view`: the site is known and the
// sun was above the horizon at the capture's start (else there is no disc to see).
void set_reference_times(ProbeMetadata& m, const MergedMosaic& mosaic, bool sun_in_view);

struct StageTimings {
    double analysis_ms = 0.0;
    double merge_ms = 0.0;
    double demosaic_ms = 0.0;  // includes calibration (vignetting, ND matrix, absolute scale)
    double write_ms = 0.0;     // filled by whoever writes the EXR
};

struct PipelineResult {
    Probe probe;
    SkyRadianceSummary summary;  // for the next probe's plan
    StageTimings cpu;
    double capture_s = 0.0;  // camera-bound: from the first frame's start to the last frame's end, camera clock
};

// Throws CameraError when the camera fails (the probe is abandoned: nothing is returned).
PipelineResult capture_probe(Camera& camera, const Calibration& calibration, const PipelineOptions& options,
                             Clock& clock);

// Frames already taken (raw files from disk, `skyprobe merge`): the same analysis, merge, flags,
// develop and planning summary as capture_probe, without a strategy (options.strategy is ignored;
// the probe's strategy is "merge"). `next_frame` hands over one frame at a time, empty when done, so
// only one is held in memory. Throws std::invalid_argument for a frame the merge refuses (size,
// CFA, settings), with the frame's index; callers add the file name. Without a known site
// (site_known false) no sun position is computed and the probe is flagged "site_unknown".
using FrameSource = std::function<std::optional<RawFrame>()>;
PipelineResult merge_probe(const FrameSource& next_frame, const Calibration& calibration,
                           const PipelineOptions& options, bool site_known = true);

}  // namespace skyprobe
