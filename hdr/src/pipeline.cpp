// One probe end to end. The frames are merged as they arrive, so right after the last one only the
// finish, the demosaic and the summary remain; the camera's time (lag, exposure, transfer) is
// measured on its own clock from the frames' timestamps, and our CPU stages on steady_clock.
#include "skyprobe/hdr/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include <spdlog/spdlog.h>

#include "skyprobe/capture/probe_flag.hpp"
#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/planning_summary.hpp"
#include "skyprobe/hdr/merge.hpp"

#ifndef SKYPROBE_VERSION_STRING
#error "SKYPROBE_VERSION_STRING must be defined by the build (hdr/CMakeLists.txt)"
#endif

namespace skyprobe {

namespace {

// Accumulates the wall time of CPU-bound stages (the camera never runs inside one).
class StageTimer {
public:
    explicit StageTimer(double& total_ms) : total_ms_(total_ms), start_(std::chrono::steady_clock::now()) {}
    ~StageTimer() {
        total_ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
    }
    StageTimer(const StageTimer&) = delete;
    StageTimer& operator=(const StageTimer&) = delete;

private:
    double& total_ms_;
    std::chrono::steady_clock::time_point start_;
};


void check_geometry(const CameraCapabilities& caps, const Calibration& calibration) {
    if (caps.width_px != calibration.width_px || caps.height_px != calibration.height_px) {
        throw std::invalid_argument("capture_probe: calibration '" + calibration.id + "' is for " +
                                    std::to_string(calibration.width_px) + "x" + std::to_string(calibration.height_px) +
                                    " frames, the camera delivers " + std::to_string(caps.width_px) + "x" +
                                    std::to_string(caps.height_px));
    }
}

// Pixels saturated in every frame near the sun (its disc plus a degree, at least two pixels), and
// elsewhere. The strategy's tolerance keeps a few hot pixels from forcing frames, but on a small
// sensor the whole solar disc is only a few pixels: the merged mosaic says for sure.
struct SaturationSplit {
    std::uint64_t near_sun = 0;
    std::uint64_t elsewhere = 0;
};

SaturationSplit split_saturated(const MergedMosaic& mosaic, const Calibration& calibration, const SunPosition& sun) {
    SaturationSplit split;
    split.elsewhere = mosaic.saturated_all_pixels;
    if (mosaic.saturated_all_pixels == 0 || sun.elevation_deg < -1.0) return split;
    const auto pos = calibration.pixel_of_direction({sun.azimuth_deg, std::max(0.0, sun.elevation_deg)});
    if (!pos) return split;
    const double radius_px = std::max(2.0, calibration.fisheye.radius_px * (0.265 + 1.0) / 90.0);
    const int x0 = std::max(0, static_cast<int>(std::floor((*pos)[0] - radius_px)));
    const int x1 = std::min(mosaic.width_px - 1, static_cast<int>(std::ceil((*pos)[0] + radius_px)));
    const int y0 = std::max(0, static_cast<int>(std::floor((*pos)[1] - radius_px)));
    const int y1 = std::min(mosaic.height_px - 1, static_cast<int>(std::ceil((*pos)[1] + radius_px)));
    for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
            const double dx = x + 0.5 - (*pos)[0], dy = y + 0.5 - (*pos)[1];
            if (dx * dx + dy * dy <= radius_px * radius_px && mosaic.validity_at(x, y) == Validity::saturated_all) {
                ++split.near_sun;
            }
        }
    }
    split.elsewhere -= split.near_sun;
    return split;
}

// Above this the sun region's value depends on which moment it shows, where the shortest frame
// could not measure that moment, by more than the sun's energy promise allows (1%): no single
// moment describes it (MergedMosaic::sun_region_moment_disagreement). The disagreement, not the
// share of the region resting on the shortest frame, is the criterion: a sky standing still whose
// circumsolar sky is valid only in the longer frames has a small share but no disagreement.
constexpr double kSunMomentMixedAboveDisagreement = 0.01;

