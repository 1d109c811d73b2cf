#include "cloud_reference.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "skyprobe/base/parallel_rows.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/integrals.hpp"

namespace skyprobe::products_detail {

namespace {

// The clear skies compared with: Preetham's turbidities from a very clean to a hazy atmosphere. The one
// that matches the most clear-looking part of the sky best is used (so haze is not read as cloud).
constexpr std::array<double, 7> kCandidateTurbidities{2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0};
// The best candidate is refined between its neighbours by golden-section search, this many steps
// (the bracket shrinks to 0.618^n of its width: to a twentieth, 0.2 in turbidity at most).
constexpr int kTurbidityRefinements = 6;
// The share of the sky the turbidity is fitted to: the best-matching fifth (a sky at least that clear
// is matched by its own turbidity; an overcast is white whichever is chosen).
constexpr double kTurbidityFitQuantile = 0.2;
// About this many sky pixels, spread evenly over the sky, take part in the turbidity fit and the
// illuminant's colour: enough that the fit's quantile moves by far less than a class boundary.
constexpr std::size_t kFitSamples = 500;
// The clear-sky grid's spacing: this many nodes per fisheye radius (about 1.9° of sky apart).
constexpr double kNodesPerRadius = 48.0;
// A pixel is cloud when its log blue-to-red ratio has moved this share of the way from the clear sky's
// toward the colour of the light on the cloud bases.
constexpr double kWhiteningShare = 0.5;
constexpr double kSunDiscRadiusDeg = 0.265;
constexpr double kDeg = std::numbers::pi / 180.0;
// The reference's share of threads: as many as the sky pass uses.
constexpr int kThreads = 2;
// Grid nodes outside the image circle take the direction just above the horizon at their azimuth.
constexpr double kNodeRadiusLimit = 1.0 - 1e-3;

double log_blue_to_red(double r, double b) {
    return std::log(std::max(b, CloudReference::kMinChannelCdM2) / std::max(r, CloudReference::kMinChannelCdM2));
}

SkySnapshot clear_sky(const Probe& probe, double turbidity) {
    SceneConfig clear;
    clear.site = probe.metadata.site;
    clear.weather = WeatherPreset::clear;
    clear.turbidity = turbidity;
    return SkyScene(clear).at(probe.metadata.sun_reference_time);
}

std::array<double, 3> unit_of(const float* d) {
    return {static_cast<double>(d[0]), static_cast<double>(d[1]), static_cast<double>(d[2])};
}

struct FitPixel {
    std::size_t k;
    double log_measured;
};

// Valid sky pixels outside the sun's exclusion, every stride-th of the geometry's.
std::vector<FitPixel> fit_sample(const Probe& probe, const ProbeGeometry& g, const std::array<double, 3>& sun_dir,
                                 std::size_t stride) {
    const double cos_exclusion = std::cos(kCloudSunExclusionDeg * kDeg);
    std::vector<FitPixel> sample;
    for (std::size_t k = 0; k < g.size(); k += stride) {
        const std::size_t o = g.pixel_index(k);
        if (static_cast<Validity>(probe.validity[o]) != Validity::valid) continue;
        const float* d = g.direction(k);
        if (d[0] * sun_dir[0] + d[1] * sun_dir[1] + d[2] * sun_dir[2] >= cos_exclusion) continue;
        const float* rgb = &probe.rgb_cd_m2[3 * o];
        sample.push_back({k, log_blue_to_red(rgb[0], rgb[2])});
    }
    return sample;
}

// How well a clear sky of this turbidity matches the clearest-looking part of the sky: the quantile
// of |measured − model| log blue-to-red over the sample.
double turbidity_misfit(const SkySnapshot& model, const ProbeGeometry& g, const std::vector<FitPixel>& sample) {
    std::vector<double> misfit;
    misfit.reserve(sample.size());
    for (const FitPixel& p : sample) {
        const Rgb m = model.radiance_rgb_toward_cd_m2(unit_of(g.direction(p.k)));
        misfit.push_back(std::abs(p.log_measured - log_blue_to_red(m[0], m[2])));
    }
    const auto q =
        misfit.begin() + static_cast<std::ptrdiff_t>(kTurbidityFitQuantile * static_cast<double>(misfit.size() - 1));
    std::nth_element(misfit.begin(), q, misfit.end());
    return *q;
}

// The turbidity whose clear sky matches the sample best: the best of the candidates, refined between
// its neighbours (the misfit has one minimum there: haze whitens the sky steadily).
double fit_turbidity(const Probe& probe, const ProbeGeometry& g, const std::vector<FitPixel>& sample) {
    const auto misfit_at = [&](double t) { return turbidity_misfit(clear_sky(probe, t), g, sample); };
    // The candidates two at a time, one per thread.
    std::array<double, kCandidateTurbidities.size()> misfits{};
    run_in_bands(kThreads, [&](int band) {
        for (std::size_t i = static_cast<std::size_t>(band); i < misfits.size(); i += kThreads) {
            misfits[i] = misfit_at(kCandidateTurbidities[i]);
        }
    });
    std::size_t best = 0;
    double best_misfit = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < misfits.size(); ++i) {
        if (misfits[i] < best_misfit) {
            best_misfit = misfits[i];
            best = i;
        }
    }
    double lo = kCandidateTurbidities[best == 0 ? 0 : best - 1];
    double hi = kCandidateTurbidities[std::min(best + 1, kCandidateTurbidities.size() - 1)];
    const double ratio = (std::sqrt(5.0) - 1.0) / 2.0;
    double a = hi - ratio * (hi - lo), b = lo + ratio * (hi - lo);
    double fa = misfit_at(a), fb = misfit_at(b);
    for (int i = 0; i < kTurbidityRefinements; ++i) {
        if (fa < fb) {
            hi = b;
            b = a;
            fb = fa;
            a = hi - ratio * (hi - lo);
            fa = misfit_at(a);
        } else {
            lo = a;
            a = b;
            fa = fb;
            b = lo + ratio * (hi - lo);
            fb = misfit_at(b);
        }
    }
    // The candidate itself when the refinement found nothing better (a misfit flat at its floor).
    const double refined = fa < fb ? a : b;
    return std::min(fa, fb) < best_misfit ? refined : kCandidateTurbidities[best];
}

// The colour of the clear sky's light on a horizontal plane: what lights the cloud bases from above
// (the sun above a cloud is not occluded by it). The sun's part from the radiance at its centre over
// the disc's solid angle (limb darkening changes the level, not the colour).
double illuminant_log_blue_to_red(const SkySnapshot& model, const ProbeGeometry& g, const SunPosition& sun,
                                  std::size_t stride) {
    NeumaierSum r, b;
    for (std::size_t k = 0; k < g.size(); k += stride) {
        const float* d = g.direction(k);
        const Rgb sky = model.radiance_rgb_toward_cd_m2(unit_of(d));
        const double w = g.solid_angle_sr(k) * static_cast<double>(stride) * static_cast<double>(d[2]);
        r.add(sky[0] * w);
        b.add(sky[2] * w);
    }
    if (sun.apparent_elevation_deg > 0.0) {
        const Rgb disc = model.radiance_rgb_cd_m2({sun.azimuth_deg, sun.apparent_elevation_deg});
        const double w = 2.0 * std::numbers::pi * (1.0 - std::cos(kSunDiscRadiusDeg * kDeg)) *
                         std::sin(sun.apparent_elevation_deg * kDeg);
        r.add(disc[0] * w);
        b.add(disc[2] * w);
    }
    return log_blue_to_red(r.value(), b.value());
}

// The direction of image point (x, y), or of the point just inside the image circle toward it.
std::array<double, 3> node_direction(const Probe& probe, double x_px, double y_px) {
    const FisheyeGeometry& f = probe.fisheye;
    double dx = x_px - f.center_x_px, dy = y_px - f.center_y_px;
    const double r = std::hypot(dx, dy), limit = kNodeRadiusLimit * f.radius_px;
    if (r > limit) {
        dx *= limit / r;
        dy *= limit / r;
    }
    return *probe_point_direction(probe, f.center_x_px + dx, f.center_y_px + dy);
}

}  // namespace

