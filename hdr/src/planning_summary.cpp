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

namespace {

// 4096 bins from the float's exponent and top 4 mantissa bits: monotonic in the value.
std::size_t bin_of(double v) {
    if (!(v > 0.0)) {
        return 0;
    }
    const float f = static_cast<float>(std::min(v, 3.0e38));
    return static_cast<std::size_t>(std::bit_cast<std::uint32_t>(f) >> 19);
}

double value_of_bin(std::size_t bin) {
    if (bin == 0) {
        return 0.0;
    }
    return std::bit_cast<float>(static_cast<std::uint32_t>((bin << 19) | (1u << 18)));
}

// The largest value a bin holds.
double top_of_bin(std::size_t bin) { return std::bit_cast<float>(static_cast<std::uint32_t>((bin + 1) << 19)); }

// The sky sites as the summary reads them: inside the image circle and above the horizon mask (one
// direction per 2x2 block), each with the smallest and largest vignetting the merged apertures give it.
class SkySites {
public:
    SkySites(const MergedMosaic& m, const Calibration& cal)
        : m_(m), cal_(cal), horizon_(!cal.horizon_min_elevation_deg.empty()) {}

    bool block_is_sky(int x_even, int y_even) const {
        if (!horizon_) return true;
        const auto d = cal_.direction_of_pixel(x_even + 0.5, y_even + 0.5);
        return d && cal_.is_sky(*d);
    }
    bool is_sky(int x, int y) const {
        return m_.validity_at(x, y) != Validity::outside_image && block_is_sky(x & ~1, y & ~1);
    }
    // The site's value times the darkest and the brightest vignetting of the merged apertures.
    struct Vignetted {
        double low = 0.0;
        double high = 0.0;
        double brightest_vignetting = 0.0;
    };
    Vignetted vignetted(int x, int y) const {
        const double rho =
            std::hypot(x + 0.5 - cal_.fisheye.center_x_px, y + 0.5 - cal_.fisheye.center_y_px) / cal_.fisheye.radius_px;
        double v_min = std::numeric_limits<double>::infinity();
        double v_max = 0.0;
        for (const double f : m_.f_numbers) {
            const double vig = cal_.vignetting_at(f, std::min(rho, 1.0));
            v_min = std::min(v_min, vig);
            v_max = std::max(v_max, vig);
        }
        const double value = m_.value_at(x, y);
        return {value * v_min, value * v_max, v_max};
    }

private:
    const MergedMosaic& m_;
    const Calibration& cal_;
    bool horizon_;
};

// Sites whose centre lies within a disc's larger semi-axis plus this of its centre are the disc's:
// its footprint reaches a site up to half a pixel's diagonal (0.71 px) beyond the semi-axis, and the
// rest covers the centre's estimate (an unresolved disc's is its brightest site's centre).
constexpr double kDiscZoneGuardPx = 1.0;
// The next probe's zone is centred on its own estimate of the disc, which (for an unresolved disc, the
// brightest site's centre) may lie this much nearer a site than the disc's true centre: its aureole
// beyond the zone is extrapolated that much nearer the disc.
constexpr double kCentreUncertaintyPx = 1.0;
// The aureole's rise toward the disc, per pixel, is taken as at most this when the second ring is dark.
constexpr double kMaxAureoleRisePerPx = 4.0;

// The brightest site the next probe can record outside its disc's zone: the brightest sky site of
// `high_hist` (the sky's vignetted values, modified: the zone's sites are taken out) beyond the zone
// around `disc`, and the aureole's brightest just outside the zone, where the next probe's disc may
// put a site: the first ring's brightest extrapolated to the zone's edge at the slope between the
// first and the second ring (each a pixel wide). With it, how many sky sites the zone holds.
struct BeyondDisc {
    double brightest = 0.0;
    std::uint64_t zone_sites = 0;
};

BeyondDisc brightest_beyond_disc(const MergedMosaic& m, const SkySites& sites, const SolarDiscImage& disc,
                                 std::vector<std::uint64_t>& high_hist) {
    const double zone_px = std::max(disc.radial_semi_axis_px, disc.tangential_semi_axis_px) + kDiscZoneGuardPx;
    const int reach = static_cast<int>(std::ceil(zone_px + 2.0));
    const int x0 = std::max(0, static_cast<int>(std::floor(disc.centre_x_px)) - reach);
    const int x1 = std::min(m.width_px - 1, static_cast<int>(std::floor(disc.centre_x_px)) + reach);
    const int y0 = std::max(0, static_cast<int>(std::floor(disc.centre_y_px)) - reach);
    const int y1 = std::min(m.height_px - 1, static_cast<int>(std::floor(disc.centre_y_px)) + reach);
    double ring1 = 0.0, ring1_distance_px = zone_px, ring2 = 0.0;
    std::uint64_t zone_sites = 0;
    for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
            if (!sites.is_sky(x, y)) continue;
            const double high = sites.vignetted(x, y).high;
            const double d_px = std::hypot(x + 0.5 - disc.centre_x_px, y + 0.5 - disc.centre_y_px);
            if (d_px < zone_px) {
                // The first pass counted this site with the same test and value, in the same bin.
                std::uint64_t& in_bin = high_hist[bin_of(high)];
                if (in_bin > 0) --in_bin;
                ++zone_sites;
            } else if (d_px < zone_px + 1.0) {
                if (high > ring1) {
                    ring1 = high;
                    ring1_distance_px = d_px;
                }
            } else if (d_px < zone_px + 2.0) {
                ring2 = std::max(ring2, high);
            }
        }
    }
    double beyond = 0.0;
    for (std::size_t b = high_hist.size(); b-- > 1;) {
        if (high_hist[b] > 0) {
            beyond = top_of_bin(b);
            break;
        }
    }
    const double rise_per_px =
        ring2 > 0.0 ? std::clamp(ring1 / ring2, 1.0, kMaxAureoleRisePerPx) : kMaxAureoleRisePerPx;
    return {std::max(beyond, ring1 * std::pow(rise_per_px, ring1_distance_px - zone_px + kCentreUncertaintyPx)),
            zone_sites};
}

}  // namespace

