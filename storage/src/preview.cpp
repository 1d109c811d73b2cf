// The JPEG preview beside each probe and the sky strip's columns, through one tone curve.
#include <algorithm>
#include <cmath>

#include "box_filter.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe {

namespace {

double srgb_encode(double linear) {
    linear = std::clamp(linear, 0.0, 1.0);
    return linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1.0 / 2.4) - 0.055;
}

bool pixel_is_image(const Probe& p, std::size_t i) {
    return p.validity.empty() || p.validity[i] != static_cast<std::uint8_t>(Validity::outside_image);
}

double luminance(const Rgb& weights, const double* rgb) {
    return weights[0] * rgb[0] + weights[1] * rgb[1] + weights[2] * rgb[2];
}

// A pixel's colour in cd/m², non-finite and negative channels as 0 (they carry no light to show).
void pixel_rgb(const Probe& p, std::size_t i, double rgb[3]) {
    for (std::size_t c = 0; c < 3; ++c) {
        const double v = p.rgb_cd_m2[i * 3 + c];
        rgb[c] = std::isfinite(v) && v > 0.0 ? v : 0.0;
    }
}

void check_probe(const Probe& probe) {
    const std::size_t pixels = static_cast<std::size_t>(probe.width_px) * static_cast<std::size_t>(probe.height_px);
    if (probe.width_px <= 0 || probe.height_px <= 0 || probe.rgb_cd_m2.size() != pixels * 3 ||
        (!probe.validity.empty() && probe.validity.size() != pixels))
        throw StorageError("preview: probe has inconsistent size " + std::to_string(probe.width_px) + "x" +
                           std::to_string(probe.height_px));
}

}  // namespace

LuminanceRange luminance_range(const Probe& p) {
    constexpr double kDelta_cd_m2 = 1e-4;  // keeps log() finite on black pixels
    double sum_log = 0.0;
    std::uint64_t n = 0;
    LuminanceRange r;
    r.min_cd_m2 = INFINITY;
    const std::size_t pixels = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
    for (std::size_t i = 0; i < pixels; ++i) {
        if (!pixel_is_image(p, i)) continue;
        double rgb[3];
        pixel_rgb(p, i, rgb);
        const double y = luminance(p.luminance_weights, rgb);
        sum_log += std::log(kDelta_cd_m2 + y);
        r.peak_cd_m2 = std::max(r.peak_cd_m2, y);
        r.min_cd_m2 = std::min(r.min_cd_m2, y);
        ++n;
    }
    if (n == 0) return LuminanceRange{};
    r.log_average_cd_m2 = std::exp(sum_log / static_cast<double>(n));
    return r;
}

ToneCurve ToneCurve::for_range(double log_average_cd_m2, double peak_cd_m2) {
    ToneCurve t;
    t.middle_grey_cd_m2 = std::isfinite(log_average_cd_m2) && log_average_cd_m2 > 0.0 ? log_average_cd_m2 : 1.0;
    // At least one stop above middle grey, so a flat image (or a black one) still has a shoulder.
    const double peak = std::isfinite(peak_cd_m2) ? peak_cd_m2 : 0.0;
    t.white_cd_m2 = std::max(peak, 2.0 * t.middle_grey_cd_m2);
    // The shoulder's slope at middle grey, d display / d ln L = (1 - g) / ln(W / K), equals the
    // toe's, g * p: the curve has no kink at middle grey.
    t.toe_power = (1.0 - kMiddleGrey) / (kMiddleGrey * std::log(t.white_cd_m2 / t.middle_grey_cd_m2));
    return t;
}

ToneCurve ToneCurve::for_probe(const Probe& probe) {
    const LuminanceRange r = luminance_range(probe);
    return for_range(r.log_average_cd_m2, r.peak_cd_m2);
}

double ToneCurve::display(double luminance_cd_m2) const {
    if (!(luminance_cd_m2 > 0.0)) return 0.0;
    if (luminance_cd_m2 >= white_cd_m2) return 1.0;
    const double x = luminance_cd_m2 / middle_grey_cd_m2;
    if (x <= 1.0) return kMiddleGrey * std::pow(x, toe_power);
    return kMiddleGrey + (1.0 - kMiddleGrey) * std::log(x) / std::log(white_cd_m2 / middle_grey_cd_m2);
}

