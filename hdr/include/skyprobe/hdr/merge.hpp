// Streaming HDR assembly in the raw CFA domain: each frame is folded into per-pixel accumulators as
// it arrives, so memory holds the accumulators plus the one frame being added, and the merged
// mosaic is ready right after the last frame.
//
// Estimator (per pixel, over the samples inside [underexposed, saturated] DN above black):
//   x = Σ wᵢ·dᵢ/eᵢ / Σ wᵢ,   dᵢ = yᵢ − blackᵢ,   eᵢ = exposure_factor(settingsᵢ) · V_N(ρ)
// with inverse-variance weights of the shot + read noise model evaluated on a pilot estimate p of
// the pixel's radiance (never on the sample's own value, which biases shadows low):
//   wᵢ = eᵢ² / (p·eᵢ/g + r²) = (g/p) · eᵢ / (1 + aᵢ),   aᵢ = r²g / (p·eᵢ).
// Valid samples have p·eᵢ ≈ dᵢ ≥ 500 DN, so aᵢ is small and the weight is linearised in the read
// noise: wᵢ ∝ eᵢ − u with u = r²g/p. That streams exactly with four accumulators (Σd, Σe, Σd/e, n):
//   pilot p = Σd/Σe (the shot-noise-optimal estimate, which needs no pilot itself),
//   x = (Σd − u·Σd/e) / (Σe − u·n).
// A frame at another ISO has its own g and r: its d and e are scaled by gᵢ/g (its electrons), and
// its offset by kᵢ = (rᵢgᵢ)²/(rg)² (its read noise in electrons against the reference ISO's), so
// x = (Σd − u·Σkd/e) / (Σe − u·Σk); a fifth accumulator Σk exists only for a stack that mixes them.
// The linearisation changes each weight by a relative aᵢ²/(1+aᵢ) (≤ 0.8% for aᵢ ≤ 0.1), which
// costs only second order in efficiency; u is capped at half the mean eᵢ so weights stay positive
// for any noise model. The tests check the streamed result against a double-precision two-pass
// evaluation of this estimator (1e-5 relative) and its error against the Cramér–Rao bound.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

enum class MergeWeighting {
    inverse_variance,  // production
    hat,  // Debevec-style hat over [underexposed, saturated]; for comparisons only (scalar, no motion test)
};

enum class MergeKernel { automatic, scalar, avx2 };

struct MergeOptions {
    // Thresholds in DN above black for `reference_white_level_dn`; scaled per frame to its white level.
    ExposureThresholds thresholds;
    MergeWeighting weighting = MergeWeighting::inverse_variance;
    // Motion: a valid sample further than k·σ (noise model, sample and running estimate combined) from
    // the running estimate is dropped. k below kMinMotionKSigma is refused: with Gaussian noise k = 4
    // triggers on 6e-5 of static comparisons, k = 3 already on 0.3%.
    bool motion_rejection = true;
    double motion_k_sigma = 4.0;
    // On a disagreement the samples of the frame nearest this time are kept. Empty: the middle of the
    // first frame added.
    std::optional<UtcTime> reference_time;
    // Where the sun's disc can be during the bracket, in mosaic pixel coordinates. Inside it a
    // disagreement keeps the samples of the frame with the smallest exposure factor instead (ties: the
    // earlier frame): only that frame can see the disc unsaturated, so a longer frame's sky, taken
    // before the disc moved onto the pixel, must not displace it. The merged sun region is then as
    // seen by that frame, the rest of the sky as at reference_time. Where that frame read below its
    // floor, a longer frame's valid sample k·σ from its actual reading (noise model of both) is another
    // moment's and dropped; a pixel so left without a valid sample is underexposed_all, its value the
    // inverse-variance combination of the underexposed readings that agree with that frame's within
    // k·σ (its own always among them; at least 0). Empty: no such region.
    std::optional<SunRegion> sun_region;
    int threads = 2;                              // row bands
    MergeKernel kernel = MergeKernel::automatic;  // automatic: AVX2 when the CPU has it
};
inline constexpr double kMinMotionKSigma = 3.0;
inline constexpr int kMaxMergeFrames = 63;