std::optional<CloudReference> CloudReference::prepare(const Probe& probe, const ProbeGeometry& geometry,
                                                      const SunPosition& sun, std::string& why_not) {
    if (sun.apparent_elevation_deg < -6.0) {
        why_not = "sun more than 6 deg below the horizon: no daylight colour";
        return std::nullopt;
    }
    const std::size_t stride = std::max<std::size_t>(1, geometry.size() / kFitSamples);
    const auto sun_dir = to_unit_vector({sun.azimuth_deg, sun.apparent_elevation_deg});
    const std::vector<FitPixel> sample = fit_sample(probe, geometry, sun_dir, stride);
    if (sample.empty()) {
        why_not = "no sky pixel with a valid sample to classify";
        return std::nullopt;
    }
    CloudReference ref;
    ref.turbidity_ = fit_turbidity(probe, geometry, sample);
    const SkySnapshot model = clear_sky(probe, ref.turbidity_);
    const double log_white = illuminant_log_blue_to_red(model, geometry, sun, stride);
    ref.white_ratio_ = std::exp(log_white);

    const double spacing = std::max(1.0, std::round(probe.fisheye.radius_px / kNodesPerRadius));
    ref.inv_spacing_px_ = 1.0 / spacing;
    ref.nodes_x_ = static_cast<std::size_t>((probe.width_px - 1) / spacing) + 2;
    const std::size_t nodes_y = static_cast<std::size_t>((probe.height_px - 1) / spacing) + 2;
    ref.threshold_ratio_.resize(ref.nodes_x_ * nodes_y);
    ref.clear_luminance_cd_m2_.resize(ref.nodes_x_ * nodes_y);
    const Rgb& w = probe.luminance_weights;
    // A node farther than a cell's diagonal outside the image circle takes part in no sky pixel's value.
    const double reach_px = probe.fisheye.radius_px + 1.5 * spacing;
    parallel_row_bands(static_cast<int>(nodes_y), kThreads, [&](int j0, int j1, int) {
        for (auto j = static_cast<std::size_t>(j0); j < static_cast<std::size_t>(j1); ++j) {
            for (std::size_t i = 0; i < ref.nodes_x_; ++i) {
                const double x = static_cast<double>(i) * spacing + 0.5, y = static_cast<double>(j) * spacing + 0.5;
                if (std::hypot(x - probe.fisheye.center_x_px, y - probe.fisheye.center_y_px) > reach_px) continue;
                const auto d = node_direction(probe, x, y);
                const Rgb clear_rgb = model.radiance_rgb_toward_cd_m2(d);
                const double log_clear = log_blue_to_red(clear_rgb[0], clear_rgb[2]);
                const std::size_t n = j * ref.nodes_x_ + i;
                ref.threshold_ratio_[n] =
                    static_cast<float>(std::exp(log_clear + kWhiteningShare * (log_white - log_clear)));
                ref.clear_luminance_cd_m2_[n] =
                    static_cast<float>(w[0] * clear_rgb[0] + w[1] * clear_rgb[1] + w[2] * clear_rgb[2]);
            }
        }
    });
    return ref;
}

void CloudReference::fill_row(int y_px, Row& row) const {
    const double gy = y_px * inv_spacing_px_;
    const auto iy = static_cast<std::size_t>(gy);
    const double fy = gy - static_cast<double>(iy);
    row.inv_spacing_px_ = inv_spacing_px_;
    row.white_ratio_ = white_ratio_;
    row.threshold_ratio_.resize(nodes_x_);
    row.clear_luminance_cd_m2_.resize(nodes_x_);
    const std::size_t top = iy * nodes_x_, bottom = top + nodes_x_;
    for (std::size_t i = 0; i < nodes_x_; ++i) {
        row.threshold_ratio_[i] =
            threshold_ratio_[top + i] + fy * (threshold_ratio_[bottom + i] - threshold_ratio_[top + i]);
        row.clear_luminance_cd_m2_[i] = clear_luminance_cd_m2_[top + i] +
                                        fy * (clear_luminance_cd_m2_[bottom + i] - clear_luminance_cd_m2_[top + i]);
    }
}

}  // namespace skyprobe::products_detail