// Flags the merged data itself supports, beyond what the strategy concluded from its counts.
void add_merge_flags(const MergedMosaic& mosaic, const Calibration& calibration, const SunPosition& sun,
                     const ExposureThresholds& thresholds, std::vector<std::string>& flags) {
    const SaturationSplit split = split_saturated(mosaic, calibration, sun);
    if (split.near_sun > 0) add_flag(flags, ProbeFlag::sun_clipped);
    // The same area-scaled tolerance the strategies judged each frame by.
    const std::uint64_t tolerance_px = thresholds.tolerance_for(static_cast<std::uint64_t>(mosaic.width_px) *
                                                                static_cast<std::uint64_t>(mosaic.height_px));
    if (split.elsewhere > tolerance_px) add_flag(flags, ProbeFlag::sky_saturated);
    if (mosaic.underexposed_all_pixels > tolerance_px) add_flag(flags, ProbeFlag::shadows_underexposed);
    if (mosaic.numeric_fallback_pixels > 0) add_flag(flags, ProbeFlag::numeric_fallback);
    if (mosaic.sun_region_moment_disagreement &&
        *mosaic.sun_region_moment_disagreement > kSunMomentMixedAboveDisagreement) {
        add_flag(flags, ProbeFlag::sun_moment_mixed);
    }
}

// set_reference_times: a part is as its reference frame saw it when that frame measured at least
// this share of it (MergedMosaic::sky_reference_frame_share, sun_region_reference_frame_share).
constexpr double kReferenceFrameHoldsAPartAboveShare = 0.5;

UtcTime midpoint(UtcTime a, UtcTime b) { return a + (b - a) / 2; }

// Where the merge lets the shortest frame win motion disagreements: the disc's whole path during the
// bracket, from where the ephemeris puts it at `start` (at most a frame before the first exposure's
// middle). Empty below the horizon (sun_region's rule).
std::optional<SunRegion> merge_sun_region(const Calibration& calibration, const Site& site, UtcTime start, int width_px,
                                          int height_px) {
    return sun_region(calibration, site, start, width_px, height_px, kMergeSunRegionMarginDeg);
}

// A frame beyond max_exposure_s (the loop ran out of ISO): clouds blur in it.
void add_long_exposure_flag(const std::vector<FrameRecord>& frames, const StrategyLimits& limits,
                            std::vector<std::string>& flags) {
    for (const auto& f : frames) {
        if (f.settings.shutter_s > limits.max_exposure_s * (1.0 + 1e-6)) {
            add_flag(flags, ProbeFlag::long_exposure);
            return;
        }
    }
}


// Merges frames as they arrive and turns them into a probe: shared by capture_probe and merge_probe.
class ProbeAssembler {
public:
    // `start`: no later than the first frame's middle; the merge's sun region starts from the sun there.
    ProbeAssembler(const Calibration& calibration, int width_px, int height_px, const PipelineOptions& options,
                   std::string strategy_name, bool site_known, UtcTime start, StageTimings& cpu)
        : calibration_(calibration), options_(options), site_known_(site_known), cpu_(cpu) {
        {
            StageTimer t(cpu_.analysis_ms);
            mask_.emplace(calibration, width_px, height_px);
        }
        MergeOptions merge_options;
        merge_options.thresholds = options.limits.thresholds;
        // No site, no ephemeris: then the whole probe keeps the nearest-reference rule.
        if (site_known_) {
            merge_options.sun_region = merge_sun_region(calibration, options.site, start, width_px, height_px);
        }
        has_sun_region_ = merge_options.sun_region.has_value();
        merger_.emplace(calibration, width_px, height_px, merge_options);
        meta_.site = options.site;
        meta_.strategy = std::move(strategy_name);
        meta_.calibration_id = calibration.id;
        meta_.software_version = SKYPROBE_VERSION_STRING;
    }

    FrameAnalysis analyze(const RawFrame& frame) {
        StageTimer t(cpu_.analysis_ms);
        // The ephemeris tells which saturated pixels are the sun, so a sun of one or two pixels
        // (small frames) is never mistaken for tolerable defects. No site, no sun region.
        return analyze_frame_at_site(frame, *mask_, options_.limits.thresholds, calibration_,
                                     site_known_ ? std::optional<Site>(options_.site) : std::nullopt);
    }

