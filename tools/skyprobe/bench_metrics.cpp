#include "skyprobe/bench_metrics.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/integrals.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe::bench {
namespace {

// What one grid pixel is: a sky direction (or none) with its unit vector.
struct PixelGeometry {
    bool sky = false;
    std::array<double, 3> unit{};
};

// A grid pixel whose footprint crosses the image circle mixes sky with the dark outside (and a
// half-size demosaic flags it outside_image), so only pixels wholly inside are scored, for every
// tool alike: the pixel's corner farthest out must be inside the circle.
constexpr double kHalfDiagonalPx = 0.7072;

PixelGeometry pixel_geometry(const Calibration& cal, int x, int y) {
    PixelGeometry g;
    const double dx = x + 0.5 - cal.fisheye.center_x_px;
    const double dy = y + 0.5 - cal.fisheye.center_y_px;
    if (std::sqrt(dx * dx + dy * dy) + kHalfDiagonalPx > cal.fisheye.radius_px) return g;
    const auto d = cal.direction_of_pixel(x, y);  // takes the index; adds the half pixel itself
    if (!d || !cal.is_sky(*d)) return g;
    g.sky = true;
    g.unit = to_unit_vector(*d);
    return g;
}

std::uint8_t code(Validity v) { return static_cast<std::uint8_t>(v); }

double dot(const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

double relative_difference(double probe, double truth) { return std::abs(probe - truth) / truth; }

void check_sizes(std::size_t probe, std::size_t truth, const std::vector<std::uint8_t>* validity,
                 const Calibration& cal) {
    const auto n = static_cast<std::size_t>(cal.width_px) * static_cast<std::size_t>(cal.height_px);
    if (probe != n || truth != n || (validity && validity->size() != n)) {
        throw std::invalid_argument("score: probe (" + std::to_string(probe) + "), truth (" + std::to_string(truth) +
                                    ") and validity (" + std::to_string(validity ? validity->size() : n) +
                                    ") pixel counts must all equal the grid's " + std::to_string(cal.width_px) + "x" +
                                    std::to_string(cal.height_px));
    }
}

// A luminance grid as a Probe (luminance in R, weights {1, 0, 0}) so the bench integrates through
// hdr/integrals.hpp exactly as production does. Pixels outside the scored set are marked
// outside_image, which the integrals skip; the others keep their validity code, so an integral
// over a pixel saturated in every frame comes back as a lower bound.
Probe as_probe(const std::vector<double>& lum_cd_m2, const std::vector<std::uint8_t>& validity,
               const Calibration& cal) {
    Probe p;
    p.width_px = cal.width_px;
    p.height_px = cal.height_px;
    p.fisheye = cal.fisheye;
    p.luminance_weights = {1.0, 0.0, 0.0};
    p.validity = validity;
    p.rgb_cd_m2.assign(3 * lum_cd_m2.size(), 0.0f);
    for (std::size_t i = 0; i < lum_cd_m2.size(); ++i) {
        if (validity[i] != code(Validity::outside_image)) p.rgb_cd_m2[3 * i] = static_cast<float>(lum_cd_m2[i]);
    }
    return p;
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
            const std::size_t g =
                static_cast<std::size_t>(iy) * static_cast<std::size_t>(grid_width_px) + static_cast<std::size_t>(ix);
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

std::vector<std::uint8_t> sun_cone_mask(const Calibration& cal, const SkyDirection& sun, double cone_deg) {
    const auto sun_unit = to_unit_vector(sun);
    const double cos_cone = std::cos(cone_deg * std::numbers::pi / 180.0);
    std::vector<std::uint8_t> mask(static_cast<std::size_t>(cal.width_px) * static_cast<std::size_t>(cal.height_px), 0);
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const auto d = cal.direction_of_pixel(x, y);
            if (d && dot(to_unit_vector(*d), sun_unit) > cos_cone) {
                mask[static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) +
                     static_cast<std::size_t>(x)] = 1;
            }
        }
    }
    return mask;
}

std::vector<double> compose_truth(const std::vector<double>& sky_truth, const std::vector<double>& sun_truth,
                                  const Calibration& cal, const SkyDirection& sun, double cone_deg) {
    check_sizes(sky_truth.size(), sun_truth.size(), nullptr, cal);
    const std::vector<std::uint8_t> mask = sun_cone_mask(cal, sun, cone_deg);
    std::vector<double> out = sky_truth;
    for (std::size_t i = 0; i < out.size(); ++i) {
        if (mask[i]) out[i] = sun_truth[i];
    }
    return out;
}

