// Synthetic raw stacks from a known radiance field, for the hdr tests: exact ground truth, no simulator.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe::test {

inline Calibration synthetic_calibration(int width, int height, double gain = 2.0, double read_noise = 8.0) {
    Calibration c;
    c.id = "synthetic-test";
    c.width_px = width;
    c.height_px = height;
    c.fisheye.center_x_px = width / 2.0;
    c.fisheye.center_y_px = height / 2.0;
    c.fisheye.radius_px = std::min(width, height) / 2.0 - 2.0;
    c.vignetting = {{4.0, {1.0, 0.0, -0.30, 0.0, -0.05}}, {16.0, {1.0, 0.0, -0.06}}};
    c.noise.gain_electrons_per_dn = gain;
    c.noise.read_noise_dn = read_noise;
    return c;
}

// Radiance (sensor units: DN per unit exposure_factor, no vignetting) per pixel.
using Field = std::vector<double>;

// Log-uniform random radiance between lo and hi, independently per pixel.
inline Field log_uniform_field(int width, int height, double lo, double hi, std::uint32_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(std::log(lo), std::log(hi));
    Field f(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    for (auto& v : f) {
        v = std::exp(u(rng));
    }
    return f;
}

inline double rho_of_pixel(const Calibration& c, int x, int y) {
    const double dx = x + 0.5 - c.fisheye.center_x_px;
    const double dy = y + 0.5 - c.fisheye.center_y_px;
    return std::hypot(dx, dy) / c.fisheye.radius_px;
}

// One raw frame of the field. noise: Gaussian shot + read noise of the calibration's model at the
// frame's ISO (NoiseModel::at_iso).
inline RawFrame render_frame(const Calibration& c, const Field& field, const ExposureSettings& s, std::mt19937_64* rng,
                             int black = 512, int white = 16383, UtcTime start = UtcTime{}) {
    RawFrame f;
    f.width_px = c.width_px;
    f.height_px = c.height_px;
    f.black_level_dn = black;
    f.white_level_dn = white;
    f.settings = s;
    f.exposure_start = start;
    f.exposure_end = start + seconds_to_duration(s.shutter_s);
    f.cfa_dn.resize(field.size());
    std::normal_distribution<double> normal(0.0, 1.0);
    const double factor = exposure_factor(s);
    const NoiseModel noise = c.noise.at_iso(s.iso);
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
            const double rho = std::min(rho_of_pixel(c, x, y), 1.0);
            double mean_dn = field[i] * factor * c.vignetting_at(s.f_number, rho);
            mean_dn = std::min(mean_dn, 1e9);
            double dn = mean_dn;
            if (rng != nullptr) {
                dn += normal(*rng) * std::sqrt(noise.variance_dn2(mean_dn));
            }
            const double raw = std::clamp(std::round(black + dn), 0.0, static_cast<double>(white));
            f.cfa_dn[i] = static_cast<std::uint16_t>(raw);
        }
    }
    return f;
}

// The paper-like 7-frame bracket, 3 stops apart, f/4 then f/16 (exposure factors 1/8 ... 1/2^21).
inline std::vector<ExposureSettings> seven_frame_bracket() {
    return {{4.0, 2.0, 100},          {4.0, 0.25, 100},          {4.0, 1.0 / 32.0, 100},   {16.0, 1.0 / 16.0, 100},
            {16.0, 1.0 / 128.0, 100}, {16.0, 1.0 / 1024.0, 100}, {16.0, 1.0 / 8192.0, 100}};
}

struct ReferencePixel {
    double value = 0.0;
    Validity validity = Validity::outside_image;
    bool borderline_motion = false;  // a motion decision within 1e-3 of its threshold
    // A linearised weight below zero: a low-gain sample (high ISO) under the reference ISO's
    // read-noise offset. The value then rests on a difference of sums, and float accumulation
    // cannot match double to 1e-5 there.
    bool negative_weight = false;
};