SkyRadianceSummary summarize_for_planning(const MergedMosaic& m, const Calibration& cal, UtcTime captured_at) {
    if (m.value.size() != static_cast<std::size_t>(m.width_px) * static_cast<std::size_t>(m.height_px) ||
        m.validity.size() != m.value.size() || m.f_numbers.empty()) {
        throw std::invalid_argument("summarize_for_planning: the mosaic is empty or inconsistent");
    }
    const SkySites sites(m, cal);
    std::vector<std::uint64_t> low_hist(4096, 0);
    std::vector<std::uint64_t> high_hist(4096, 0);
    SkyRadianceSummary s;
    s.captured_at = captured_at;
    std::uint64_t count = 0;
    int brightest_x = -1, brightest_y = -1;
    double brightest_vignetting = 1.0;
    for (int y = 0; y < m.height_px; y += 2) {
        for (int x = 0; x < m.width_px; x += 2) {
            // The horizon test per 2x2 block: one direction for four samples.
            if (!sites.block_is_sky(x, y)) {
                continue;
            }
            for (int k = 0; k < 4; ++k) {
                const int xx = x + (k & 1);
                const int yy = y + (k >> 1);
                const Validity v = m.validity_at(xx, yy);
                if (v == Validity::outside_image) {
                    continue;
                }
                const auto site = sites.vignetted(xx, yy);
                ++low_hist[bin_of(site.low)];
                ++high_hist[bin_of(site.high)];
                ++count;
                if (site.high > s.brightest_site_dn_per_exposure) {
                    s.brightest_site_dn_per_exposure = site.high;
                    brightest_x = xx;
                    brightest_y = yy;
                    brightest_vignetting = site.brightest_vignetting;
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
    s.peak_dn_per_exposure = s.brightest_site_dn_per_exposure;
    // A sky with no site above zero (a noise-free night) has no brightest site to fit a disc around.
    const auto disc = brightest_x >= 0 ? estimate_disc_peak(m, cal, brightest_x, brightest_y) : std::nullopt;
    if (disc) {
        // Only ever raised: the brightest site as recorded is a floor the next probe's can reach.
        s.peak_dn_per_exposure = std::max(s.peak_dn_per_exposure, disc->centred_peak * brightest_vignetting);
        const BeyondDisc beyond = brightest_beyond_disc(m, sites, disc->disc, high_hist);
        s.beyond_disc_dn_per_exposure = std::min(s.peak_dn_per_exposure, beyond.brightest);
        s.disc_zone_sites = beyond.zone_sites;
        spdlog::debug(
            "event=planning_peak recorded={:.4g} centred={:.4g} beyond_disc={:.4g} flux_rgb={:.4g},{:.4g},{:.4g} "
            "share={:.4f} centre_px={:.3f},{:.3f} residual={:.4f}",
            disc->recorded_peak, disc->centred_peak, s.beyond_disc_dn_per_exposure, disc->flux[0], disc->flux[1],
            disc->flux[2], disc->largest_pixel_share, disc->disc.centre_x_px, disc->disc.centre_y_px,
            disc->residual_fraction);
    }
    return s;
}

}  // namespace skyprobe