struct MergedMosaic {
    int width_px = 0;
    int height_px = 0;
    CfaPattern cfa;
    // Sensor-referred radiance: DN above black per unit exposure_factor, vignetting removed.
    std::vector<float> value;
    std::vector<std::uint8_t> validity;  // Validity codes
    std::uint64_t valid_pixels = 0;
    std::uint64_t saturated_all_pixels = 0;
    std::uint64_t underexposed_all_pixels = 0;
    std::uint64_t outside_pixels = 0;
    std::uint64_t motion_dropped_samples = 0;
    // Pixels whose accumulators could not give a finite estimate (never expected; the shot-noise
    // estimate is used instead and the count reported).
    std::uint64_t numeric_fallback_pixels = 0;
    // The sun's region: the share of its merged value (summed over its pixels) that rests on the
    // shortest frame's own valid samples (their part of each pixel's weighted estimate). Below one
    // half the region mixes moments: no single time describes it. Empty without a sun region, with
    // hat weights, or when the region's value is not positive.
    std::optional<double> sun_region_shortest_share;
    // How much the sun region's value depends on a moment the shortest frame could not measure, over
    // the region's merged value Σ x: Σ min(|x_dropped − x|, k·σ of the shortest frame's reading over
    // its exposure) over the region's pixels where the longer frames disagreed among themselves
    // (samples dropped; x_dropped the latest dropped moment's estimate) and x rests on their
    // survivors while the shortest frame saw no valid sample (underexposed: its reading bounds the
    // moment only to k·σ; saturated: not at all, the cap does not apply). Samples dropped on the
    // shortest frames' own readings do not count: the value then shows their moment. A static
    // region drops (almost) nothing. Empty as sun_region_shortest_share, and without motion rejection.
    std::optional<double> sun_region_moment_disagreement;
    // The moments the merged values show. sky_time: the middles of the frames weighted by the signal
    // (DN above black) of the samples each contributed outside the sun's region, counted as they
    // were accepted (a sample a later disagreement drops still counts; drops are rare), or without
    // any valid sample the longest frame's middle (the underexposed estimate is its); empty when
    // every pixel saturated. sun_region_time: each region pixel's value is a weighted mean over
    // frames, so its moment is that mean of its frames' middles (shot-noise weights; the shortest
    // frame's own middle where the value is its view: the combination of its moment's readings or
    // its lower bound), and the region's is the mean of its pixels' moments weighted by their value.
    // With the disc in view it is within a fraction of a second of the shortest frame's middle (the
    // disc outweighs its aureole). Empty without a region, with hat weights, or when no region pixel
    // has a moment. A bracket from short to long under a moving overcast shows its sky as its long
    // frames saw it, a minute or more after the first frame.
    std::optional<UtcTime> sky_time;
    std::optional<UtcTime> sun_region_time;
    // How much of a part its reference frame measured, the frame whose samples win the part's motion
    // disagreements. Sky: the frame nearest MergeOptions::reference_time, and the share of the valid
    // pixels outside the sun's region at which it had a sample accepted (empty as sky_time, and when
    // no pixel is valid). The sun's region: the shortest frame, and the
    // share of the region's value (Σ x) at pixels it holds: its valid sample is among theirs, or
    // the value is its own view (empty as sun_region_shortest_share).
    std::optional<double> sky_reference_frame_share;
    std::optional<double> sun_region_reference_frame_share;
    int frame_count = 0;
    ExposureSettings shortest;      // smallest exposure_factor merged
    ExposureSettings longest;       // largest exposure_factor merged
    std::vector<double> f_numbers;  // distinct apertures merged, ascending
    Validity validity_at(int x, int y) const {
        return static_cast<Validity>(
            validity[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) + static_cast<std::size_t>(x)]);
    }
    float value_at(int x, int y) const {
        return value[static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) + static_cast<std::size_t>(x)];
    }
};

// True when this CPU can run the AVX2 kernel.
bool merge_avx2_available();

class StreamingMerger {
public:
    // Throws std::invalid_argument when the size disagrees with the calibration, the options are out
    // of range or the calibration cannot be used (no vignetting, no fisheye radius, bad noise model).
    StreamingMerger(const Calibration& calibration, int width_px, int height_px, MergeOptions options = {});
    ~StreamingMerger();
    StreamingMerger(StreamingMerger&&) noexcept;
    StreamingMerger& operator=(StreamingMerger&&) noexcept;
    StreamingMerger(const StreamingMerger&) = delete;
    StreamingMerger& operator=(const StreamingMerger&) = delete;

    // Folds one frame in. Throws std::invalid_argument (the merger is unchanged) for a frame of another
    // size or CFA pattern, non-finite or non-positive shutter/f-number/ISO, black >= white, an aperture
    // without vignetting, or more than kMaxMergeFrames frames.
    void add(const RawFrame& frame);
    int frames_added() const;
    // The merged mosaic. The merger is spent afterwards (add/finish throw std::logic_error).
    MergedMosaic finish();

private:
    struct State;
    std::unique_ptr<State> state_;
};

}  // namespace skyprobe
