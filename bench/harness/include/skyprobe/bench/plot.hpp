// The run time against error plot: one point per (scene, strategy[, merge]) on log-log axes,
// coloured by strategy. The drawing lives in libskyprobe_plot.so (bench/harness/plot/), loaded
// only here, so the CLI starts without OpenImageIO; this side assigns colours and finds the module.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace skyprobe::bench {

struct PlotPoint {
    std::string series;  // the colour: strategy (and merge)
    std::string label;   // a short tag drawn next to the point (the scene)
    double x = 0.0;      // seconds
    double y = 0.0;      // relative error
};

struct PlotLabels {
    std::string title;
    std::string x_axis;
    std::string y_axis;
};

// Where the plot module is looked for, in order: next to the running executable (the build tree)
// and at its installed location relative to it (<bindir>/<relative path to libdir/skyprobe>).
std::vector<std::filesystem::path> plot_module_locations();

// Loads the plot module (without drawing), so a long bench run can fail before it starts rather
// than at its end. Throws std::runtime_error naming every location tried and dlerror() for each.
void require_plot_module();

// Writes a PNG. Non-positive or non-finite coordinates are clamped to the axis floor, so a perfect
// score stays visible. Returns false when text could not be rendered (no usable font): the plot
// is still written, with the legend colours listed by series_colour_names(). Throws
// std::runtime_error when the module cannot be loaded (as require_plot_module) or the file
// cannot be written.
bool write_time_error_plot(const std::vector<PlotPoint>& points, const PlotLabels& labels,
                           const std::filesystem::path& path);

// "fixed=#e41a1c ..." in the order series first appear, for the Markdown/CSV legend.
std::string series_colour_names(const std::vector<PlotPoint>& points);

}  // namespace skyprobe::bench
