// The merge's per-pixel kernels, internal to hdr: the accumulators' layout, one pixel's step
// (weights, the motion test) and a row's span, scalar and AVX2. Both kernels perform the same IEEE
// operations in the same order (these files are compiled without floating-point contraction), so
// they agree bit for bit; the tests check.
#pragma once

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace skyprobe::merge_kernels {

constexpr int kLutIntervals = 4096;  // vignetting table over rho in [0, 1], linear interpolation
constexpr std::uint8_t kCountMask = 0x3f;
constexpr std::uint8_t kSaturatedSeen = 0x40;
constexpr std::uint8_t kUnderexposedSeen = 0x80;

struct FrameParams {
    float factor = 0.0f;  // exposure_factor(settings)
    // Electrons per DN of this frame's ISO over the calibration's reference ISO's: a sample's
    // accumulated d and e are scaled by it, so Σd/Σe weighs a mixed-ISO stack's samples by the
    // electrons they collected (1 for frames at the reference ISO).
    float weight = 1.0f;
    // This frame's read-noise coefficient r²g·weight over the reference ISO's r²g: the share of the
    // weights' read-noise offset (merge.hpp) its samples carry, (rᵢgᵢ)² over the reference's in
    // electrons (1 for frames at the reference ISO).
    float read_weight = 1.0f;
    float middle_s = 0.0f;  // the frame's middle, seconds from the merge's reference time
    const float* lut = nullptr;
    int black_dn = 0;
    int lo_raw = 0;  // raw value: valid when lo_raw <= y < hi_raw
    int hi_raw = 0;
    int underexposed_dn = 0;
    int saturated_dn = 0;
    std::uint8_t index = 0;
};

// The linearised read-noise offset of the weights e - u·k (merge.hpp) for a pixel's accumulators: u = r²g
// of the reference ISO over the shot-noise pilot Σd/Σe, capped so that Σe − u·Σk keeps half of Σe
// (sum_k: Σk, the sample count n for a stack at one ISO).
inline double read_noise_offset(double read_coefficient, double sum_d, double sum_e, double sum_k) {
    return std::min(read_coefficient / (sum_d / sum_e), 0.5 * sum_e / sum_k);
}

// Which side of a motion disagreement survives: the frame of lower rank (ties: the earlier frame).
// `table` holds every merged frame's rank by index: |middle - reference time| in seconds outside the
// sun's region, the exposure factor inside it (only the shortest frame can see the disc).
struct KeepRank {
    float rank = 0.0f;  // this frame's
    const float* table = nullptr;
};

struct NoiseParams {
    float inv_gain = 1.0f;  // 1/g, DN per electron, of the frame's ISO
    float read_var = 0.0f;  // r², DN², of the frame's ISO
    // The running estimate's noise from its ISO-weighted sums (FrameParams::weight): 1/g of the
    // reference ISO, and the read variance of this frame's ISO in the weighted units (r²·weight²).
    float est_inv_gain = 1.0f;
    float est_read_var = 0.0f;
    float k2 = 16.0f;  // k_sigma²
    bool motion = true;
    bool hat = false;
};

struct Accumulators {
    float* sum_d = nullptr;
    float* sum_e = nullptr;
    float* sum_x = nullptr;
    std::uint8_t* nflags = nullptr;
    std::uint8_t* keep = nullptr;
    float* fb_x = nullptr;
    float* fb_f = nullptr;
    float* sum_k = nullptr;  // null while every frame merged has read_weight 1
};

struct RowGeometry {
    float half_minus_cx = 0.0f;  // 0.5 - cx
    float inv_radius = 0.0f;
};

inline float rho_of(int x, float dy2, const RowGeometry& g) {
    const float dx = static_cast<float>(x) + g.half_minus_cx;
    return std::sqrt(dx * dx + dy2) * g.inv_radius;
}

inline float lut_value(const float* lut, float rho) {
    const float t = rho * static_cast<float>(kLutIntervals);
    const int i = static_cast<int>(t);
    const float frac = t - static_cast<float>(i);
    const float l0 = lut[i];
    const float l1 = lut[i + 1];
    return l0 + frac * (l1 - l0);
}

// A valid sample that disagrees with the running estimate: keep whichever side has the frame of lower
// rank. Returns the number of samples dropped.
inline std::uint64_t resolve_conflict(const Accumulators& a, std::size_t i, float d, float e, float xi,
                                      const FrameParams& fp, const KeepRank& kr) {
    const std::uint8_t nf = a.nflags[i];
    const std::uint8_t n = nf & kCountMask;
    if (kr.rank < kr.table[a.keep[i] & kCountMask]) {
        a.sum_d[i] = d;
        a.sum_e[i] = e;
        a.sum_x[i] = xi * fp.read_weight;
        if (a.sum_k) a.sum_k[i] = fp.read_weight;
        a.nflags[i] = static_cast<std::uint8_t>((nf & ~kCountMask) | 1);
        a.keep[i] = fp.index;
        return n;
    }
    return 1;
}

// One pixel, scalar. Returns the number of samples dropped by the motion test.
inline std::uint64_t step_pixel(const Accumulators& a, std::size_t i, int y_raw, float e, const FrameParams& fp,
                                const NoiseParams& np, const KeepRank& kr) {
    const float d = static_cast<float>(y_raw - fp.black_dn);
    const float xi = d / e;
    std::uint8_t nf = a.nflags[i];
    if (y_raw < fp.lo_raw) {
        if (!(nf & kUnderexposedSeen) || fp.factor > a.fb_f[i]) {
            a.fb_x[i] = xi;
            a.fb_f[i] = fp.factor;
        }
        a.nflags[i] = nf | kUnderexposedSeen;
        return 0;
    }
    if (y_raw >= fp.hi_raw) {
        // A clipped reading is a lower bound of the radiance (the response is linear or compressive
        // up to the clip); the largest over the saturated frames is the tightest. It shares fb_x with
        // the underexposed fallback, which takes precedence once the pixel has been underexposed.
        if (!(nf & kUnderexposedSeen) && (!(nf & kSaturatedSeen) || xi > a.fb_x[i])) {
            a.fb_x[i] = xi;
        }
        a.nflags[i] = nf | kSaturatedSeen;
        return 0;
    }
    const std::uint8_t n = nf & kCountMask;
    if (np.hat) {
        const float w = static_cast<float>(std::min(y_raw - fp.lo_raw, fp.hi_raw - 1 - y_raw) + 1);
        if (n == 0) {
            a.sum_d[i] = w * xi;
            a.sum_e[i] = w;
            a.sum_x[i] = xi;
        } else {
            a.sum_d[i] = a.sum_d[i] + w * xi;
            a.sum_e[i] = a.sum_e[i] + w;
            a.sum_x[i] = a.sum_x[i] + xi;
        }
        a.nflags[i] = static_cast<std::uint8_t>(nf + 1);
        return 0;
    }
    const float dw = d * fp.weight;
    const float ew = e * fp.weight;
    const float xk = xi * fp.read_weight;
    if (n == 0) {
        a.sum_d[i] = dw;
        a.sum_e[i] = ew;
        a.sum_x[i] = xk;
        if (a.sum_k) a.sum_k[i] = fp.read_weight;
        a.keep[i] = fp.index;
        a.nflags[i] = static_cast<std::uint8_t>(nf + 1);
        return 0;
    }
    const float sd = a.sum_d[i];
    const float se = a.sum_e[i];
    if (np.motion) {
        const float xh = sd / se;
        const float var_i = (xh * e * np.inv_gain + np.read_var) / (e * e);
        const float var_est = (xh * se * np.est_inv_gain + static_cast<float>(n) * np.est_read_var) / (se * se);
        const float diff = xi - xh;
        if (diff * diff > np.k2 * (var_i + var_est)) {
            return resolve_conflict(a, i, dw, ew, xi, fp, kr);
        }
    }
    a.sum_d[i] = sd + dw;
    a.sum_e[i] = se + ew;
    a.sum_x[i] = a.sum_x[i] + xk;
    if (a.sum_k) a.sum_k[i] = a.sum_k[i] + fp.read_weight;
    if (kr.rank < kr.table[a.keep[i] & kCountMask]) {
        a.keep[i] = fp.index;
    }
    a.nflags[i] = static_cast<std::uint8_t>(nf + 1);
    return 0;
}

// What a frame did on a span of a row: the samples the motion test dropped, and the samples it
// accepted, with their signal (DN above black; integers, so exact whichever kernel ran), counted
// when accepted: the frame's part of the sky's measurement (MergedMosaic::sky_time). A sample a
// later frame's disagreement drops still counts; drops are rare (motion_dropped_samples).
struct SpanResult {
    std::uint64_t dropped = 0;
    std::uint64_t accepted = 0;
    std::int64_t accepted_dn = 0;
    SpanResult& operator+=(const SpanResult& o) {
        dropped += o.dropped;
        accepted += o.accepted;
        accepted_dn += o.accepted_dn;
        return *this;
    }
};

// Accumulator index of pixel x on a row: acc_shift + x (only in-circle pixels have accumulators).
SpanResult scalar_row(const Accumulators& a, const std::uint16_t* raw_row, std::ptrdiff_t acc_shift, int x_begin,
                      int x_end, float dy2, const RowGeometry& g, const FrameParams& fp, const NoiseParams& np,
                      const KeepRank& kr);
// The same as scalar_row, eight pixels at a time (the tail of the span scalar).
__attribute__((target("avx2"))) SpanResult avx2_row(const Accumulators& a, const std::uint16_t* raw_row,
                                                    std::ptrdiff_t acc_shift, int x_begin, int x_end, float dy2,
                                                    const RowGeometry& g, const FrameParams& fp, const NoiseParams& np,
                                                    const KeepRank& kr);
bool cpu_has_avx2();

}  // namespace skyprobe::merge_kernels
