#include "skyprobe/bench_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace skyprobe::bench {
namespace {

// Neumaier-compensated sum: the integrals add millions of terms spanning 20+ stops.
class CompensatedSum {
public:
    void add(double x) {
        const double t = sum_ + x;
        carry_ += std::abs(sum_) >= std::abs(x) ? (sum_ - t) + x : (x - t) + sum_;
        sum_ = t;
    }
    double value() const { return sum_ + carry_; }

private:
    double sum_ = 0.0;
    double carry_ = 0.0;
};

// What one probe pixel is: a sky direction (or none) with its solid angle.
struct PixelGeometry {
    bool sky = false;
    std::array<double, 3> unit{};
    double solid_angle_sr = 0.0;
};

// A grid pixel whose footprint crosses the image circle mixes sky with the dark outside (and a
// half-size demosaic flags it outside_image), so only pixels wholly inside are scored, for every
// tool alike: the pixel's corner farthest out must be inside the circle.
constexpr double kHalfDiagonalPx = 0.7072;

PixelGeometry pixel_geometry(const Calibration& cal, int x, int y) {
    PixelGeometry g;
    const double dx = x + 0.5 - cal.fisheye.center_x_px;
    const double dy = y + 0.5 - cal.fisheye.center_y_px;
    const double r = std::sqrt(dx * dx + dy * dy);
    if (r + kHalfDiagonalPx > cal.fisheye.radius_px) return g;
    const auto d = cal.direction_of_pixel(x, y);  // takes the index; adds the half pixel itself
    if (!d || !cal.is_sky(*d)) return g;
    g.sky = true;
    g.unit = to_unit_vector(*d);
    g.solid_angle_sr = cal.pixel_solid_angle_sr(r / cal.fisheye.radius_px);
    return g;
}

bool outside_for_probe(const std::vector<std::uint8_t>* validity, std::size_t i) {
    return validity && (*validity)[i] == static_cast<std::uint8_t>(Validity::outside_image);
}

double dot(const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

double relative_difference(double probe, double truth) { return std::abs(probe - truth) / truth; }

void check_sizes(std::size_t probe, std::size_t truth, const Calibration& cal) {
    const auto n = static_cast<std::size_t>(cal.width_px) * static_cast<std::size_t>(cal.height_px);
    if (probe != n || truth != n) {
        throw std::invalid_argument("score: probe (" + std::to_string(probe) + ") and truth (" +
                                    std::to_string(truth) + ") pixel counts must both equal the grid's " +
                                    std::to_string(cal.width_px) + "x" + std::to_string(cal.height_px));
    }
}

}  // namespace

Calibration calibration_for_geometry(const Calibration& calibration, const FisheyeGeometry& fisheye, int width_px,
                                     int height_px) {
    Calibration c = calibration;
    c.fisheye = fisheye;
    c.width_px = width_px;
    c.height_px = height_px;
    return c;
}

std::vector<double> luminance_on_grid(const LinearImage& image, const Rgb& w, const FisheyeGeometry& grid,
                                      int grid_width_px, int grid_height_px) {
    if (std::abs(image.fisheye.north_azimuth_deg - grid.north_azimuth_deg) > 1e-9) {
        throw std::invalid_argument("luminance_on_grid: the image's north azimuth differs from the probe's");
    }
    if (image.fisheye.radius_px <= 0.0 || grid.radius_px <= 0.0) {
        throw std::invalid_argument("luminance_on_grid: fisheye radius_px must be positive");
    }
    const auto n_grid = static_cast<std::size_t>(grid_width_px) * static_cast<std::size_t>(grid_height_px);
    std::vector<double> sum(n_grid, 0.0);
    std::vector<std::uint32_t> count(n_grid, 0);
    const double scale = grid.radius_px / image.fisheye.radius_px;  // grid pixels per image pixel
    for (int y = 0; y < image.height_px; ++y) {
        const double gy = grid.center_y_px + (y + 0.5 - image.fisheye.center_y_px) * scale;
        const auto iy = static_cast<long>(std::floor(gy));
        if (iy < 0 || iy >= grid_height_px) continue;
        for (int x = 0; x < image.width_px; ++x) {
            const double gx = grid.center_x_px + (x + 0.5 - image.fisheye.center_x_px) * scale;
            const auto ix = static_cast<long>(std::floor(gx));
            if (ix < 0 || ix >= grid_width_px) continue;
            const std::size_t s = 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width_px) +
                                       static_cast<std::size_t>(x));
            const std::size_t g = static_cast<std::size_t>(iy) * static_cast<std::size_t>(grid_width_px) +
                                  static_cast<std::size_t>(ix);
            sum[g] += w[0] * image.rgb[s] + w[1] * image.rgb[s + 1] + w[2] * image.rgb[s + 2];
            ++count[g];
        }
    }
    for (std::size_t i = 0; i < n_grid; ++i) sum[i] = count[i] ? sum[i] / count[i] : 0.0;
    return sum;
}