double fit_relative_scale(const std::vector<double>& probe, const std::vector<std::uint8_t>* validity,
                          const std::vector<double>& truth, const Calibration& cal, const SkyDirection& sun,
                          double exclusion_deg) {
    check_sizes(probe.size(), truth.size(), validity, cal);
    const auto sun_unit = to_unit_vector(sun);
    const double cos_exclusion = std::cos(exclusion_deg * std::numbers::pi / 180.0);
    NeumaierSum ratio, ratio2;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) + static_cast<std::size_t>(x);
            if (validity && (*validity)[i] != code(Validity::valid)) continue;
            if (!(truth[i] > 0.0) || !(probe[i] > 0.0) || !std::isfinite(probe[i])) continue;
            const PixelGeometry g = pixel_geometry(cal, x, y);
            if (!g.sky || dot(g.unit, sun_unit) > cos_exclusion) continue;
            const double r = probe[i] / truth[i];
            ratio.add(r);
            ratio2.add(r * r);
        }
    }
    if (!(ratio2.value() > 0.0))
        throw std::invalid_argument("scale fit: no sky pixel where probe and truth are positive");
    return ratio.value() / ratio2.value();
}

namespace {

SkyMetrics score(const std::vector<double>& probe_in, const std::vector<std::uint8_t>* validity,
                 const std::vector<double>& truth, const std::vector<double>* sampled, const Calibration& cal,
                 const SkyDirection& sun, const ScoreOptions& options) {
    check_sizes(probe_in.size(), truth.size(), validity, cal);
    if (sampled) check_sizes(probe_in.size(), sampled->size(), validity, cal);
    SkyMetrics m;
    m.scale_applied = options.fit_global_scale
                          ? fit_relative_scale(probe_in, validity, truth, cal, sun, options.sun_exclusion_deg)
                          : 1.0;
    const auto sun_unit = to_unit_vector(sun);
    const double cos_exclusion = std::cos(options.sun_exclusion_deg * std::numbers::pi / 180.0);
    const std::vector<std::uint8_t> outside(probe_in.size(), code(Validity::outside_image));
    // Both sides integrate the same pixels: the probe keeps its validity codes (saturated pixels make
    // its integrals lower bounds), the truth is valid wherever the probe is scored.
    std::vector<double> probe_lum(probe_in.size(), 0.0);
    std::vector<std::uint8_t> probe_codes = outside, truth_codes = outside;
    NeumaierSum sq, no_sample_sq, sampling_sq;
    std::vector<double> abs_err;
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) + static_cast<std::size_t>(x);
            const std::uint8_t v = validity ? (*validity)[i] : code(Validity::valid);
            if (v == code(Validity::outside_image)) continue;
            const PixelGeometry g = pixel_geometry(cal, x, y);
            if (!g.sky) continue;
            ++m.sky_pixels;
            probe_codes[i] = v;
            truth_codes[i] = code(Validity::valid);
            m.saturated_pixels += v == code(Validity::saturated_all);
            m.underexposed_pixels += v == code(Validity::underexposed_all);
            // A non-finite value is no sample: it integrates as zero (a total miss) and is counted.
            const bool finite = std::isfinite(probe_in[i]);
            m.non_finite_pixels += !finite;
            const double p = finite ? probe_in[i] * m.scale_applied : 0.0;
            probe_lum[i] = p;
            // The sky error is over pixels with a valid sample only; the others are counted in
            // no_sample_fraction and their own error is kept apart, never mixed in.
            if (!finite || dot(g.unit, sun_unit) > cos_exclusion || !(truth[i] > 0.0)) continue;
            const double e = relative_difference(p, truth[i]);
            if (v == code(Validity::valid)) {
                sq.add(e * e);
                if (sampled) {
                    const double es = relative_difference((*sampled)[i], truth[i]);
                    sampling_sq.add(es * es);
                }
                abs_err.push_back(e);
            } else {
                no_sample_sq.add(e * e);
                ++m.no_sample_scored_pixels;
            }
        }
    }
    m.scored_pixels = abs_err.size();
    if (!abs_err.empty()) {
        m.sky_rel_rms = std::sqrt(sq.value() / static_cast<double>(abs_err.size()));
        if (sampled) m.sky_sampling_rel_rms = std::sqrt(sampling_sq.value() / static_cast<double>(abs_err.size()));
        const auto k = static_cast<std::size_t>(std::floor(0.99 * static_cast<double>(abs_err.size() - 1)));
        std::nth_element(abs_err.begin(), abs_err.begin() + static_cast<std::ptrdiff_t>(k), abs_err.end());
        m.sky_rel_p99 = abs_err[k];
    }
    if (m.no_sample_scored_pixels > 0) {
        m.no_sample_rel_rms = std::sqrt(no_sample_sq.value() / static_cast<double>(m.no_sample_scored_pixels));
    }
    const std::uint64_t no_sample = m.saturated_pixels + m.underexposed_pixels + m.non_finite_pixels;
    m.no_sample_fraction = m.sky_pixels ? static_cast<double>(no_sample) / static_cast<double>(m.sky_pixels) : 0.0;

    const Probe probe_grid = as_probe(probe_lum, probe_codes, cal);
    const Probe truth_grid = as_probe(truth, truth_codes, cal);
    const ProbeIntegral ghi_p = global_horizontal_illuminance(probe_grid, cal);
    const ProbeIntegral sun_p = sun_energy(probe_grid, cal, sun, options.circumsolar_deg);
    m.ghi_probe_lux = ghi_p.luminance_lx;
    m.ghi_truth_lux = global_horizontal_illuminance(truth_grid, cal).luminance_lx;
    m.ghi_lower_bound = ghi_p.lower_bound;
    m.sun_energy_probe_lux = sun_p.luminance_lx;
    m.sun_energy_truth_lux = sun_energy(truth_grid, cal, sun, options.circumsolar_deg).luminance_lx;
    m.sun_energy_lower_bound = sun_p.lower_bound;
    // The reference the probe is scored against for the integrals: the sampled truth when there is one
    // (a perfect merge's), else the scene's. Its difference from the scene's is reported apart.
    double ghi_reference_lux = m.ghi_truth_lux, sun_reference_lux = m.sun_energy_truth_lux;
    if (sampled) {
        const Probe sampled_grid = as_probe(*sampled, truth_codes, cal);
        m.ghi_sampled_lux = global_horizontal_illuminance(sampled_grid, cal).luminance_lx;
        m.sun_energy_sampled_lux = sun_energy(sampled_grid, cal, sun, options.circumsolar_deg).luminance_lx;
        ghi_reference_lux = m.ghi_sampled_lux;
        sun_reference_lux = m.sun_energy_sampled_lux;
        if (m.ghi_truth_lux > 0.0) m.ghi_sampling_err = (m.ghi_sampled_lux - m.ghi_truth_lux) / m.ghi_truth_lux;
        if (m.sun_energy_truth_lux > 0.0)
            m.sun_sampling_err = (m.sun_energy_sampled_lux - m.sun_energy_truth_lux) / m.sun_energy_truth_lux;
    }
    m.ghi_err = ghi_reference_lux > 0.0 ? relative_difference(m.ghi_probe_lux, ghi_reference_lux) : 0.0;
    // Below the horizon (twilight) the cone holds no truth energy: the error is undefined, not zero.
    if (m.sun_energy_truth_lux > 0.0 && sun_reference_lux > 0.0)
        m.sun_energy_err = relative_difference(m.sun_energy_probe_lux, sun_reference_lux);
    return m;
}

}  // namespace

