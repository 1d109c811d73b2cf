// The merge inside the sun's region, internal to hdr: the authority of the shortest frame, the
// contradiction test, the combination of an authority's underexposed readings, and the region's
// span of each row.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "merge_kernels.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe::merge_kernels {

// The sun's region. The shortest frame seen so far at a pixel is its authority: only it can see the
// disc, so what it saw outranks a longer frame's valid sample even when it saw no valid sample itself.
// A valid estimate is the disc (or sky) of another moment, and dropped, when in the authority's
// exposure it predicts a mean k·σ away from what the authority read: from its actual reading when
// that was underexposed (either side: below the floor the reading is noisy but still a measurement
// of the sun's moment), clearly below saturation when it saturated (a clipped reading is only a
// lower bound). Without this the pixels the disc crossed between the two shortest frames keep the
// earlier frame's disc (both frames see it unsaturated), and the merged disc is the union of two
// positions; and where a cloud dims the region before the shortest frame, the longer frames' valid
// samples of the brighter moment would stand in for the sun's.
constexpr std::uint8_t kNoFrame = 0xff;
enum class SampleClass : std::uint8_t { valid, underexposed, saturated };

struct SunState {
    std::uint8_t* frame = nullptr;  // the authority's frame index, kNoFrame before any
    SampleClass* seen = nullptr;    // what the authority saw
    float* e = nullptr;             // its exposure at this pixel (factor · vignetting)
    float* d = nullptr;             // its reading, DN above black (read when it was underexposed)
    // The underexposed readings of the authority's moment, inverse-variance combined: Σ 1/σᵢ² and
    // Σ xᵢ/σᵢ² over the readings (radiance xᵢ = dᵢ/eᵢ) that agree with the authority's within k·σ.
    // Double: σᵢ² scales as 1/eᵢ², which for the shortest frames leaves float's range.
    double* under_w = nullptr;
    double* under_wx = nullptr;
    // Set once a sample at this pixel was dropped as another moment's (the region changed here during
    // the bracket), with that moment's estimate (the latest dropped, radiance).
    std::uint8_t* moved = nullptr;
    float* dropped_x = nullptr;
    // Σ eᵢ·tᵢ over the accumulated samples, tᵢ their frames' middles (seconds from the reference
    // time): the pixel's moment is sum_et / Σ eᵢ (MergedMosaic::sun_region_time).
    double* sum_et = nullptr;
};

inline void note_dropped(const SunState& ss, std::size_t j, float x) {
    ss.moved[j] = 1;
    ss.dropped_x[j] = x;
}

// Follows SunState::sum_et through one step of the accumulators: a sample added extends it, one that
// replaced the accumulated samples (or came first) starts it afresh.
inline void track_sample_time(const SunState& ss, std::size_t j, int n_before, int n_after, bool replaced, float e,
                              float middle_s) {
    const double et = static_cast<double>(e) * static_cast<double>(middle_s);
    if (replaced || (n_before == 0 && n_after == 1)) {
        ss.sum_et[j] = et;
    } else if (n_after == n_before + 1) {
        ss.sum_et[j] += et;
    }
}

struct FrameTables {  // per frame index
    const float* factor = nullptr;
    const float* saturated_dn = nullptr;
};

// What the authority read, as the contradiction test needs it.
struct AuthorityReading {
    SampleClass seen = SampleClass::valid;
    float d = 0.0f;             // DN above black
    float saturated_dn = 0.0f;  // its saturation threshold
};

// Whether the authority's out-of-range reading contradicts a predicted mean of predicted_dn (in its
// exposure) whose own variance is est_var_dn2. Underexposed: |predicted - d| > k·σ with σ² the
// reading's noise plus the prediction's. The reading's shot noise is taken at the larger of the
// prediction and the reading (never below zero), so neither a low reading nor a low prediction
// makes noise look like motion. A reading above the prediction counts only when it stands 2·k·σ_read
// clear of black itself: a reading of a few DN then passes k·σ by read noise alone often enough,
// over hundreds of region pixels and every shorter frame, to replace valid sky by reading/e of a
// 1/8000 s frame.
// Saturated: the prediction clearly (k·σ) below the threshold.
inline bool contradicts(const AuthorityReading& r, float predicted_dn, float est_var_dn2, const NoiseParams& np) {
    if (r.seen == SampleClass::underexposed) {
        const float gap = predicted_dn - r.d;
        if (gap < 0.0f && r.d * r.d < 4.0f * np.k2 * np.read_var) return false;
        const float shot_dn = std::max(std::max(predicted_dn, r.d), 0.0f);
        return gap * gap > np.k2 * (shot_dn * np.inv_gain + np.read_var + est_var_dn2);
    }
    const float gap = predicted_dn - r.saturated_dn;
    return gap < 0.0f && gap * gap > np.k2 * (predicted_dn * np.inv_gain + np.read_var + est_var_dn2);
}

