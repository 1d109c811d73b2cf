#include "skyprobe/hdr/planning_summary.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include <spdlog/spdlog.h>

#include "skyprobe/hdr/solar_disc.hpp"

namespace skyprobe {

SkyRadianceSummary summarize_for_planning(const MergedMosaic& m, const Calibration& cal, UtcTime captured_at) {
    if (m.value.size() != static_cast<std::size_t>(m.width_px) * static_cast<std::size_t>(m.height_px) ||
        m.validity.size() != m.value.size() || m.f_numbers.empty()) {
        throw std::invalid_argument("summarize_for_planning: the mosaic is empty or inconsistent");
    }
    const bool horizon = !cal.horizon_min_elevation_deg.empty();
    // 4096 bins from the float's exponent and top 4 mantissa bits: monotonic in the value.
    std::vector<std::uint64_t> low_hist(4096, 0);
    std::vector<std::uint64_t> high_hist(4096, 0);
    auto bin_of = [](double v) -> std::size_t {
        if (!(v > 0.0)) {
            return 0;
        }
        const float f = static_cast<float>(std::min(v, 3.0e38));
        return static_cast<std::size_t>(std::bit_cast<std::uint32_t>(f) >> 19);
    };
    auto value_of_bin = [](std::size_t bin) -> double {
        if (bin == 0) {
            return 0.0;
        }
        return std::bit_cast<float>(static_cast<std::uint32_t>((bin << 19) | (1u << 18)));
    };
    SkyRadianceSummary s;
    s.captured_at = captured_at;
    std::uint64_t count = 0;
    int brightest_x = -1, brightest_y = -1;
    double brightest_vignetting = 1.0;
    for (int y = 0; y < m.height_px; y += 2) {
        for (int x = 0; x < m.width_px; x += 2) {
            // The horizon test per 2x2 block: one direction for four samples.
            if (horizon) {
                const auto d = cal.direction_of_pixel(x + 0.5, y + 0.5);
                if (!d || !cal.is_sky(*d)) {
                    continue;
                }
            }
            for (int k = 0; k < 4; ++k) {
                const int xx = x + (k & 1);
                const int yy = y + (k >> 1);
                const Validity v = m.validity_at(xx, yy);
                if (v == Validity::outside_image) {
                    continue;
                }
                const double rho = std::hypot(xx + 0.5 - cal.fisheye.center_x_px, yy + 0.5 - cal.fisheye.center_y_px) /
                                   cal.fisheye.radius_px;
                double v_min = std::numeric_limits<double>::infinity();
                double v_max = 0.0;
                for (const double f : m.f_numbers) {
                    const double vig = cal.vignetting_at(f, std::min(rho, 1.0));
                    v_min = std::min(v_min, vig);
                    v_max = std::max(v_max, vig);
                }
                const double value = m.value_at(xx, yy);
                ++low_hist[bin_of(value * v_min)];
                ++high_hist[bin_of(value * v_max)];
                ++count;
                if (value * v_max > s.brightest_site_dn_per_exposure) {
                    s.brightest_site_dn_per_exposure = value * v_max;
                    brightest_x = xx;
                    brightest_y = yy;
                    brightest_vignetting = v_max;
                }
                if (v == Validity::saturated_all) {
                    s.peak_is_lower_bound = true;
                }
            }
        }
    }
    if (count == 0) {
        return s;  // no sky: an invalid summary, the strategy falls back to metering
    }
    s.peak_dn_per_exposure = s.brightest_site_dn_per_exposure;
    // A sky with no site above zero (a noise-free night) has no brightest site to fit a disc around.
    const auto disc = brightest_x >= 0 ? estimate_disc_peak(m, cal, brightest_x, brightest_y) : std::nullopt;
    if (disc) {
        // Only ever raised: the brightest site as recorded is a floor the next probe's can reach.
        s.peak_dn_per_exposure = std::max(s.peak_dn_per_exposure, disc->centred_peak * brightest_vignetting);
        spdlog::debug(
            "event=planning_peak recorded={:.4g} centred={:.4g} flux_rgb={:.4g},{:.4g},{:.4g} share={:.4f} "
            "centre_px={:.3f},{:.3f} residual={:.4f}",
            disc->recorded_peak, disc->centred_peak, disc->flux[0], disc->flux[1], disc->flux[2],
            disc->largest_pixel_share, disc->disc.centre_x_px, disc->disc.centre_y_px, disc->residual_fraction);
    }
    auto percentile = [&](const std::vector<std::uint64_t>& hist, double q) {
        const auto target = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count)));
        std::uint64_t cumulative = 0;
        for (std::size_t b = 0; b < hist.size(); ++b) {
            cumulative += hist[b];
            if (cumulative >= std::max<std::uint64_t>(target, 1)) {
                return value_of_bin(b);
            }
        }
        return value_of_bin(hist.size() - 1);
    };
    s.low_dn_per_exposure = percentile(low_hist, kPlanningLowPercentile);
    s.high_dn_per_exposure = percentile(high_hist, kPlanningHighPercentile);
    return s;
}

}  // namespace skyprobe