// Double-precision, two-pass evaluation of the estimator documented in merge.hpp, frame by frame in the
// same order (the motion decisions are sequential by definition).
inline std::vector<ReferencePixel> reference_merge(const Calibration& c, const std::vector<RawFrame>& frames,
                                                   const MergeOptions& o, std::uint64_t* dropped = nullptr) {
    const std::size_t n_px = static_cast<std::size_t>(c.width_px) * static_cast<std::size_t>(c.height_px);
    std::vector<ReferencePixel> out(n_px);
    const UtcTime ref = o.reference_time
                            ? *o.reference_time
                            : frames[0].exposure_start + (frames[0].exposure_end - frames[0].exposure_start) / 2;
    std::vector<double> dt(frames.size());
    for (std::size_t k = 0; k < frames.size(); ++k) {
        const auto& f = frames[k];
        dt[k] = std::abs(duration_to_seconds(f.exposure_start + (f.exposure_end - f.exposure_start) / 2 - ref));
    }
    // Each frame's noise is its ISO's; its samples' d and e are weighed by its electrons per DN over
    // the reference ISO's (w), and the running estimate's noise is taken from those weighted sums.
    const double g_ref = c.noise.gain_electrons_per_dn;
    const double k2 = o.motion_k_sigma * o.motion_k_sigma;
    // A frame's share of the read-noise offset (kr): its read noise in electrons, squared, over the
    // reference ISO's.
    const double u_coefficient = c.noise.read_noise_dn * c.noise.read_noise_dn * g_ref;
    double g = g_ref, r2 = c.noise.read_noise_dn * c.noise.read_noise_dn, w = 1.0, kr = 1.0;  // of the frame at hand
    auto use_frame_noise = [&](const RawFrame& f) {
        const NoiseModel n = c.noise.at_iso(f.settings.iso);
        g = n.gain_electrons_per_dn;
        r2 = n.read_noise_dn * n.read_noise_dn;
        w = g / g_ref;
        const double frame_read = w * r2 * g;
        kr = frame_read == u_coefficient ? 1.0 : frame_read / std::max(u_coefficient, 1e-30);
    };
    std::uint64_t total_dropped = 0;
    for (int y = 0; y < c.height_px; ++y) {
        for (int x = 0; x < c.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(c.width_px) + static_cast<std::size_t>(x);
            const double rho = rho_of_pixel(c, x, y);
            if (rho > 1.0) {
                continue;
            }
            // Which frame wins a disagreement: nearest the reference time, or in the sun's region the
            // smallest exposure factor (ties: the earlier frame, as the comparisons are strict).
            const bool in_sun = o.sun_region && o.sun_region->contains(x, y);
            auto rank = [&](std::size_t k) { return in_sun ? exposure_factor(frames[k].settings) : dt[k]; };
            struct Sample {
                double d, e;  // e: exposure factor · vignetting (unweighted)
                std::size_t frame;
                double lo, hi;
                double w;   // the frame's ISO weight
                double kr;  // the frame's share of the read-noise offset
            };
            std::vector<Sample> kept;
            bool under_seen = false;
            double fb_x = 0.0, fb_f = 0.0;
            double saturated_bound = 0.0;  // the largest (y - black)/e over the saturated frames
            // The sun's region: the shortest frame so far is the authority (merge.cpp, sun_row).
            enum class Seen { valid, under, saturated };
            std::optional<std::size_t> authority;
            Seen authority_seen = Seen::valid;
            double authority_e = 0.0, authority_d = 0.0, authority_saturated = 0.0;
            // The authority's moment's underexposed readings, inverse-variance combined (merge.cpp,
            // fold_underexposed_reading): Σ 1/σ² and Σ x/σ², shot noise at the combination's estimate.
            double under_w = 0.0, under_wx = 0.0;
            auto fold_under = [&](double d, double e, bool new_authority) {
                const double x = d / e;
                const double pilot_dn = std::max(under_w > 0.0 ? under_wx / under_w * e : d, 0.0);
                const double var = (pilot_dn / g + r2) / (e * e);
                if (under_w > 0.0) {
                    const double gap = x - under_wx / under_w;
                    const double stat = gap * gap / (k2 * (var + 1.0 / under_w));
                    if (std::abs(stat - 1.0) < 1e-3) out[i].borderline_motion = true;
                    if (stat > 1.0) {
                        if (!new_authority) return;
                        under_w = under_wx = 0.0;
                    }
                }
                under_w += 1.0 / var;
                under_wx += x / var;
            };
            // Underexposed: |predicted - reading| against k·σ, the reading's shot noise at the larger
            // of the two (at least 0). Saturated: predicted clearly below the threshold.
            auto contradicts = [&](Seen seen, double reading, double saturated_dn, double predicted, double est_var) {
                double gap = 0.0, var = 0.0;
                bool beyond = true;
                if (seen == Seen::under) {
                    // Above the prediction only 2·k·σ_read clear of black (merge.cpp says why).
                    gap = predicted - reading;
                    beyond = gap >= 0.0 || reading * reading >= 4.0 * k2 * r2;
                    var = std::max({predicted, reading, 0.0}) / g + r2 + est_var;
                } else {
                    gap = predicted - saturated_dn;
                    var = predicted / g + r2 + est_var;
                    beyond = gap < 0.0;
                }
                const double stat = gap * gap / (k2 * var);
                if (beyond && std::abs(stat - 1.0) < 1e-3) out[i].borderline_motion = true;
                return beyond && stat > 1.0;
            };
            for (std::size_t k = 0; k < frames.size(); ++k) {
                const auto& f = frames[k];
                use_frame_noise(f);
                const auto th = o.thresholds.scaled_to(f.white_level_dn);
                const int yraw = f.cfa_dn[i];
                const double d = yraw - f.black_level_dn;
                const double factor = exposure_factor(f.settings);
                const double e = factor * c.vignetting_at(f.settings.f_number, rho);
                const Seen seen = d < th.underexposed_dn ? Seen::under
                                  : d >= th.saturated_dn ? Seen::saturated
                                                         : Seen::valid;
                if (in_sun && o.motion_rejection && o.weighting != MergeWeighting::hat) {
                    if (!authority || factor < exposure_factor(frames[*authority].settings)) {
                        if (seen != Seen::valid && !kept.empty()) {
                            double sd = 0, se = 0;
                            for (const auto& s : kept) {
                                sd += s.w * s.d;
                                se += s.w * s.e;
                            }
                            const double xh = sd / se;
                            const double predicted = xh * e;
                            const double est_var = e * e * (xh * se / g_ref + kept.size() * r2 * w * w) / (se * se);
                            if (contradicts(seen, d, th.saturated_dn, predicted, est_var)) {
                                total_dropped += kept.size();
                                kept.clear();
                            }
                        }
                        authority = k;
                        authority_seen = seen;
                        authority_e = e;
                        authority_d = d;
                        authority_saturated = th.saturated_dn;
                        if (seen == Seen::under) {
                            fold_under(d, e, true);
                        } else {
                            under_w = under_wx = 0.0;
                        }
                    } else if (seen == Seen::under && authority_seen == Seen::under) {
                        fold_under(d, e, false);
                    } else if (seen == Seen::valid && authority_seen != Seen::valid) {
                        const double predicted = d / e * authority_e;
                        const double ratio = authority_e / e;
                        const double est_var = ratio * ratio * (d / g + r2);
                        if (contradicts(authority_seen, authority_d, authority_saturated, predicted, est_var)) {
                            total_dropped += 1;
                            continue;
                        }
                    }
                }
                if (d < th.underexposed_dn) {
                    if (!under_seen || factor > fb_f) {
                        fb_x = d / e;
                        fb_f = factor;
                    }
                    under_seen = true;
                    continue;
                }
                if (d >= th.saturated_dn) {
                    saturated_bound = std::max(saturated_bound, d / e);
                    continue;
                }
                if (kept.empty() || !o.motion_rejection) {
                    kept.push_back({d, e, k, double(th.underexposed_dn), double(th.saturated_dn), w, kr});
                    continue;
                }
                double sd = 0, se = 0;
                std::size_t nearest = kept[0].frame;
                for (const auto& s : kept) {
                    sd += s.w * s.d;
                    se += s.w * s.e;
                    if (rank(s.frame) < rank(nearest)) {
                        nearest = s.frame;
                    }
                }
                const double xh = sd / se;
                const double var =
                    (xh * e / g + r2) / (e * e) + (xh * se / g_ref + kept.size() * r2 * w * w) / (se * se);
                const double stat = (d / e - xh) * (d / e - xh) / (k2 * var);
                if (std::abs(stat - 1.0) < 1e-3) {
                    out[i].borderline_motion = true;
                }
                if (stat > 1.0) {
                    if (rank(k) < rank(nearest)) {
                        total_dropped += kept.size();
                        kept.assign(1, {d, e, k, double(th.underexposed_dn), double(th.saturated_dn), w, kr});
                    } else {
                        total_dropped += 1;
                    }
                } else {
                    kept.push_back({d, e, k, double(th.underexposed_dn), double(th.saturated_dn), w, kr});
                }
            }
            auto& px = out[i];
            if (!kept.empty()) {
                // Pass 1: the shot-noise pilot. Pass 2: linearised inverse-variance weights e - u.
                double sd = 0, se = 0;
                for (const auto& s : kept) {
                    sd += s.w * s.d;
                    se += s.w * s.e;
                }
                const double pilot = sd / se;
                double sk = 0;
                for (const auto& s : kept) sk += s.kr;
                const double u = std::min(u_coefficient / pilot, 0.5 * se / sk);
                double num = 0, den = 0;
                for (const auto& s : kept) {
                    const double weight = o.weighting == MergeWeighting::hat
                                              ? std::min(s.d - s.lo, s.hi - 1.0 - s.d) + 1.0
                                              : s.w * s.e - u * s.kr;
                    num += weight * s.d / s.e;
                    den += weight;
                    if (weight < 0.0) px.negative_weight = true;
                }
                px.value = num / den;
                // A linearised weight below zero (a sample whose read noise outweighs its signal) can
                // leave a non-positive value: the shot-noise pilot instead, as
                // the merge does (MergedMosaic::numeric_fallback_pixels).
                if (o.weighting != MergeWeighting::hat && (!std::isfinite(px.value) || !(px.value > 0.0)))
                    px.value = pilot;
                px.validity = Validity::valid;
            } else if (under_seen) {
                // In the sun's region an underexposed authority's reading is the sun's moment's only sample.
                const bool sun_moment = in_sun && o.motion_rejection && o.weighting != MergeWeighting::hat &&
                                        authority && authority_seen == Seen::under;
                px.value = sun_moment ? std::max(under_wx / under_w, 0.0) : fb_x;
                px.validity = Validity::underexposed_all;
            } else {
                px.value = saturated_bound;
                px.validity = Validity::saturated_all;
            }
        }
    }
    if (dropped != nullptr) {
        *dropped = total_dropped;
    }
    return out;
}