// A new authority that read out of range: drops the accumulated samples it contradicts. Returns
// how many were dropped.
inline std::uint64_t drop_contradicted(const Accumulators& a, std::size_t i, float e, const AuthorityReading& r,
                                       const NoiseParams& np) {
    const std::uint8_t nf = a.nflags[i];
    const std::uint8_t n = nf & kCountMask;
    if (n == 0) return 0;
    const float sd = a.sum_d[i];
    const float se = a.sum_e[i];
    const float xh = sd / se;
    const float predicted = xh * e;
    const float var_est = (xh * se * np.est_inv_gain + static_cast<float>(n) * np.est_read_var) / (se * se);
    if (!contradicts(r, predicted, e * e * var_est, np)) return 0;
    a.nflags[i] = static_cast<std::uint8_t>(nf & ~kCountMask);
    return n;
}

// An underexposed reading at a region pixel joins the combination of its authority's moment
// (SunState::under_w). A region pixel whose valid samples all turned out to be other moments is left
// with these readings as its only view of the sun's moment. The shortest frame's reading alone is
// hopeless there: at 1/8000 s a circumsolar pixel reads a few DN against 6 DN of read noise, and
// clamped at zero its mean is biased high by up to 0.4·σ_read over that tiny exposure, which over
// the circumsolar ring is a visible share of the sun's energy. Longer underexposed frames read the same pixel with a far better ratio of signal to read
// noise; those that agree with the moment within k·σ join it, as agreeing samples do everywhere in
// the merge. A new authority whose reading disagrees starts the combination afresh (its moment is
// the sun's); a longer frame that disagrees saw another moment and is left out. Shot noise is taken
// at the combination's estimate, not at the reading's own value (which would weigh low readings up).
inline void fold_underexposed_reading(const SunState& ss, std::size_t j, float d, float e, bool new_authority,
                                      const NoiseParams& np) {
    const double x = static_cast<double>(d) / static_cast<double>(e);
    double& w = ss.under_w[j];
    double& wx = ss.under_wx[j];
    const double pilot_dn = std::max(w > 0.0 ? wx / w * e : static_cast<double>(d), 0.0);
    const double var = (pilot_dn * np.inv_gain + np.read_var) / (static_cast<double>(e) * e);
    if (w > 0.0 && np.motion) {
        const double gap = x - wx / w;
        if (gap * gap > np.k2 * (var + 1.0 / w)) {
            if (!new_authority) return;
            w = 0.0;
            wx = 0.0;
        }
    }
    w += 1.0 / var;
    wx += x / var;
}

// A region pixel whose longer frames disagreed among themselves (samples dropped: x_dropped) and whose
// value x rests on their survivors while the shortest frame saw no valid sample: how much of the
// change between moments the shortest frame could not have seen. Underexposed, its reading bounds
// the sun's moment to within k·σ of it (what it cannot exclude), so the change counts up to that;
// saturated, it bounds nothing above the clip.
inline double unmeasured_moment_change(float dropped_x, float x, SampleClass seen, float reading_dn, float e,
                                       const NoiseParams& np) {
    const double change = std::abs(static_cast<double>(dropped_x) - static_cast<double>(x));
    if (seen != SampleClass::underexposed) return change;
    const double shot_dn = std::max({static_cast<double>(x) * e, static_cast<double>(reading_dn), 0.0});
    const double unresolved = std::sqrt(np.k2 * (shot_dn * np.inv_gain + np.read_var)) / e;
    return std::min(change, unresolved);
}

// The sun region's span of a row (scalar only: a few hundred pixels per frame). `j0`: the side
// state's index of pixel x_begin.
std::uint64_t sun_row(const Accumulators& a, const SunState& ss, std::size_t j0, const std::uint16_t* raw_row,
                      std::ptrdiff_t acc_shift, int x_begin, int x_end, float dy2, const RowGeometry& g,
                      const FrameParams& fp, const NoiseParams& np, const KeepRank& kr, const FrameTables& ft);

// The region's pixels (SunRegion::contains) as one span per row, clipped to the circle's span
// [x_begin, x_end); only the rows of its bounding box are scanned.
struct RowSpans {
    std::vector<int> begin;
    std::vector<int> end;
};

RowSpans sun_spans(const SunRegion& region, int width, int height, const std::vector<int>& x_begin,
                   const std::vector<int>& x_end);

}  // namespace skyprobe::merge_kernels
