#include "sky_pass_kernel.hpp"

#include <algorithm>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/clouds.hpp"

namespace skyprobe::products_detail {

namespace {

// The per-pixel work, written without data-dependent branches: a sky's pixels go either way at random,
// and a mispredicted branch per pixel would cost more than the pixel's arithmetic.
template <bool kClassify>
RunSums run_kernel_scalar(const RunInputs& in) {
    const double w0 = in.luminance_weights[0], w1 = in.luminance_weights[1], w2 = in.luminance_weights[2];
    const double s0 = in.sun_dir[0], s1 = in.sun_dir[1], s2 = in.sun_dir[2];
    const double cos_search = in.cos_search, cos_exclusion = in.cos_exclusion;
    const std::uint8_t* const validity = in.validity;
    const float* const rgb = in.rgb;
    const float* const d = in.direction;
    const double* const omega_sr = in.omega_sr;
    std::uint8_t* const mask = in.mask;
    const CloudReference::Row* const clouds = in.clouds;
    const int n = in.length, x0 = in.x_begin;
    double ghi = 0.0, fn = 0.0, fe = 0.0, fs = 0.0, fw = 0.0, classified_sr = 0.0, cloud_sr = 0.0;
    int saturated = 0, near_sun = 0;
    for (int i = 0; i < n; ++i) {
        const std::uint8_t v = validity[i];
        const double l = w0 * rgb[3 * i] + w1 * rgb[3 * i + 1] + w2 * rgb[3 * i + 2];
        const double inside = v != static_cast<std::uint8_t>(Validity::outside_image) ? 1.0 : 0.0;
        const double omega = omega_sr[i] * inside;
        const double e = l * omega;
        const double east = d[3 * i], north = d[3 * i + 1], up = d[3 * i + 2];
        ghi += e * up;
        fn += e * std::max(0.0, north);
        fe += e * std::max(0.0, east);
        fs += e * std::max(0.0, -north);
        fw += e * std::max(0.0, -east);
        saturated += v == static_cast<std::uint8_t>(Validity::saturated_all) ? 1 : 0;
        const double to_sun = east * s0 + north * s1 + up * s2;
        near_sun += (to_sun >= cos_search) & (inside > 0.0) ? 1 : 0;
        if constexpr (kClassify) {
            const bool classified = (v == static_cast<std::uint8_t>(Validity::valid)) & (to_sun < cos_exclusion);
            const bool cloud = clouds->is_cloud(x0 + i, &rgb[3 * i], l);
            const double counted_sr = classified ? omega : 0.0;
            classified_sr += counted_sr;
            cloud_sr += cloud ? counted_sr : 0.0;
            static_assert(static_cast<int>(CloudClass::clear) == 0 && static_cast<int>(CloudClass::cloud) == 1);
            const std::uint8_t unclassified = v == static_cast<std::uint8_t>(Validity::outside_image)
                                                  ? static_cast<std::uint8_t>(CloudClass::not_sky)
                                                  : static_cast<std::uint8_t>(CloudClass::unknown);
            mask[i] = classified ? static_cast<std::uint8_t>(cloud) : unclassified;
        }
    }
    return {ghi, fn, fe, fs, fw, classified_sr, cloud_sr, saturated, near_sun};
}

}  // namespace

RunSums run_kernel(const RunInputs& in) { return in.mask ? run_kernel_scalar<true>(in) : run_kernel_scalar<false>(in); }

}  // namespace skyprobe::products_detail