    void add(const RawFrame& frame, const FrameAnalysis& analysis, const std::string& reason) {
        {
            StageTimer t(cpu_.merge_ms);
            merger_->add(frame);
        }
        if (meta_.frames.empty()) meta_.camera = frame.camera;
        white_level_dn_ = frame.white_level_dn;
        meta_.frames.push_back({frame.settings, frame.exposure_start, frame.exposure_end,
                                analysis.saturated_sky_fraction, analysis.underexposed_sky_fraction, reason});
        spdlog::debug("event=frame strategy={} reason={} f_number={} shutter_s={} iso={} sat_frac={} under_frac={}",
                      meta_.strategy, reason, frame.settings.f_number, frame.settings.shutter_s, frame.settings.iso,
                      analysis.saturated_sky_fraction, analysis.underexposed_sky_fraction);
    }

    ProbeMetadata& metadata() { return meta_; }

    PipelineResult finish(std::vector<std::string> strategy_flags) {
        if (meta_.frames.empty()) throw std::invalid_argument("no frames to merge (" + meta_.strategy + ")");
        PipelineResult result;
        MergedMosaic mosaic;
        {
            StageTimer t(cpu_.merge_ms);
            mosaic = merger_->finish();
        }
        meta_.capture_start = meta_.frames.front().exposure_start;
        meta_.capture_end = meta_.frames.front().exposure_end;
        for (const auto& f : meta_.frames) {
            meta_.capture_start = std::min(meta_.capture_start, f.exposure_start);
            meta_.capture_end = std::max(meta_.capture_end, f.exposure_end);
        }
        const UtcTime mid = midpoint(meta_.capture_start, meta_.capture_end);
        set_reference_times(meta_, mosaic, has_sun_region_);
        meta_.flags = std::move(strategy_flags);
        add_long_exposure_flag(meta_.frames, options_.limits, meta_.flags);
        if (site_known_) {
            // Where the disc is in the image: as the frames that measured the sun's region saw it
            // (with the disc in view, the shortest frame).
            meta_.sun = sun_position(options_.site, meta_.sun_reference_time);
            add_merge_flags(mosaic, calibration_, meta_.sun, options_.limits.thresholds, meta_.flags);
        } else {
            // No site, no ephemeris: the sun's position stays unknown rather than made up.
            add_flag(meta_.flags, ProbeFlag::site_unknown);
            SunPosition nowhere;
            nowhere.elevation_deg = -90.0;
            add_merge_flags(mosaic, calibration_, nowhere, options_.limits.thresholds, meta_.flags);
        }
        meta_.motion_dropped_samples = mosaic.motion_dropped_samples;
        {
            StageTimer t(cpu_.merge_ms);  // the summary reads the merged mosaic
            result.summary = summarize_for_planning(mosaic, calibration_, mid);
            result.summary.white_level_dn = white_level_dn_;
        }
        meta_.planning = result.summary;
        {
            StageTimer t(cpu_.demosaic_ms);
            result.probe = develop(mosaic, calibration_, options_.demosaic, meta_);
        }
        result.capture_s = duration_to_seconds(meta_.capture_end - meta_.capture_start);
        result.cpu = cpu_;
        spdlog::info(
            "event=probe_assembled strategy={} frames={} capture_s={:.3f} analysis_ms={:.2f} merge_ms={:.2f} "
            "demosaic_ms={:.2f} flags={}",
            meta_.strategy, meta_.frames.size(), result.capture_s, cpu_.analysis_ms, cpu_.merge_ms,
            cpu_.demosaic_ms, join_flags(meta_.flags));
        return result;
    }

private:
    const Calibration& calibration_;
    const PipelineOptions& options_;
    bool site_known_;
    bool has_sun_region_ = false;  // the merge has a sun region: the sun was above the horizon at the start
    StageTimings& cpu_;
    int white_level_dn_ = 0;
    std::optional<SkyMask> mask_;
    std::optional<StreamingMerger> merger_;
    ProbeMetadata meta_;
};

}  // namespace

