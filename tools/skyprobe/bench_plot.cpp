#include "skyprobe/bench_plot.hpp"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace skyprobe::bench {
namespace {

constexpr int kWidth = 1200;
constexpr int kHeight = 800;
constexpr int kLeft = 110, kRight = 260, kTop = 60, kBottom = 90;  // margins: the legend sits right

using Colour = std::array<float, 3>;
constexpr std::array<Colour, 8> kPalette{{{0.89f, 0.10f, 0.11f},
                                          {0.22f, 0.49f, 0.72f},
                                          {0.30f, 0.69f, 0.29f},
                                          {0.60f, 0.31f, 0.64f},
                                          {1.00f, 0.50f, 0.00f},
                                          {0.65f, 0.34f, 0.16f},
                                          {0.97f, 0.51f, 0.75f},
                                          {0.40f, 0.40f, 0.40f}}};

std::vector<std::string> series_in_order(const std::vector<PlotPoint>& points) {
    std::vector<std::string> names;
    for (const auto& p : points) {
        if (std::find(names.begin(), names.end(), p.series) == names.end()) names.push_back(p.series);
    }
    return names;
}

struct LogAxis {
    double lo_log10, hi_log10;
    int pixel_lo, pixel_hi;
    double to_pixel(double v) const {
        const double t = (std::log10(v) - lo_log10) / (hi_log10 - lo_log10);
        return pixel_lo + t * (pixel_hi - pixel_lo);
    }
};

// Whole decades around the data, at least one wide.
LogAxis fit_axis(const std::vector<double>& values, int pixel_lo, int pixel_hi, double floor_value) {
    double lo = 1e300, hi = 0.0;
    for (double v : values) {
        v = std::max(v, floor_value);
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }
    if (values.empty()) lo = hi = 1.0;
    double lo_d = std::floor(std::log10(lo)), hi_d = std::ceil(std::log10(hi));
    if (hi_d <= lo_d) hi_d = lo_d + 1.0;
    return {lo_d, hi_d, pixel_lo, pixel_hi};
}

void fill_rect(OIIO::ImageBuf& img, int x0, int x1, int y0, int y1, const Colour& c) {
    OIIO::ImageBufAlgo::fill(img, {c[0], c[1], c[2]}, OIIO::ROI(x0, x1, y0, y1, 0, 1, 0, 3));
}

void disc(OIIO::ImageBuf& img, double cx, double cy, int r, const Colour& c) {
    for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
            if (dx * dx + dy * dy > r * r) continue;
            const int x = static_cast<int>(std::lround(cx)) + dx, y = static_cast<int>(std::lround(cy)) + dy;
            if (x >= 0 && x < kWidth && y >= 0 && y < kHeight) img.setpixel(x, y, c.data(), 3);
        }
    }
}

// Text is optional: render_text needs a font OIIO can find; the caller reports when it failed.
bool text(OIIO::ImageBuf& img, int x, int y, const std::string& s, int size, bool& ok) {
    static const Colour black{0.f, 0.f, 0.f};
    if (!OIIO::ImageBufAlgo::render_text(img, x, y, s, size, "DejaVuSans", {black[0], black[1], black[2]})) {
        ok = false;
    }
    return ok;
}

std::string decade_label(double d) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", std::pow(10.0, d));
    return buf;
}

}  // namespace

std::string series_colour_names(const std::vector<PlotPoint>& points) {
    std::string out;
    const auto names = series_in_order(points);
    for (std::size_t i = 0; i < names.size(); ++i) {
        const auto& c = kPalette[i % kPalette.size()];
        char buf[16];
        std::snprintf(buf, sizeof buf, "#%02x%02x%02x", static_cast<int>(c[0] * 255), static_cast<int>(c[1] * 255),
                      static_cast<int>(c[2] * 255));
        out += (out.empty() ? "" : " ") + names[i] + "=" + buf;
    }
    return out;
}

bool write_time_error_plot(const std::vector<PlotPoint>& points, const PlotLabels& labels,
                           const std::filesystem::path& path) {
    OIIO::ImageBuf img(OIIO::ImageSpec(kWidth, kHeight, 3, OIIO::TypeDesc::FLOAT));
    OIIO::ImageBufAlgo::fill(img, {1.f, 1.f, 1.f});
    std::vector<double> xs, ys;
    for (const auto& p : points) {
        xs.push_back(std::isfinite(p.x) ? p.x : 0.0);
        ys.push_back(std::isfinite(p.y) ? p.y : 0.0);
    }
    constexpr double kFloor = 1e-6;
    const LogAxis ax = fit_axis(xs, kLeft, kWidth - kRight, 1e-3);
    const LogAxis ay = fit_axis(ys, kHeight - kBottom, kTop, kFloor);
    bool ok = true;
    const Colour grey{0.85f, 0.85f, 0.85f}, black{0.f, 0.f, 0.f};
    for (double d = ax.lo_log10; d <= ax.hi_log10 + 1e-9; d += 1.0) {
        const int px = static_cast<int>(std::lround(ax.to_pixel(std::pow(10.0, d))));
        fill_rect(img, px, px + 1, kTop, kHeight - kBottom, grey);
        text(img, px - 12, kHeight - kBottom + 24, decade_label(d), 16, ok);
    }
    for (double d = ay.lo_log10; d <= ay.hi_log10 + 1e-9; d += 1.0) {
        const int py = static_cast<int>(std::lround(ay.to_pixel(std::pow(10.0, d))));
        fill_rect(img, kLeft, kWidth - kRight, py, py + 1, grey);
        text(img, 20, py + 5, decade_label(d), 16, ok);
    }
    fill_rect(img, kLeft, kLeft + 2, kTop, kHeight - kBottom, black);
    fill_rect(img, kLeft, kWidth - kRight, kHeight - kBottom - 1, kHeight - kBottom + 1, black);
    const auto names = series_in_order(points);
    for (std::size_t i = 0; i < points.size(); ++i) {
        const auto idx = static_cast<std::size_t>(std::find(names.begin(), names.end(), points[i].series) - names.begin());
        const auto& c = kPalette[idx % kPalette.size()];
        const double px = ax.to_pixel(std::max(xs[i], 1e-3)), py = ay.to_pixel(std::max(ys[i], kFloor));
        disc(img, px, py, 6, c);
        text(img, static_cast<int>(px) + 8, static_cast<int>(py) - 6, points[i].label, 12, ok);
    }
    for (std::size_t i = 0; i < names.size(); ++i) {
        const int y = kTop + 20 + static_cast<int>(i) * 26;
        disc(img, kWidth - kRight + 30, y - 5, 7, kPalette[i % kPalette.size()]);
        text(img, kWidth - kRight + 45, y, names[i], 16, ok);
    }
    text(img, kLeft, 28, labels.title, 22, ok);
    text(img, kLeft + (kWidth - kLeft - kRight) / 2 - 150, kHeight - 25, labels.x_axis, 18, ok);
    text(img, 10, kTop - 18, labels.y_axis, 14, ok);
    if (!img.write(path.string(), OIIO::TypeDesc::UINT8)) {
        throw std::runtime_error("cannot write plot " + path.string() + ": " + img.geterror());
    }
    return ok;
}

}  // namespace skyprobe::bench
