// libskyprobe_plot.so: the run time against error plot drawn with OpenImageIO (see plot_module.h
// for why this is a module). Every exception stops here: none may cross the C interface.
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <stdexcept>
#include <string>
#include <vector>

#include "skyprobe/bench/plot_module.h"

namespace {

constexpr int kWidth = 1200;
constexpr int kHeight = 800;
constexpr int kLeft = 110, kRight = 260, kTop = 60, kBottom = 90;  // margins: the legend sits right
constexpr double kFloorX_s = 1e-3;
constexpr double kFloorY = 1e-6;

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

void fill_rect(OIIO::ImageBuf& img, int x0, int x1, int y0, int y1, const float* rgb) {
    OIIO::ImageBufAlgo::fill(img, {rgb[0], rgb[1], rgb[2]}, OIIO::ROI(x0, x1, y0, y1, 0, 1, 0, 3));
}

void disc(OIIO::ImageBuf& img, double cx, double cy, int r, const float* rgb) {
    for (int dy = -r; dy <= r; ++dy) {
        for (int dx = -r; dx <= r; ++dx) {
            if (dx * dx + dy * dy > r * r) continue;
            const int x = static_cast<int>(std::lround(cx)) + dx, y = static_cast<int>(std::lround(cy)) + dy;
            if (x >= 0 && x < kWidth && y >= 0 && y < kHeight) img.setpixel(x, y, rgb, 3);
        }
    }
}

// Text is optional: render_text needs a font OIIO can find; the caller reports when it failed.
void text(OIIO::ImageBuf& img, int x, int y, const char* s, int size, bool& ok) {
    if (s == nullptr || *s == '\0') return;
    if (!OIIO::ImageBufAlgo::render_text(img, x, y, s, size, "DejaVuSans", {0.f, 0.f, 0.f})) ok = false;
}

std::string decade_label(double d) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", std::pow(10.0, d));
    return buf;
}

bool draw_and_write(const SkyprobePlot& plot) {
    OIIO::ImageBuf img(OIIO::ImageSpec(kWidth, kHeight, 3, OIIO::TypeDesc::FLOAT));
    OIIO::ImageBufAlgo::fill(img, {1.f, 1.f, 1.f});
    std::vector<double> xs, ys;
    for (std::size_t i = 0; i < plot.point_count; ++i) {
        xs.push_back(std::isfinite(plot.points[i].x_s) ? plot.points[i].x_s : 0.0);
        ys.push_back(std::isfinite(plot.points[i].y_rel) ? plot.points[i].y_rel : 0.0);
    }
    const LogAxis ax = fit_axis(xs, kLeft, kWidth - kRight, kFloorX_s);
    const LogAxis ay = fit_axis(ys, kHeight - kBottom, kTop, kFloorY);
    bool ok = true;
    const float grey[3]{0.85f, 0.85f, 0.85f}, black[3]{0.f, 0.f, 0.f};
    for (double d = ax.lo_log10; d <= ax.hi_log10 + 1e-9; d += 1.0) {
        const int px = static_cast<int>(std::lround(ax.to_pixel(std::pow(10.0, d))));
        fill_rect(img, px, px + 1, kTop, kHeight - kBottom, grey);
        text(img, px - 12, kHeight - kBottom + 24, decade_label(d).c_str(), 16, ok);
    }
    for (double d = ay.lo_log10; d <= ay.hi_log10 + 1e-9; d += 1.0) {
        const int py = static_cast<int>(std::lround(ay.to_pixel(std::pow(10.0, d))));
        fill_rect(img, kLeft, kWidth - kRight, py, py + 1, grey);
        text(img, 20, py + 5, decade_label(d).c_str(), 16, ok);
    }
    fill_rect(img, kLeft, kLeft + 2, kTop, kHeight - kBottom, black);
    fill_rect(img, kLeft, kWidth - kRight, kHeight - kBottom - 1, kHeight - kBottom + 1, black);
    for (std::size_t i = 0; i < plot.point_count; ++i) {
        const double px = ax.to_pixel(std::max(xs[i], kFloorX_s)), py = ay.to_pixel(std::max(ys[i], kFloorY));
        disc(img, px, py, 6, plot.points[i].rgb);
        text(img, static_cast<int>(px) + 8, static_cast<int>(py) - 6, plot.points[i].label, 12, ok);
    }
    for (std::size_t i = 0; i < plot.legend_count; ++i) {
        const int y = kTop + 20 + static_cast<int>(i) * 26;
        disc(img, kWidth - kRight + 30, y - 5, 7, plot.legend[i].rgb);
        text(img, kWidth - kRight + 45, y, plot.legend[i].name, 16, ok);
    }
    text(img, kLeft, 28, plot.title, 22, ok);
    text(img, kLeft + (kWidth - kLeft - kRight) / 2 - 150, kHeight - 25, plot.x_axis, 18, ok);
    text(img, 10, kTop - 18, plot.y_axis, 14, ok);
    if (!img.write(plot.png_path, OIIO::TypeDesc::UINT8)) {
        throw std::runtime_error(std::string("cannot write plot ") + plot.png_path + ": " + img.geterror());
    }
    return ok;
}

void copy_error(const char* message, char* error, std::size_t error_size) {
    if (error != nullptr && error_size > 0) std::snprintf(error, error_size, "%s", message);
}

}  // namespace

extern "C" __attribute__((visibility("default"))) int skyprobe_plot_abi_version(void) {
    return SKYPROBE_PLOT_ABI_VERSION;
}

extern "C" __attribute__((visibility("default"))) int skyprobe_plot_write_png(const SkyprobePlot* plot, char* error,
                                                                              size_t error_size) {
    try {
        if (plot == nullptr || plot->png_path == nullptr) throw std::invalid_argument("no plot or no output path");
        if ((plot->point_count > 0 && plot->points == nullptr) || (plot->legend_count > 0 && plot->legend == nullptr))
            throw std::invalid_argument("plot counts without their arrays");
        return draw_and_write(*plot) ? SKYPROBE_PLOT_WRITTEN : SKYPROBE_PLOT_WRITTEN_WITHOUT_TEXT;
    } catch (const std::exception& e) {
        copy_error(e.what(), error, error_size);
    } catch (...) {
        copy_error("unknown exception while drawing the plot", error, error_size);
    }
    return SKYPROBE_PLOT_FAILED;
}
