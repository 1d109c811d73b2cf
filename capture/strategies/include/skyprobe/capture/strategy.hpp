// Exposure strategies: decide, frame by frame, what to shoot next, judging each frame by its
// sky pixels only (inside the image circle, above the horizon mask).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/sky_radiance_summary.hpp"

namespace skyprobe {

// Raw thresholds in DN above black, for a camera with `reference_white_level_dn`; scaled for
// cameras with another white level.
struct ExposureThresholds {
    int underexposed_dn = 500;
    int saturated_dn = 9000;
    int reference_white_level_dn = 16380;
    // A frame counts as saturated/underexposed only when more sky pixels than this are, so a
    // handful of hot or dead pixels cannot force extra frames. The count is for a frame of
    // tolerance_reference_frame_px pixels and scales with the frame's area (sensor defects are a
    // density), rounded up, with a floor of tolerance_min_pixels.
    // Saturated pixels that touch another saturated pixel, or lie in the sun's region, are never
    // tolerated (see analyze_frame): on a small frame the whole solar disc is one or two pixels.
    std::uint32_t tolerance_pixels = 16;
    // A 21 MP full-frame sensor; 0 applies tolerance_pixels as is at any frame size.
    std::uint64_t tolerance_reference_frame_px = 5616ULL * 3744ULL;
    // Never less than this (nor more than tolerance_pixels) however small the frame: a handful of
    // lone defects stays tolerated on a small frame too (clusters and the sun never are).
    std::uint32_t tolerance_min_pixels = 4;
    // The one scaling function for other white levels: every DN threshold any strategy or the
    // analysis uses goes through it (the tolerance is a pixel count and stays).
    ExposureThresholds scaled_to(int white_level_dn) const;
    // tolerance_pixels scaled to a frame of `frame_px` pixels (see above).
    std::uint64_t tolerance_for(std::uint64_t frame_px) const;
};

// The daemon's default ceiling for raising ISO (config camera.max_iso unset): the camera's highest
// listed ISO up to this.
constexpr int kDefaultMaxIso = 3200;

// The camera's listed ISO nearest `wanted` in stops (`wanted` itself when the list is empty), and the
// highest listed ISO from `base` up to `ceiling` (`base` when none is listed between them): what
// a frame gets when the configured ISO or ceiling is not one of the camera's.
int nearest_listed_iso(const std::vector<int>& isos, int wanted);
int highest_listed_iso(const std::vector<int>& isos, int base, int ceiling);

struct StrategyLimits {
    ExposureThresholds thresholds;
    double max_exposure_s = 2.0;  // longer frames blur moving clouds
    int iso = 100;
    // When a frame needs more exposure than max_exposure_s gives at `iso` (dusk, dawn), it gains ISO
    // through the camera's listed values up to the highest listed at or below max_iso (the lowest
    // ISO that reaches the exposure), and only then lengthens beyond max_exposure_s up to
    // long_exposure_cap_s (the probe is flagged long_exposure: clouds blur). max_iso 0 (or at most
    // `iso`) keeps every frame at `iso`; long_exposure_cap_s 0 (or at most max_exposure_s) never
    // goes beyond max_exposure_s.
    int max_iso = 0;
    double long_exposure_cap_s = 0.0;
    double wide_f_number = 4.0;
    double narrow_f_number = 16.0;
    int max_frames = 7;  // fixed | paper | predictive; bracket1 is a reference and takes its whole range
    // predictive: headroom kept at both ends of the planned bracket, in stops (the sky changes a
    // little between probes; a bigger surprise is caught by the frame-by-frame verification). The
    // camera's snapping takes none of it: the plan's shortest frame is taken no longer than planned,
    // its longest no shorter than the dim sky needs.
    double predictive_margin_stops = 0.125;
    // predictive: the noise target at the shadow end, in stops below thresholds.saturated_dn (so it
    // scales with the thresholds to the camera's white level). 3-stop spacing gives every sky pixel
    // between the shortest and the longest frame a best sample at or above saturated_dn/8; the plan's
    // longest frame lifts the summary's low percentile to that same level (not merely above
    // underexposed_dn), so the dim sky is no noisier than the worst pixel between two frames. Still
    // capped by max_exposure_s and the camera's range. A value at or above
    // log2(saturated_dn / (underexposed_dn·2^predictive_margin_stops)) (4.04 with the defaults) leaves
    // only the underexposure rule in the plan.
    double predictive_shadow_target_stops_below_saturation = 3.0;
    // predictive: a previous summary older than this is stale and the strategy falls back to `paper`.
    std::chrono::seconds predictive_max_gap{600};
    // predictive | bracket1: a frame that would need a shutter shorter than this at the wide aperture is
    // taken at the narrow one instead (the paper's Table 3.1 split: f/4 down to 1/30 s, f/16 below).
    double shortest_wide_shutter_s = 1.0 / 30.0;