inline MergedMosaic merge_all(const Calibration& c, const std::vector<RawFrame>& frames, const MergeOptions& o = {}) {
    StreamingMerger m(c, c.width_px, c.height_px, o);
    for (const auto& f : frames) {
        m.add(f);
    }
    return m.finish();
}

// `merged` (of `stack` with `options`) against the double-precision reference pixel by pixel, and
// the scalar kernel against AVX2 bit for bit where the CPU has it. For a gtest body (it asserts).
inline void expect_matches_reference_and_kernels_agree(const Calibration& c, const std::vector<RawFrame>& stack,
                                                       const MergeOptions& options, const MergedMosaic& merged) {
    std::uint64_t ref_dropped = 0;
    const auto ref = reference_merge(c, stack, options, &ref_dropped);
    EXPECT_EQ(merged.motion_dropped_samples, ref_dropped);
    for (std::size_t i = 0; i < ref.size(); ++i) {
        ASSERT_FALSE(ref[i].borderline_motion) << "pixel " << i;
        ASSERT_EQ(merged.validity[i], static_cast<std::uint8_t>(ref[i].validity)) << "pixel " << i;
        if (ref[i].validity != Validity::outside_image && ref[i].value > 0.0) {
            ASSERT_NEAR(merged.value[i] / ref[i].value, 1.0, 1e-5) << "pixel " << i;
        }
    }
    if (!merge_avx2_available()) return;
    MergeOptions scalar = options, avx2 = options;
    scalar.kernel = MergeKernel::scalar;
    avx2.kernel = MergeKernel::avx2;
    const MergedMosaic a = merge_all(c, stack, scalar);
    const MergedMosaic b = merge_all(c, stack, avx2);
    EXPECT_EQ(a.value, b.value);
    EXPECT_EQ(a.validity, b.validity);
    EXPECT_EQ(a.motion_dropped_samples, b.motion_dropped_samples);
    EXPECT_EQ(a.sun_region_moment_disagreement, b.sun_region_moment_disagreement);
    EXPECT_EQ(a.sky_time, b.sky_time);
    EXPECT_EQ(a.sun_region_time, b.sun_region_time);
    EXPECT_EQ(a.sky_reference_frame_share, b.sky_reference_frame_share);
    EXPECT_EQ(a.sun_region_reference_frame_share, b.sun_region_reference_frame_share);
}

}  // namespace skyprobe::test
