#include "skyprobe/bench/score.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "skyprobe/bench/float_dng.hpp"
#include "skyprobe/base/exr_rgb.hpp"
#include "skyprobe/hdr/develop.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe::bench {

FisheyeGeometry scaled_geometry(const Calibration& cal, int width_px) {
    if (cal.width_px <= 0) throw std::invalid_argument("calibration '" + cal.id + "' has no width_px");
    const double s = static_cast<double>(width_px) / static_cast<double>(cal.width_px);
    return {cal.fisheye.center_x_px * s, cal.fisheye.center_y_px * s, cal.fisheye.radius_px * s,
            cal.fisheye.north_azimuth_deg};
}

LinearImage read_linear_image(const std::filesystem::path& path, const Calibration& cal) {
    if (!is_openexr_file(path))
        throw std::runtime_error("cannot read image " + path.string() + ": not an OpenEXR file");
    ExrRgbImage exr = read_exr_rgb(path);
    if (std::abs(static_cast<double>(exr.width_px) * cal.height_px -
                 static_cast<double>(exr.height_px) * cal.width_px) > static_cast<double>(cal.width_px)) {
        throw std::runtime_error(path.string() + ": " + std::to_string(exr.width_px) + "x" +
                                 std::to_string(exr.height_px) + " does not have the calibration's aspect (" +
                                 std::to_string(cal.width_px) + "x" + std::to_string(cal.height_px) + ")");
    }
    LinearImage img;
    img.width_px = exr.width_px;
    img.height_px = exr.height_px;
    img.rgb = std::move(exr.rgb);
    img.fisheye = scaled_geometry(cal, img.width_px);
    return img;
}

void write_linear_image_exr(const LinearImage& image, const std::filesystem::path& path) {
    write_exr_rgb(path, image.width_px, image.height_px, image.rgb);
}

namespace {

double vignetting_of_pixel(const Calibration& cal, const FisheyeGeometry& g, int x, int y, double f_number) {
    const double rho = std::hypot(x + 0.5 - g.center_x_px, y + 0.5 - g.center_y_px) / g.radius_px;
    return cal.vignetting_at(f_number, std::min(rho, 1.0));
}

void flat_field(LinearImage& image, const Calibration& cal, double f_number) {
    for (int y = 0; y < image.height_px; ++y) {
        for (int x = 0; x < image.width_px; ++x) {
            const double v = vignetting_of_pixel(cal, image.fisheye, x, y, f_number);
            float* p = &image.rgb[3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width_px) +
                                       static_cast<std::size_t>(x))];
            for (int c = 0; c < 3; ++c) p[c] = static_cast<float>(p[c] / v);
        }
    }
}

// A raw-domain HDR (HDRMerge's float DNG) developed exactly like our merged mosaic: black
// subtracted, flat-fielded, then the production demosaic and colour calibration.
LinearImage develop_float_dng(const std::filesystem::path& path, const Calibration& cal, double f_number) {
    const FloatMosaic raw = read_float_dng(path);
    if (raw.width_px != cal.width_px || raw.height_px != cal.height_px) {
        throw std::runtime_error(path.string() + ": " + std::to_string(raw.width_px) + "x" +
                                 std::to_string(raw.height_px) + " is not the calibration's size (was it cropped?)");
    }
    MergedMosaic mosaic;
    mosaic.width_px = raw.width_px;
    mosaic.height_px = raw.height_px;
    mosaic.cfa = raw.cfa;
    mosaic.value.resize(raw.value.size());
    mosaic.validity.assign(raw.value.size(), static_cast<std::uint8_t>(Validity::valid));
    for (int y = 0; y < raw.height_px; ++y) {
        for (int x = 0; x < raw.width_px; ++x) {
            const std::size_t i =
                static_cast<std::size_t>(y) * static_cast<std::size_t>(raw.width_px) + static_cast<std::size_t>(x);
            const double v = f_number > 0.0 ? vignetting_of_pixel(cal, cal.fisheye, x, y, f_number) : 1.0;
            mosaic.value[i] = static_cast<float>(std::max(0.0, raw.value[i] - raw.black_level) / v);
        }
    }
    mosaic.valid_pixels = raw.value.size();
    mosaic.frame_count = 1;
    ProbeMetadata metadata;
    metadata.strategy = "float_dng";
    metadata.calibration_id = cal.id;
    const Probe probe = develop(mosaic, cal, DemosaicMode::half_size, metadata);
    LinearImage image;
    image.width_px = probe.width_px;
    image.height_px = probe.height_px;
    image.rgb = probe.rgb_cd_m2;
    image.fisheye = probe.fisheye;
    return image;
}