SkyMetrics score_luminance(const std::vector<double>& probe, const std::vector<std::uint8_t>* validity,
                           const std::vector<double>& truth, const Calibration& cal, const SkyDirection& sun,
                           const ScoreOptions& options) {
    return score(probe, validity, truth, nullptr, cal, sun, options);
}

SkyMetrics score_luminance(const std::vector<double>& probe, const std::vector<std::uint8_t>* validity,
                           const std::vector<double>& truth, const std::vector<double>& sampled_truth,
                           const Calibration& cal, const SkyDirection& sun, const ScoreOptions& options) {
    return score(probe, validity, truth, &sampled_truth, cal, sun, options);
}

Probe developed_truth(const std::vector<float>& truth_rgb, const Calibration& cal, const CfaPattern& cfa,
                      DemosaicMode mode, const ProbeMetadata& metadata) {
    const auto n = static_cast<std::size_t>(cal.width_px) * static_cast<std::size_t>(cal.height_px);
    if (cal.width_px <= 0 || cal.height_px <= 0 || truth_rgb.size() != 3 * n) {
        throw std::invalid_argument("developed_truth: the truth has " + std::to_string(truth_rgb.size()) +
                                    " values, not 3 x " + std::to_string(cal.width_px) + " x " +
                                    std::to_string(cal.height_px) + " of calibration '" + cal.id + "'");
    }
    const Matrix3 to_camera = invert(multiply(cal.camera_to_rgb_cd_m2, cal.nd_correction));
    MergedMosaic perfect;
    perfect.width_px = cal.width_px;
    perfect.height_px = cal.height_px;
    perfect.cfa = cfa;
    perfect.frame_count = 1;
    perfect.value.assign(n, 0.0f);
    perfect.validity.assign(n, code(Validity::outside_image));
    for (int y = 0; y < cal.height_px; ++y) {
        for (int x = 0; x < cal.width_px; ++x) {
            if (!cal.direction_of_pixel(x, y)) continue;
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(cal.width_px) + static_cast<std::size_t>(x);
            const Rgb rgb{truth_rgb[3 * i], truth_rgb[3 * i + 1], truth_rgb[3 * i + 2]};
            perfect.value[i] = static_cast<float>(multiply(to_camera, rgb)[static_cast<std::size_t>(cfa.color(x, y))]);
            perfect.validity[i] = code(Validity::valid);
            ++perfect.valid_pixels;
        }
    }
    perfect.outside_pixels = n - perfect.valid_pixels;
    return develop(perfect, cal, mode, metadata);
}

}  // namespace skyprobe::bench