std::array<unsigned char, 3> ToneCurve::encode(const double rgb_cd_m2[3], double luminance_cd_m2) const {
    const double d = display(luminance_cd_m2);
    // Toward white the colour blends to neutral (d^2: a clear sky, at a fifth of white, keeps its
    // blue; the sun's core and aureole turn white), so no channel of a bright pixel clips while
    // the others go on rising, and a few-pixel disc's demosaic colour does not show as a ring.
    const double neutral = d * d;
    std::array<unsigned char, 3> out{};
    for (std::size_t c = 0; c < 3; ++c) {
        const double ratio = luminance_cd_m2 > 0.0 ? rgb_cd_m2[c] / luminance_cd_m2 : 1.0;
        const double chroma = std::max(0.0, 1.0 + kSaturation * (ratio - 1.0));
        const double v = d * ((1.0 - neutral) * chroma + neutral);
        out[c] = static_cast<unsigned char>(std::lround(255.0 * srgb_encode(v)));
    }
    return out;
}

std::vector<unsigned char> encode_preview_jpeg(const Probe& probe, int width_px, int quality) {
    check_probe(probe);
    const BoxScale box = box_scale(probe.width_px, probe.height_px, width_px);
    const ToneCurve curve = ToneCurve::for_probe(probe);
    std::vector<unsigned char> rgb8(static_cast<std::size_t>(box.out_width_px) *
                                    static_cast<std::size_t>(box.out_height_px) * 3);
    for_each_box(box, probe.width_px, probe.height_px, [&](int ox, int oy, int x0, int x1, int y0, int y1) {
        double sum[3] = {0, 0, 0};
        for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) {
                const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(probe.width_px) +
                                      static_cast<std::size_t>(x);
                if (!pixel_is_image(probe, i)) continue;  // black outside the image circle
                double rgb[3];
                pixel_rgb(probe, i, rgb);
                for (int c = 0; c < 3; ++c) sum[c] += rgb[c];
            }
        const double count = static_cast<double>((x1 - x0) * (y1 - y0));
        double rgb[3];
        for (int c = 0; c < 3; ++c) rgb[c] = sum[c] / count;
        const auto px = curve.encode(rgb, luminance(probe.luminance_weights, rgb));
        std::copy(px.begin(), px.end(),
                  &rgb8[(static_cast<std::size_t>(oy) * static_cast<std::size_t>(box.out_width_px) +
                         static_cast<std::size_t>(ox)) *
                        3]);
    });
    return encode_rgb8_jpeg(rgb8, box.out_width_px, box.out_height_px, quality);
}

std::vector<std::array<unsigned char, 3>> meridian_column(const Probe& probe, int height_px) {
    check_probe(probe);
    const ToneCurve curve = ToneCurve::for_probe(probe);
    Calibration geometry;
    geometry.fisheye = probe.fisheye;
    std::vector<std::array<unsigned char, 3>> column(static_cast<std::size_t>(std::max(1, height_px)));
    for (std::size_t k = 0; k < column.size(); ++k) {
        // From the northern horizon (elevation 0, azimuth 0) over the zenith to the southern one.
        const double t = (static_cast<double>(k) + 0.5) / static_cast<double>(column.size());
        const double elevation_deg = 90.0 - std::abs(180.0 * t - 90.0);
        const SkyDirection d{t < 0.5 ? 0.0 : 180.0, elevation_deg};
        const auto at = geometry.pixel_of_direction(d);
        column[k] = {0, 0, 0};
        if (!at) continue;
        const int x = static_cast<int>(std::floor((*at)[0]));
        const int y = static_cast<int>(std::floor((*at)[1]));
        if (x < 0 || y < 0 || x >= probe.width_px || y >= probe.height_px) continue;
        const std::size_t i =
            static_cast<std::size_t>(y) * static_cast<std::size_t>(probe.width_px) + static_cast<std::size_t>(x);
        if (!pixel_is_image(probe, i)) continue;
        double rgb[3];
        pixel_rgb(probe, i, rgb);
        column[k] = curve.encode(rgb, luminance(probe.luminance_weights, rgb));
    }
    return column;
}

}  // namespace skyprobe
