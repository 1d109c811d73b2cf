// Cloud detection: each sky pixel's blue-to-red ratio between the clear sky's (the simulator's
// Perez/Preetham clear sky at the probe's site and sun reference time, its turbidity fitted) and the
// colour of the light on the cloud bases (the clear sky's horizontal illuminance), and its radiance
// against the clear sky's. Near the sun the clear sky whitens too, which keeps the glare from reading
// as cloud.
#include "skyprobe/products/clouds.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/hdr/integrals.hpp"

namespace skyprobe {

namespace {

// The clear skies compared with: Preetham's turbidities from a very clean to a hazy atmosphere. The one
// that matches the most clear-looking part of the sky best is used (so haze is not read as cloud).
constexpr std::array<double, 7> kCandidateTurbidities{2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0};
// The share of the sky the turbidity is fitted to: the best-matching fifth (a sky at least that clear
// is matched by its own turbidity; an overcast is white whichever is chosen).
constexpr double kTurbidityFitQuantile = 0.2;
// About this many sky pixels take part in the turbidity fit and the illuminant's colour.
constexpr std::size_t kFitSamples = 20000;
// The clear sky is smooth away from the sun (whose cone is not classified): it is evaluated once per
// square of pixels this many across per this many pixels of fisheye radius, and reused for its pixels.
constexpr double kModelCellsPerRadius = 150.0;
// A pixel is cloud when its log blue-to-red ratio has moved this share of the way from the clear sky's
// toward the colour of the light on the cloud bases.
constexpr double kWhiteningShare = 0.5;
// A pixel is cloud, whatever its colour, when it is darker than this share of the clear sky's radiance
// there: a thick cloud's base (an overcast is as white as the light on it, but far darker than the sky).
constexpr double kDarkerThanClearShare = 0.5;
// Within this of the sun the disc and its glare dominate every pixel: not classified.
constexpr double kSunExclusionDeg = 2.5;
constexpr double kDeg = std::numbers::pi / 180.0;
// Blue-to-red ratios are taken of values above this (cd/m²) only: below, the ratio is noise.
constexpr double kMinChannelCdM2 = 1e-6;
constexpr double kSunDiscRadiusDeg = 0.265;

double log_blue_to_red(double r, double b) {
    return std::log(std::max(b, kMinChannelCdM2) / std::max(r, kMinChannelCdM2));
}

SkySnapshot clear_sky(const Probe& probe, double turbidity) {
    SceneConfig clear;
    clear.site = probe.metadata.site;
    clear.weather = WeatherPreset::clear;
    clear.turbidity = turbidity;
    return SkyScene(clear).at(probe.metadata.sun_reference_time);
}

// The colour of the clear sky's light on a horizontal plane: what lights the cloud bases from above
// (the sun above a cloud is not occluded by it). The sun's part from the radiance at its centre over
// the disc's solid angle (limb darkening changes the level, not the colour).
std::size_t fit_stride(std::size_t pixels) { return std::max<std::size_t>(1, pixels / kFitSamples); }

double illuminant_log_blue_to_red(const SkySnapshot& model, const ProbeGeometry& g, const SunPosition& sun) {
    NeumaierSum r, b;
    const std::size_t stride = fit_stride(g.size());
    for (std::size_t k = 0; k < g.size(); k += stride) {
        const float* d = g.direction(k);
        const Rgb sky = model.radiance_rgb_cd_m2(from_unit_vector({d[0], d[1], d[2]}));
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

struct SkyPixel {
    std::size_t k;
    double log_measured;
    double luminance_cd_m2;
};

// How well a clear sky of this turbidity matches the clearest-looking part of the sky: the quantile
// of |measured − model| log blue-to-red over a sample of pixels.
double turbidity_misfit(const SkySnapshot& model, const ProbeGeometry& g, const std::vector<SkyPixel>& sample) {
    std::vector<double> misfit;
    misfit.reserve(sample.size());
    for (const SkyPixel& p : sample) {
        const float* d = g.direction(p.k);
        const Rgb m = model.radiance_rgb_cd_m2(from_unit_vector({d[0], d[1], d[2]}));
        misfit.push_back(std::abs(p.log_measured - log_blue_to_red(m[0], m[2])));
    }
    if (misfit.empty()) return 0.0;
    const auto q = misfit.begin() + static_cast<std::ptrdiff_t>(kTurbidityFitQuantile * static_cast<double>(misfit.size() - 1));
    std::nth_element(misfit.begin(), q, misfit.end());
    return *q;
}

}  // namespace

CloudDetection detect_clouds(const Probe& probe, const ProbeGeometry& geometry, const SunPosition& sun) {
    geometry.require_match(probe, "clouds");
    CloudDetection out;
    out.mask.width_px = probe.width_px;
    out.mask.height_px = probe.height_px;
    out.mask.classes.assign(probe.validity.size(), static_cast<std::uint8_t>(CloudClass::not_sky));
    if (sun.apparent_elevation_deg < -6.0) {
        out.fraction = MeasuredValue::not_available("sun more than 6 deg below the horizon: no daylight colour");
        return out;
    }
    const auto sun_dir = to_unit_vector({sun.azimuth_deg, sun.apparent_elevation_deg});
    const double cos_exclusion = std::cos(kSunExclusionDeg * kDeg);
    std::vector<SkyPixel> pixels;
    pixels.reserve(geometry.size());
    for (std::size_t k = 0; k < geometry.size(); ++k) {
        const std::size_t o = geometry.pixel_index(k);
        const auto v = static_cast<Validity>(probe.validity[o]);
        if (v == Validity::outside_image) continue;
        const float* d = geometry.direction(k);
        const double c = d[0] * sun_dir[0] + d[1] * sun_dir[1] + d[2] * sun_dir[2];
        if (v != Validity::valid || c >= cos_exclusion) {
            out.mask.classes[o] = static_cast<std::uint8_t>(CloudClass::unknown);
            continue;
        }
        const float* rgb = &probe.rgb_cd_m2[3 * o];
        const Rgb& w = probe.luminance_weights;
        const double l = w[0] * rgb[0] + w[1] * rgb[1] + w[2] * rgb[2];
        pixels.push_back({k, log_blue_to_red(rgb[0], rgb[2]), l});
    }
    if (pixels.empty()) {
        out.fraction = MeasuredValue::not_available("no sky pixel with a valid sample to classify");
        return out;
    }
    std::vector<SkyPixel> sample;
    for (std::size_t i = 0; i < pixels.size(); i += fit_stride(pixels.size())) sample.push_back(pixels[i]);
    double best_misfit = std::numeric_limits<double>::infinity();
    double turbidity = kCandidateTurbidities[0];
    for (double t : kCandidateTurbidities) {
        const double misfit = turbidity_misfit(clear_sky(probe, t), geometry, sample);
        if (misfit < best_misfit) {
            best_misfit = misfit;
            turbidity = t;
        }
    }
    const SkySnapshot model = clear_sky(probe, turbidity);
    const double log_white = illuminant_log_blue_to_red(model, geometry, sun);

    // The model per cell of `cell` x `cell` pixels, at the direction of the first sky pixel met in it:
    // its log blue-to-red ratio's threshold and its luminance.
    struct CellModel {
        double threshold = 0.0;
        double luminance_cd_m2 = 0.0;
        bool known = false;
    };
    const int cell = std::max(1, static_cast<int>(std::lround(geometry.fisheye().radius_px / kModelCellsPerRadius)));
    const auto cells_x = static_cast<std::size_t>((probe.width_px + cell - 1) / cell);
    const auto width = static_cast<std::size_t>(probe.width_px);
    std::vector<CellModel> cells(cells_x * static_cast<std::size_t>((probe.height_px + cell - 1) / cell));
    const Rgb& w = probe.luminance_weights;
    NeumaierSum cloud_sr, classified_sr;
    for (const SkyPixel& p : pixels) {
        const std::size_t o = geometry.pixel_index(p.k);
        CellModel& m = cells[o / width / static_cast<std::size_t>(cell) * cells_x + o % width / static_cast<std::size_t>(cell)];
        if (!m.known) {
            const float* d = geometry.direction(p.k);
            const Rgb clear_rgb = model.radiance_rgb_cd_m2(from_unit_vector({d[0], d[1], d[2]}));
            const double log_clear = log_blue_to_red(clear_rgb[0], clear_rgb[2]);
            m.threshold = log_clear + kWhiteningShare * (log_white - log_clear);
            m.luminance_cd_m2 = w[0] * clear_rgb[0] + w[1] * clear_rgb[1] + w[2] * clear_rgb[2];
            m.known = true;
        }
        // Beyond the threshold toward the illuminant, whichever side of the clear sky it lies on.
        const double toward_white = m.threshold > log_white ? 1.0 : -1.0;
        const bool whiter = toward_white * (m.threshold - p.log_measured) > 0.0;
        const bool cloud = whiter || p.luminance_cd_m2 < kDarkerThanClearShare * m.luminance_cd_m2;
        const double omega = geometry.solid_angle_sr(p.k);
        classified_sr.add(omega);
        if (cloud) cloud_sr.add(omega);
        out.mask.classes[o] = static_cast<std::uint8_t>(cloud ? CloudClass::cloud : CloudClass::clear);
    }
    out.fraction = MeasuredValue::of(cloud_sr.value() / classified_sr.value());
    return out;
}

}  // namespace skyprobe