std::vector<double> probe_luminance(const Probe& probe) {
    const auto n = static_cast<std::size_t>(probe.width_px) * static_cast<std::size_t>(probe.height_px);
    if (probe.rgb_cd_m2.size() != 3 * n) throw std::invalid_argument("probe: rgb_cd_m2 size is not 3*width*height");
    std::vector<double> lum(n);
    const auto& w = probe.luminance_weights;
    for (std::size_t i = 0; i < n; ++i) {
        lum[i] = w[0] * probe.rgb_cd_m2[3 * i] + w[1] * probe.rgb_cd_m2[3 * i + 1] + w[2] * probe.rgb_cd_m2[3 * i + 2];
    }
    return lum;
}

double fit_relative_scale(const std::vector<double>& probe, const std::vector<double>& truth, const Calibration& cal,
                          const SkyDirection& sun, double exclusion_deg) {
    check_sizes(probe.size(), truth.size(), cal);
    const auto sun_unit = to_unit_vector(sun);
    const double cos_exclusion = std::cos(exclusion_deg * std::numbers::pi / 180.0);
    CompensatedSum ratio, ratio2;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) +
                                  static_cast<std::size_t>(x);
            if (!(truth[i] > 0.0) || !(probe[i] > 0.0) || !std::isfinite(probe[i])) continue;
            const PixelGeometry g = pixel_geometry(cal, x, y);
            if (!g.sky || dot(g.unit, sun_unit) > cos_exclusion) continue;
            const double r = probe[i] / truth[i];
            ratio.add(r);
            ratio2.add(r * r);
        }
    }
    if (!(ratio2.value() > 0.0)) throw std::invalid_argument("scale fit: no sky pixel where probe and truth are positive");
    return ratio.value() / ratio2.value();
}

SkyMetrics score_luminance(const std::vector<double>& probe_in, const std::vector<std::uint8_t>* validity,
                           const std::vector<double>& truth, const Calibration& cal, const SkyDirection& sun,
                           const ScoreOptions& options) {
    check_sizes(probe_in.size(), truth.size(), cal);
    SkyMetrics m;
    m.scale_applied = options.fit_global_scale
                          ? fit_relative_scale(probe_in, truth, cal, sun, options.sun_exclusion_deg)
                          : 1.0;
    const auto sun_unit = to_unit_vector(sun);
    const double cos_exclusion = std::cos(options.sun_exclusion_deg * std::numbers::pi / 180.0);
    const double cos_cone = std::cos(options.sun_cone_deg * std::numbers::pi / 180.0);
    CompensatedSum sq, ghi_p, ghi_t, sun_p, sun_t;
    std::vector<double> abs_err;
    std::uint64_t sky = 0, no_sample = 0;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) +
                                  static_cast<std::size_t>(x);
            const PixelGeometry g = pixel_geometry(cal, x, y);
            if (!g.sky || outside_for_probe(validity, i)) continue;
            ++sky;
            if (validity && ((*validity)[i] == static_cast<std::uint8_t>(Validity::saturated_all) ||
                             (*validity)[i] == static_cast<std::uint8_t>(Validity::underexposed_all))) {
                ++no_sample;
            }
            // A non-finite probe value scores as a total miss rather than poisoning the sums.
            const double p = std::isfinite(probe_in[i]) ? probe_in[i] * m.scale_applied : 0.0;
            const double cos_zenith = std::max(0.0, g.unit[2]);
            ghi_p.add(p * cos_zenith * g.solid_angle_sr);
            ghi_t.add(truth[i] * cos_zenith * g.solid_angle_sr);
            const double cos_sun = dot(g.unit, sun_unit);
            if (cos_sun > cos_cone) {
                sun_p.add(p * cos_sun * g.solid_angle_sr);
                sun_t.add(truth[i] * cos_sun * g.solid_angle_sr);
            }
            if (cos_sun > cos_exclusion || !(truth[i] > 0.0)) continue;
            const double e = relative_difference(p, truth[i]);
            sq.add(e * e);
            abs_err.push_back(e);
        }
    }
    m.scored_pixels = abs_err.size();
    if (!abs_err.empty()) {
        m.sky_rel_rms = std::sqrt(sq.value() / static_cast<double>(abs_err.size()));
        const auto k = static_cast<std::size_t>(std::floor(0.99 * static_cast<double>(abs_err.size() - 1)));
        std::nth_element(abs_err.begin(), abs_err.begin() + static_cast<std::ptrdiff_t>(k), abs_err.end());
        m.sky_rel_p99 = abs_err[k];
    }
    m.no_sample_fraction = sky ? static_cast<double>(no_sample) / static_cast<double>(sky) : 0.0;
    m.ghi_probe_lux = ghi_p.value();
    m.ghi_truth_lux = ghi_t.value();
    m.ghi_err = m.ghi_truth_lux > 0.0 ? relative_difference(m.ghi_probe_lux, m.ghi_truth_lux) : 0.0;
    m.sun_energy_probe_lux = sun_p.value();
    m.sun_energy_truth_lux = sun_t.value();
    // Below the horizon (twilight) the cone holds no truth energy: the error is undefined, not zero.
    if (m.sun_energy_truth_lux > 0.0) m.sun_energy_err = relative_difference(m.sun_energy_probe_lux, m.sun_energy_truth_lux);
    return m;
}

}  // namespace skyprobe::bench