    // Throws std::invalid_argument naming the offending field.
    void validate() const;
};

// The sky pixels of a frame geometry, as row spans, so analysis touches only what matters.
class SkyMask {
public:
    SkyMask() = default;
    SkyMask(const Calibration& calibration, int width_px, int height_px);
    struct Span {
        int y;
        int x_begin;
        int x_end;  // exclusive
    };
    const std::vector<Span>& spans() const { return spans_; }
    std::uint64_t pixel_count() const { return pixel_count_; }
    int width_px() const { return width_px_; }
    int height_px() const { return height_px_; }
    bool contains(int x, int y) const;

private:
    std::vector<Span> spans_;
    std::vector<std::uint32_t> row_first_span_;  // height + 1 entries: spans of row y are [first[y], first[y+1])
    std::uint64_t pixel_count_ = 0;
    int width_px_ = 0;
    int height_px_ = 0;
};

// Where the ephemeris puts the sun in a frame, with a margin: saturated pixels inside are the sun
// (or its aureole), never a sensor defect, however few they are.
struct SunRegion {
    double x_px = 0.0;  // continuous frame coordinates (pixel (x, y) spans [x, x+1) x [y, y+1))
    double y_px = 0.0;
    double radius_px = 0.0;
    bool contains(int x, int y) const;  // the pixel's centre lies within radius_px
};
// Half the solar disc (0.265°) plus a margin for the sun's motion during a bracket (0.25°/min),
// the ephemeris and the calibration.
constexpr double kSunRegionMarginDeg = 2.0;
// The sun at `at` from `site`, in a frame of width_px x height_px taken through `calibration`
// (which may be for another resolution: positions scale); empty when the sun is below the horizon.
// Never smaller than two pixels across, whatever the frame size.
std::optional<SunRegion> sun_region(const Calibration& calibration, const Site& site, UtcTime at, int width_px,
                                    int height_px, double margin_deg = kSunRegionMarginDeg);

struct FrameAnalysis {
    std::uint64_t sky_pixels = 0;
    std::uint64_t saturated_pixels = 0;
    std::uint64_t underexposed_pixels = 0;
    double saturated_sky_fraction = 0.0;
    double underexposed_sky_fraction = 0.0;
    bool saturated = false;          // beyond the tolerance (or at the sun, or clustered)
    bool underexposed = false;       // beyond the tolerance
    std::uint16_t max_dn = 0;        // above black
    std::uint64_t tolerance_px = 0;  // the tolerance applied to this frame (scaled to its area)
    // Why a frame within the tolerance still counts as saturated (only examined then):
    bool saturated_at_sun = false;   // a saturated pixel lies in the sun's region
    bool saturated_cluster = false;  // a saturated pixel has a saturated 8-neighbour
    // The sky's dark and bright ends in DN above black: the kSkyDarkEndShare and kSkyBrightEndShare
    // quantiles of a sixth of the sky's pixels (rows y with y & 2 == 0, pixels with (x + y) % 3 ==
    // 0, so every CFA colour is sampled), the sun's region left out, to 8 DN. They say how far a frame lies from the exposure its sky wants
    // (what a metering frame from a meter that was fooled needs). Counted in the same pass as the
    // fractions above; sky_end_samples 0 (no sample, or an analysis that did not count them): unknown.
    double sky_dark_end_dn = 0.0;
    double sky_bright_end_dn = 0.0;
    std::uint64_t sky_end_samples = 0;
};
// The shares of sampled sky pixels below FrameAnalysis::sky_dark_end_dn and sky_bright_end_dn: the
// planning summary's percentiles, so a frame's ends and a probe's are the same kind of figure.
constexpr double kSkyDarkEndShare = 0.001;
constexpr double kSkyBrightEndShare = 0.999;

// Counts, over the mask's sky pixels, raw values at or above black + saturated_dn and below
// black + underexposed_dn. Throws std::invalid_argument when the mask was built for another size.
// `saturated` is set when more than the tolerance are saturated, or when even fewer are but one
// lies in `sun` or touches another saturated pixel: a lone defect is isolated, the sun and a
// bright cloud edge are not. Without a sun region a one-pixel sun looks like a defect, so
// callers that know the site and time should pass it.
FrameAnalysis analyze_frame(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds);
// The counting kernel, chosen at run time by default (AVX2 when the CPU has it); the explicit
// choices exist so tests can check that both agree. Asking for AVX2 on a CPU without it throws.
enum class AnalysisKernel { automatic, baseline, avx2 };
FrameAnalysis analyze_frame(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds,
                            AnalysisKernel kernel);
FrameAnalysis analyze_frame(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds,
                            const std::optional<SunRegion>& sun, AnalysisKernel kernel = AnalysisKernel::automatic);
// A frame judged as a capture judges it: against the thresholds scaled to the frame's white level,
// with the sun's region at the frame's middle (from `site`; none without one) never tolerated.
// The pipeline and the bench's frame driver both call this, so the frames they take are the same.
FrameAnalysis analyze_frame_at_site(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds,
                                    const Calibration& calibration, const std::optional<Site>& site);
bool analysis_avx2_available();
// The same counts with a plain per-pixel loop: the reference the fast path is tested against.
FrameAnalysis analyze_frame_reference(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds,
                                      const std::optional<SunRegion>& sun = std::nullopt);

// A centre-weighted average of the whole frame in DN above black, as a camera's meter sees it (it
// knows nothing of the image circle); `paper` meters with it when the camera has no Av mode.
// Weight 1 + 3·max(0, 1 − (d/d0)²) with d the distance from the frame centre, d0 half the frame's
// shorter side; every 4th pixel of every 4th row (a sixteenth of a pass).
double centre_weighted_mean_dn(const RawFrame& frame);
// Where a software meter places that average: mid-grey about 3 stops below raw clipping, as
// DSLR meters do (12.5% of white − black).
constexpr double kSoftwareMeterTargetFraction = 0.125;

struct PlannedFrame {
    CaptureRequest request;
    std::string reason;
};

class ExposureStrategy {
public:
    virtual ~ExposureStrategy() = default;
    virtual std::string name() const = 0;
    // The next frame to take, or empty when the probe is complete.
    virtual std::optional<PlannedFrame> next() = 0;
    // Called with each frame the camera delivered (settings as really used) and its analysis.
    virtual void observe(const RawFrame& frame, const FrameAnalysis& analysis) = 0;
    // Flags for the probe: "sun_clipped", "shadows_underexposed", "fell_back_to_paper", ...
    virtual std::vector<std::string> flags() const = 0;
};

// The strategies' names, the one list: make_strategy takes each of them. bracket1 (19 frames one
// stop apart) is the bench's exhaustive reference, so the daemon's config offers the others only.
inline const std::vector<std::string>& strategy_names() {
    static const std::vector<std::string> names{"fixed", "paper", "predictive", "bracket1"};
    return names;
}
inline const std::vector<std::string>& daemon_strategy_names() {
    static const std::vector<std::string> names{"fixed", "paper", "predictive"};
    return names;
}
bool is_strategy_name(const std::string& name);
// The names joined by ", " (for messages that list what is allowed).
std::string strategy_name_list(const std::vector<std::string>& names = strategy_names());

// name: one of strategy_names(). Throws std::invalid_argument for an unknown name.
std::unique_ptr<ExposureStrategy> make_strategy(const std::string& name, const CameraCapabilities& caps,
                                                const StrategyLimits& limits,
                                                const std::optional<SkyRadianceSummary>& previous, UtcTime now);

}  // namespace skyprobe