UtcTime shortest_frame_middle(const std::vector<FrameRecord>& frames) {
    if (frames.empty()) throw std::invalid_argument("no frames: no shortest frame");
    std::size_t shortest = 0;
    for (std::size_t k = 1; k < frames.size(); ++k) {
        if (exposure_factor(frames[k].settings) < exposure_factor(frames[shortest].settings)) shortest = k;
    }
    return frame_middle(frames[shortest]);
}

// The moment each part of the probe shows. On a motion disagreement the merge keeps its reference
// frame's samples: the first frame's for the sky, the shortest frame's in the sun's region (the only
// one that sees the disc). Where that frame measured most of the part, the part is as it saw it,
// and its middle is the part's moment: the rest agreed with it, and with the disc in view the
// disc's position is that frame's (a moment pulled toward the longer frames that hold the aureole
// would move the ephemeris disc off the recorded one). Where it measured little, the part is as the
// frames that did measure it saw it, and the merge's measured moment (MergedMosaic::sky_time,
// sun_region_time) says when: a bracket from 1/8000 s to 2 s under a moving overcast records its sky
// and the sun's region in its last frames, two minutes after the first. The measured moment alone
// would describe a sky of moving clouds worse than the reference frame does: its bright clouds come
// from the short frames, its disagreeing pixels from the first.
void set_reference_times(ProbeMetadata& m, const MergedMosaic& mosaic, bool sun_in_view) {
    if (m.frames.empty()) throw std::invalid_argument("set_reference_times: no frames");
    auto moment = [](UtcTime reference_frame_middle, const std::optional<double>& reference_share,
                     const std::optional<UtcTime>& measured) {
        if (!measured || !reference_share || *reference_share >= kReferenceFrameHoldsAPartAboveShare) {
            return reference_frame_middle;
        }
        return *measured;
    };
    m.sky_reference_time = moment(frame_middle(m.frames.front()), mosaic.sky_reference_frame_share, mosaic.sky_time);
    // No region (the sun below the horizon, or no site): no disc to see, the sun's cone is sky.
    m.sun_reference_time = sun_in_view ? moment(shortest_frame_middle(m.frames),
                                                mosaic.sun_region_reference_frame_share, mosaic.sun_region_time)
                                       : m.sky_reference_time;
}

PipelineResult capture_probe(Camera& camera, const Calibration& calibration, const PipelineOptions& options,
                             Clock& clock) {
    const CameraCapabilities caps = camera.capabilities();
    check_geometry(caps, calibration);
    auto strategy = make_strategy(options.strategy, caps, options.limits, options.previous, clock.now());
    StageTimings cpu;
    ProbeAssembler assembler(calibration, caps.width_px, caps.height_px, options, strategy->name(), true, clock.now(),
                             cpu);
    assembler.metadata().camera = camera.identity();
    while (auto planned = strategy->next()) {
        RawFrame frame = camera.capture(planned->request);  // CameraError propagates: the probe is abandoned
        const FrameAnalysis analysis = assembler.analyze(frame);
        strategy->observe(frame, analysis);
        assembler.add(frame, analysis, planned->reason);
    }
    const CameraIdentity identity = camera.identity();
    PipelineResult result = assembler.finish(strategy->flags());
    result.probe.metadata.camera = identity;
    return result;
}

PipelineResult merge_probe(const FrameSource& next_frame, const Calibration& calibration,
                           const PipelineOptions& options, bool site_known) {
    StageTimings cpu;
    std::optional<ProbeAssembler> assembler;
    int index = 0;
    while (auto frame = next_frame()) {
        if (!assembler)
            assembler.emplace(calibration, frame->width_px, frame->height_px, options, "merge", site_known,
                              midpoint(frame->exposure_start, frame->exposure_end), cpu);
        try {
            const FrameAnalysis analysis = assembler->analyze(*frame);
            assembler->add(*frame, analysis, "file");
        } catch (const std::invalid_argument& e) {
            throw std::invalid_argument("frame " + std::to_string(index) + ": " + e.what());
        }
        ++index;
    }
    if (!assembler) throw std::invalid_argument("merge_probe: no frames");
    return assembler->finish({});
}

}  // namespace skyprobe
