// The run time against error plot: one point per (scene, strategy[, merge]) on log-log axes,
// coloured by strategy, drawn into an image and written with OpenImageIO.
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

// Writes a PNG. Non-positive or non-finite coordinates are clamped to the axis floor, so a perfect
// score stays visible. Returns false when text could not be rendered (no usable font): the plot
// is still written, with the legend colours listed by series_colour_names().
bool write_time_error_plot(const std::vector<PlotPoint>& points, const PlotLabels& labels,
                           const std::filesystem::path& path);

// "fixed=#e41a1c ..." in the order series first appear, for the Markdown/CSV legend.
std::string series_colour_names(const std::vector<PlotPoint>& points);

}  // namespace skyprobe::bench
