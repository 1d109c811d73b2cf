#include "skyprobe/bench/plot.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <stdexcept>

#include "skyprobe/bench/plot_module.h"

#ifndef SKYPROBE_PLOT_MODULE_INSTALL_RELDIR
#error "SKYPROBE_PLOT_MODULE_INSTALL_RELDIR (the module's install directory relative to the binary's) is set by CMake"
#endif

namespace skyprobe::bench {
namespace {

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

const Colour& series_colour(const std::vector<std::string>& names, const std::string& series) {
    const auto i = static_cast<std::size_t>(std::find(names.begin(), names.end(), series) - names.begin());
    return kPalette[i % kPalette.size()];
}

// The loaded module. RTLD_NODELETE: OpenImageIO may leave worker threads running in its code, so
// the module's code stays mapped after dlclose.
class PlotModule {
public:
    PlotModule() {
        std::string tried;
        for (const auto& path : plot_module_locations()) {
            handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
            if (handle_ != nullptr) {
                path_ = path;
                break;
            }
            const char* why = dlerror();
            tried += "\n  " + path.string() + ": " + (why != nullptr ? why : "dlopen failed");
        }
        if (handle_ == nullptr) {
            throw std::runtime_error("cannot load the plot module " SKYPROBE_PLOT_MODULE_FILE
                                     " (it draws time_vs_error.png; installed with skyprobe); tried:" +
                                     tried);
        }
        const auto version = reinterpret_cast<SkyprobePlotAbiVersionFn>(symbol("skyprobe_plot_abi_version"));
        if (version() != SKYPROBE_PLOT_ABI_VERSION) {
            const int found = version();
            dlclose(handle_);
            throw std::runtime_error("plot module " + path_.string() + " has interface version " +
                                     std::to_string(found) + ", this skyprobe needs " +
                                     std::to_string(SKYPROBE_PLOT_ABI_VERSION) + " (a stale install?)");
        }
        write_png_ = reinterpret_cast<SkyprobePlotWritePngFn>(symbol("skyprobe_plot_write_png"));
    }
    ~PlotModule() { dlclose(handle_); }
    PlotModule(const PlotModule&) = delete;
    PlotModule& operator=(const PlotModule&) = delete;

    SkyprobePlotWritePngFn write_png() const { return write_png_; }

private:
    void* symbol(const char* name) {
        dlerror();
        void* s = dlsym(handle_, name);
        if (s == nullptr) {
            const char* why = dlerror();
            const std::string message = "plot module " + path_.string() + " lacks " + name + ": " +
                                        (why != nullptr ? why : "dlsym returned null");
            dlclose(handle_);
            throw std::runtime_error(message);
        }
        return s;
    }

    void* handle_ = nullptr;
    std::filesystem::path path_;
    SkyprobePlotWritePngFn write_png_ = nullptr;
};

}  // namespace

std::vector<std::filesystem::path> plot_module_locations() {
    std::error_code ec;
    const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec) throw std::runtime_error("cannot find the running executable (/proc/self/exe): " + ec.message());
    const std::filesystem::path dir = exe.parent_path();
    return {dir / SKYPROBE_PLOT_MODULE_FILE,
            (dir / SKYPROBE_PLOT_MODULE_INSTALL_RELDIR / SKYPROBE_PLOT_MODULE_FILE).lexically_normal()};
}

void require_plot_module() { const PlotModule module; }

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
    const auto names = series_in_order(points);
    std::vector<SkyprobePlotPoint> c_points;
    for (const auto& p : points) {
        const Colour& c = series_colour(names, p.series);
        c_points.push_back({p.x, p.y, {c[0], c[1], c[2]}, p.label.c_str()});
    }
    std::vector<SkyprobePlotLegendEntry> legend;
    for (const auto& n : names) {
        const Colour& c = series_colour(names, n);
        legend.push_back({{c[0], c[1], c[2]}, n.c_str()});
    }
    const std::string png = path.string();
    const SkyprobePlot plot{c_points.data(),      c_points.size(),       legend.data(),         legend.size(),
                            labels.title.c_str(), labels.x_axis.c_str(), labels.y_axis.c_str(), png.c_str()};
    const PlotModule module;
    char error[512] = {};
    const int result = module.write_png()(&plot, error, sizeof error);
    if (result == SKYPROBE_PLOT_FAILED) throw std::runtime_error(error);
    return result == SKYPROBE_PLOT_WRITTEN;
}

}  // namespace skyprobe::bench
