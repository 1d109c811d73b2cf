#include "skyprobe/bench_score.hpp"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <cmath>
#include <stdexcept>

namespace skyprobe::bench {

FisheyeGeometry scaled_geometry(const Calibration& cal, int width_px) {
    if (cal.width_px <= 0) throw std::invalid_argument("calibration '" + cal.id + "' has no width_px");
    const double s = static_cast<double>(width_px) / static_cast<double>(cal.width_px);
    return {cal.fisheye.center_x_px * s, cal.fisheye.center_y_px * s, cal.fisheye.radius_px * s,
            cal.fisheye.north_azimuth_deg};
}

LinearImage read_linear_image(const std::filesystem::path& path, const Calibration& cal) {
    auto in = OIIO::ImageInput::open(path.string());
    if (!in) throw std::runtime_error("cannot read image " + path.string() + ": " + OIIO::geterror());
    const OIIO::ImageSpec spec = in->spec();
    if (spec.nchannels < 3) {
        throw std::runtime_error(path.string() + ": needs at least 3 channels (RGB), has " +
                                 std::to_string(spec.nchannels));
    }
    if (std::abs(static_cast<double>(spec.width) * cal.height_px - static_cast<double>(spec.height) * cal.width_px) >
        static_cast<double>(cal.width_px)) {
        throw std::runtime_error(path.string() + ": " + std::to_string(spec.width) + "x" +
                                 std::to_string(spec.height) + " does not have the calibration's aspect (" +
                                 std::to_string(cal.width_px) + "x" + std::to_string(cal.height_px) + ")");
    }
    LinearImage img;
    img.width_px = spec.width;
    img.height_px = spec.height;
    img.rgb.resize(static_cast<std::size_t>(spec.width) * static_cast<std::size_t>(spec.height) * 3);
    if (!in->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, img.rgb.data())) {
        throw std::runtime_error("cannot read pixels of " + path.string() + ": " + in->geterror());
    }
    img.fisheye = scaled_geometry(cal, spec.width);
    return img;
}

void write_linear_image_exr(const LinearImage& image, const std::filesystem::path& path) {
    OIIO::ImageSpec spec(image.width_px, image.height_px, 3, OIIO::TypeDesc::FLOAT);
    spec.attribute("compression", "zip");
    auto out = OIIO::ImageOutput::create(path.string());
    if (!out || !out->open(path.string(), spec) || !out->write_image(OIIO::TypeDesc::FLOAT, image.rgb.data()) ||
        !out->close()) {
        throw std::runtime_error("cannot write " + path.string() + ": " + OIIO::geterror());
    }
}

SkyMetrics score_file(const std::filesystem::path& file, const std::filesystem::path& truth_path,
                      const Calibration& cal, const SkyDirection& sun, const ScoreFileOptions& options) {
    LinearImage image = read_linear_image(file, cal);
    if (options.flat_field_f_number > 0.0) {
        const auto& g = image.fisheye;
        for (int y = 0; y < image.height_px; ++y) {
            for (int x = 0; x < image.width_px; ++x) {
                const double rho = std::hypot(x + 0.5 - g.center_x_px, y + 0.5 - g.center_y_px) / g.radius_px;
                const double v = cal.vignetting_at(options.flat_field_f_number, std::min(rho, 1.0));
                float* p = &image.rgb[3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width_px) +
                                           static_cast<std::size_t>(x))];
                for (int c = 0; c < 3; ++c) p[c] = static_cast<float>(p[c] / v);
            }
        }
    }
    const LinearImage truth = read_linear_image(truth_path, cal);
    // Everything is scored on the production probe's (half-size) grid.
    const int w = cal.width_px / 2, h = cal.height_px / 2;
    const FisheyeGeometry grid = scaled_geometry(cal, w);
    const auto probe_lum = luminance_on_grid(image, cal.luminance_weights, grid, w, h);
    const auto truth_lum = luminance_on_grid(truth, cal.luminance_weights, grid, w, h);
    ScoreOptions so;
    so.fit_global_scale = options.fit_global_scale;
    return score_luminance(probe_lum, nullptr, truth_lum, calibration_for_geometry(cal, grid, w, h), sun, so);
}

}  // namespace skyprobe::bench