bool is_dng(const std::filesystem::path& path) {
    std::string ext = path.extension().string();
    for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return ext == ".dng";
}

// A skyprobe probe (an EXR with the validity channel) rather than another tool's plain image.
bool is_probe_exr(const std::filesystem::path& path) {
    if (!is_openexr_file(path)) return false;
    const auto names = exr_channel_names(path);
    return std::find(names.begin(), names.end(), "validity") != names.end();
}

}  // namespace

namespace {

// The sampled truth's luminance on the scoring grid; it must already be that grid's size (a
// sampled truth is developed in one mode: resampling it would change what it measures).
std::vector<double> sampled_luminance_on(const std::filesystem::path& path, const Calibration& cal,
                                         const FisheyeGeometry& grid, int width_px, int height_px) {
    const LinearImage sampled = read_linear_image(path, cal);
    if (sampled.width_px != width_px || sampled.height_px != height_px) {
        throw std::runtime_error(path.string() + ": the sampled truth is " + std::to_string(sampled.width_px) + "x" +
                                 std::to_string(sampled.height_px) + ", the scoring grid " + std::to_string(width_px) +
                                 "x" + std::to_string(height_px) +
                                 " (it is developed half size, like the probes bench/peers.sh scores)");
    }
    return luminance_on_grid(sampled, cal.luminance_weights, grid, width_px, height_px);
}

}  // namespace

std::filesystem::path sampled_truth_next_to(const std::filesystem::path& truth) {
    return truth.parent_path() / "truth_sampled.exr";
}

SkyMetrics score_file(const std::filesystem::path& file, const std::filesystem::path& truth_path,
                      const std::filesystem::path& sampled_path, const Calibration& cal, const SkyDirection& sun,
                      const ScoreFileOptions& options) {
    const LinearImage truth = read_linear_image(truth_path, cal);
    ScoreOptions so;
    so.fit_global_scale = options.fit_global_scale;
    if (is_probe_exr(file)) {
        // Our own probe: scored on its own grid with its validity channel, as the in-process bench does.
        const Probe probe = read_probe_exr(file);
        const auto truth_lum =
            luminance_on_grid(truth, cal.luminance_weights, probe.fisheye, probe.width_px, probe.height_px);
        const auto sampled_lum =
            sampled_luminance_on(sampled_path, cal, probe.fisheye, probe.width_px, probe.height_px);
        return score_luminance(probe_luminance(probe), &probe.validity, truth_lum, sampled_lum,
                               calibration_for_geometry(cal, probe.fisheye, probe.width_px, probe.height_px), sun, so);
    }
    LinearImage image;
    if (is_dng(file)) {
        image = develop_float_dng(file, cal, options.flat_field_f_number);
    } else {
        image = read_linear_image(file, cal);
        if (options.flat_field_f_number > 0.0) flat_field(image, cal, options.flat_field_f_number);
    }
    // Everything else is scored on the production probe's (half-size) grid. These tools have no
    // validity channel: every finite pixel counts as a sample.
    const int w = cal.width_px / 2, h = cal.height_px / 2;
    const FisheyeGeometry grid = scaled_geometry(cal, w);
    const auto probe_lum = luminance_on_grid(image, cal.luminance_weights, grid, w, h);
    const auto truth_lum = luminance_on_grid(truth, cal.luminance_weights, grid, w, h);
    const auto sampled_lum = sampled_luminance_on(sampled_path, cal, grid, w, h);
    return score_luminance(probe_lum, nullptr, truth_lum, sampled_lum, calibration_for_geometry(cal, grid, w, h), sun,
                           so);
}

}  // namespace skyprobe::bench
