// Running one bench row: a fresh simulated camera on a manual clock (capture time is simulated,
// not waited), the probe captured, written, and scored against the simulator's truth.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "skyprobe/bench/report.hpp"
#include "skyprobe/bench/scenes.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "skyprobe/hdr/pipeline.hpp"

namespace skyprobe::bench {

struct RunSettings {
    int width_px = 5616;
    int height_px = 3744;
    TimingProfile timing = TimingProfile::paper();
    StrategyLimits limits;
    std::filesystem::path scratch_dir;  // probes are written here (timed), then removed
    bool keep_probes = false;
    double previous_probe_lead_s = 60.0;  // predictive plans from a probe taken this much earlier
};

SimRigConfig rig_for(const RunSettings& settings);

// The probe against the camera's truth on the probe's grid, at the probe's two motion references
// (probe.hpp): within the merge's sun region (kProbeSunRegionDeg around the sun at capture_start) the truth at
// sun_reference_time, the rest at sky_reference_time (compose_truth), so the disc, the sky and GHI are each scored at
// the moment the probe shows them. (The sun energy's 5 deg cone holds both: its outer ring is sky.)
// The sun's energy is scored against the truth sampled on the camera's CFA and developed in the
// probe's mode (developed_truth, composed the same way): sun_energy_err is what the merge and the
// strategy cost, sun_sampling_err what the Bayer sampling of the disc costs at this size.
SkyMetrics score_against_truth(const Probe& probe, const SimulatedCamera& camera);

// Production rows: capture_probe() with the strategy (predictive gets a `paper` probe taken
// previous_probe_lead_s earlier to plan from), merged with inverse-variance weights.
BenchRow run_production_row(const BenchScene& scene, const std::string& strategy, const RunSettings& settings);

// The hat-weighted (Debevec-style) reference: the bracket1 strategy driven frame by frame and the
// frames merged with MergeWeighting::hat, then developed like production (the pipeline has no
// merge-weighting option, so this row is assembled from the lower-level pieces).
BenchRow run_hat_row(const BenchScene& scene, const RunSettings& settings);

// Drives `strategy` on `camera` as the pipeline does, calling `on_frame` with each frame and its
// analysis. Returns the frame records, the strategy's flags and the camera-bound time.
struct DrivenCapture {
    std::vector<FrameRecord> frames;
    std::vector<std::string> flags;
    double analysis_ms = 0.0;
    double capture_s = 0.0;
};
DrivenCapture drive_strategy(SimulatedCamera& camera, const Calibration& calibration, const Site& site,
                             ExposureStrategy& strategy, const StrategyLimits& limits,
                             const std::function<void(const RawFrame&, const FrameAnalysis&)>& on_frame);

// Writes the frames `strategy` takes on `scene` as DNGs with the truth, calibration.json and
// scene.json (sun direction, reference times, frame list) into `dir`, for the peer tools
// (bench/peers.sh). truth.exr is composed as score_against_truth composes it, so `bench --score`
// scores every tool the same way: kProbeSunRegionDeg around the sun (as the half-size grid
// score_file uses sees it) from the scene at sun_reference_time (the shortest frame's middle), the rest at
// sky_reference_time (the first frame's middle); scene.json's sun is where it is at
// sun_reference_time. truth_sampled.exr is truth.exr sampled on the camera's CFA and developed half
// size (developed_truth), the sun energy's reference for every tool. Returns the number of frames.
int dump_frames(const BenchScene& scene, const std::string& strategy, const RunSettings& settings,
                const std::filesystem::path& dir);

}  // namespace skyprobe::bench
