// The JPEG preview beside each probe: a quick look for people and the web page, not a measurement.
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>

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

double luminance(const Probe& p, const float* rgb) {
    return p.luminance_weights[0] * rgb[0] + p.luminance_weights[1] * rgb[1] + p.luminance_weights[2] * rgb[2];
}

// Reinhard's key: the log-average luminance of the image maps to middle grey.
double log_average_luminance_cd_m2(const Probe& p) {
    constexpr double kDelta_cd_m2 = 1e-4;  // keeps log() finite on black pixels
    double sum_log = 0.0;
    std::uint64_t n = 0;
    const std::size_t pixels = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
    for (std::size_t i = 0; i < pixels; ++i) {
        if (!pixel_is_image(p, i)) continue;
        const double y = luminance(p, &p.rgb_cd_m2[i * 3]);
        if (!std::isfinite(y) || y < 0.0) continue;
        sum_log += std::log(kDelta_cd_m2 + y);
        ++n;
    }
    return n == 0 ? 1.0 : std::exp(sum_log / static_cast<double>(n));
}

}  // namespace

std::vector<unsigned char> encode_preview_jpeg(const Probe& probe, int width_px, int quality) {
    const std::size_t pixels = static_cast<std::size_t>(probe.width_px) * static_cast<std::size_t>(probe.height_px);
    if (probe.width_px <= 0 || probe.height_px <= 0 || probe.rgb_cd_m2.size() != pixels * 3 ||
        (!probe.validity.empty() && probe.validity.size() != pixels))
        throw StorageError("preview: probe has inconsistent size " + std::to_string(probe.width_px) + "x" +
                           std::to_string(probe.height_px));
    const int out_w = std::clamp(width_px, 1, probe.width_px);
    const double scale = static_cast<double>(probe.width_px) / out_w;
    const int out_h = std::max(1, static_cast<int>(std::lround(probe.height_px / scale)));
    const double key = 0.18 / log_average_luminance_cd_m2(probe);

    std::vector<unsigned char> rgb8(static_cast<std::size_t>(out_w) * static_cast<std::size_t>(out_h) * 3);
    for (int oy = 0; oy < out_h; ++oy) {
        const int y0 = static_cast<int>(oy * scale);
        const int y1 = std::max(y0 + 1, std::min(probe.height_px, static_cast<int>((oy + 1) * scale)));
        for (int ox = 0; ox < out_w; ++ox) {
            const int x0 = static_cast<int>(ox * scale);
            const int x1 = std::max(x0 + 1, std::min(probe.width_px, static_cast<int>((ox + 1) * scale)));
            double sum[3] = {0, 0, 0};
            int count = 0;
            for (int y = y0; y < y1; ++y)
                for (int x = x0; x < x1; ++x) {
                    const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(probe.width_px) +
                                          static_cast<std::size_t>(x);
                    ++count;
                    if (!pixel_is_image(probe, i)) continue;  // black outside the image circle
                    for (int c = 0; c < 3; ++c) {
                        const double v = probe.rgb_cd_m2[i * 3 + static_cast<std::size_t>(c)];
                        if (std::isfinite(v) && v > 0.0) sum[c] += v;
                    }
                }
            double rgb[3];
            for (int c = 0; c < 3; ++c) rgb[c] = sum[c] / count;
            const double y = probe.luminance_weights[0] * rgb[0] + probe.luminance_weights[1] * rgb[1] +
                             probe.luminance_weights[2] * rgb[2];
            // Luminance-preserving Reinhard: L/(1+L) on the scaled luminance, colour kept by ratio.
            const double l = key * y;
            const double ratio = y > 0.0 ? (l / (1.0 + l)) / y : 0.0;
            unsigned char* out = &rgb8[(static_cast<std::size_t>(oy) * static_cast<std::size_t>(out_w) +
                                        static_cast<std::size_t>(ox)) * 3];
            for (int c = 0; c < 3; ++c)
                out[c] = static_cast<unsigned char>(std::lround(255.0 * srgb_encode(rgb[c] * ratio)));
        }
    }

    std::vector<unsigned char> jpeg;
    OIIO::Filesystem::IOVecOutput proxy(jpeg);
    auto output = OIIO::ImageOutput::create("preview.jpg", &proxy);
    if (!output) throw StorageError("preview: OpenImageIO has no JPEG writer: " + OIIO::geterror());
    OIIO::ImageSpec spec(out_w, out_h, 3, OIIO::TypeDesc::UINT8);
    spec.attribute("Compression", "jpeg:" + std::to_string(std::clamp(quality, 1, 100)));
    spec.attribute("oiio:ColorSpace", "sRGB");
    if (!output->open("preview.jpg", spec) || !output->write_image(OIIO::TypeDesc::UINT8, rgb8.data()) ||
        !output->close())
        throw StorageError("preview: JPEG encoding failed: " + output->geterror());
    return jpeg;
}

}  // namespace skyprobe
