// OpenEXR I/O for the simulator: reading equirectangular environment maps and writing the
// ground-truth radiance image, plus the fisheye truth renderer.
#include <cmath>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

#include <spdlog/spdlog.h>

#include "nonfinite.hpp"
#include "skyprobe/base/parallel_rows.hpp"
#include "sky_model.hpp"
#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/base/exr_rgb.hpp"

namespace skyprobe {

namespace {
// A negative value up to this share of the map's mean magnitude is HDR processing's residue.
constexpr double kEnvMapNegativeTolerance = 1e-3;
}  // namespace

std::shared_ptr<const sim::EnvMapData> load_environment_map(const EnvironmentMapSource& source) {
    const std::string name = source.path.string();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(source.path, ec))
        throw std::invalid_argument("env map '" + name + "' does not exist or is not a file");
    if (!(std::isfinite(source.scale) && source.scale > 0.0))
        throw std::invalid_argument("env map '" + name + "': scale must be a positive finite number");
    if (!std::isfinite(source.rotate_deg))
        throw std::invalid_argument("env map '" + name + "': rotation must be finite degrees");
    if (!is_openexr_file(source.path)) throw std::invalid_argument("env map '" + name + "' is not an OpenEXR file");
    ExrRgbImage map;
    try {
        map = read_exr_rgb(source.path);
    } catch (const std::runtime_error& e) {
        throw std::invalid_argument(std::string("env map: ") + e.what());
    }
    if (map.width_px != 2 * map.height_px || map.height_px < 2) {
        throw std::invalid_argument("env map '" + name + "' is " + std::to_string(map.width_px) + "x" +
                                    std::to_string(map.height_px) + "; an equirectangular map must be 2:1");
    }
    auto env = std::make_shared<sim::EnvMapData>();
    env->width = map.width_px;
    env->height = map.height_px;
    env->rotate_deg = static_cast<float>(source.rotate_deg);
    const std::size_t n = static_cast<std::size_t>(map.width_px) * static_cast<std::size_t>(map.height_px);
    const auto w = static_cast<std::size_t>(map.width_px);
    auto pixel = [&](std::size_t i) { return "pixel (" + std::to_string(i % w) + ", " + std::to_string(i / w) + ")"; };
    // First what would corrupt any result: NaN, infinity, values beyond a float. The mean
    // magnitude sets the scale of what counts as a tiny negative below.
    double magnitude_sum = 0.0;
    for (std::size_t i = 0; i < n * 3; ++i) {
        const double v = static_cast<double>(map.rgb[i]) * source.scale;
        if (!std::isfinite(v) || std::fabs(v) > 3.0e38)
            throw std::invalid_argument("env map '" + name + "' has a non-finite or overflowing value at " +
                                        pixel(i / 3));
        magnitude_sum += std::fabs(v);
    }
    // HDR tools leave small negatives (ringing of resampling filters, black-level subtraction):
    // Blender's bundled Poly Haven skies carry -0.000156 among values near 1. Those are clamped
    // to 0, counted and logged; a negative beyond a thousandth of the map's mean magnitude is a
    // broken map, refused with the pixel.
    const double tolerance = kEnvMapNegativeTolerance * magnitude_sum / static_cast<double>(n * 3);
    std::size_t clamped = 0;
    double most_negative = 0.0;
    env->rgb.resize(n * 3);
    for (std::size_t i = 0; i < n * 3; ++i) {
        double v = static_cast<double>(map.rgb[i]) * source.scale;
        if (v < 0.0) {
            if (-v > tolerance)
                throw std::invalid_argument("env map '" + name + "' has a negative value " + std::to_string(v) +
                                            " at " + pixel(i / 3) + ", beyond the tolerated " +
                                            std::to_string(-tolerance));
            most_negative = std::min(most_negative, v);
            ++clamped;
            v = 0.0;
        }
        env->rgb[i] = static_cast<float>(v);
    }
    if (clamped > 0)
        spdlog::warn("event=sim_env_map_negatives_clamped path={} values={} most_negative={} tolerance={}", name,
                     clamped, most_negative, tolerance);
    spdlog::info("event=sim_env_map_loaded path={} width={} height={} rotate_deg={} scale={}", name, map.width_px,
                 map.height_px, source.rotate_deg, source.scale);
    return env;
}

Rgb TruthImage::at(int x, int y) const {
    const std::size_t i =
        (static_cast<std::size_t>(y) * static_cast<std::size_t>(width_px) + static_cast<std::size_t>(x)) * 3;
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
}

void write_truth_exr(const TruthImage& image, const std::filesystem::path& path) {
    const std::string name = path.string();
    if (image.width_px <= 0 || image.height_px <= 0 ||
        image.rgb.size() != static_cast<std::size_t>(image.width_px) * static_cast<std::size_t>(image.height_px) * 3)
        throw std::runtime_error("truth image for '" + name + "' has inconsistent dimensions");
    replace_file_atomically(path, [&](const std::filesystem::path& temporary) {
        try {
            write_exr_rgb(temporary, image.width_px, image.height_px, image.rgb,
                          {{"skyprobe:units", "linear Rec.709 RGB, luminance in cd/m2"}});
        } catch (const std::runtime_error& e) {
            throw std::runtime_error("cannot write truth image '" + name + "': " + e.what());
        }
    });
}

TruthImage render_fisheye(const SkySnapshot& snapshot, const Calibration& calibration, int threads) {
    const sim::SkyKernel& k = snapshot.impl().kernel;
    const sim::FisheyeMapper mapper(calibration.fisheye);
    const sim::HorizonMask mask(calibration.horizon_min_elevation_deg);
    const sim::SunFootprint sun = sim::sun_footprint(k, mapper);
    TruthImage img;
    img.width_px = calibration.width_px;
    img.height_px = calibration.height_px;
    img.rgb.assign(static_cast<std::size_t>(img.width_px) * static_cast<std::size_t>(img.height_px) * 3, 0.f);
    std::vector<std::uint64_t> bad_rows(static_cast<std::size_t>(img.height_px), 0);
    parallel_rows(img.height_px, threads, [&](int y) {
        float* row = img.rgb.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(img.width_px) * 3;
        std::uint64_t bad = 0;
        for (int x = 0; x < img.width_px; ++x) {
            sim::Vec3f d;
            float rho;
            if (!mapper.direction(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, d, rho)) continue;
            const sim::Rgbf c = sim::pixel_radiance(k, mapper, mask, sun, x, y, d);
            if (!(std::isfinite(c.r) && std::isfinite(c.g) && std::isfinite(c.b))) {
                ++bad;
                continue;
            }
            row[x * 3] = c.r;
            row[x * 3 + 1] = c.g;
            row[x * 3 + 2] = c.b;
        }
        bad_rows[static_cast<std::size_t>(y)] = bad;
    });
    sim::throw_if_nonfinite(bad_rows, "sim_nonfinite_radiance", "radiance");
    return img;
}

}  // namespace skyprobe

namespace skyprobe {

TruthCloudMask render_cloud_mask(const SkySnapshot& snapshot, const Calibration& calibration, int threads) {
    const sim::SkyKernel& k = snapshot.impl().kernel;
    const sim::FisheyeMapper mapper(calibration.fisheye);
    const sim::HorizonMask horizon(calibration.horizon_min_elevation_deg);
    TruthCloudMask mask;
    mask.width_px = calibration.width_px;
    mask.height_px = calibration.height_px;
    mask.cloud.assign(static_cast<std::size_t>(mask.width_px) * static_cast<std::size_t>(mask.height_px),
                      kTruthCloudNotSky);
    const bool clouds = k.procedural && k.clouds.enabled;
    parallel_rows(mask.height_px, threads, [&](int y) {
        std::uint8_t* row = mask.cloud.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(mask.width_px);
        for (int x = 0; x < mask.width_px; ++x) {
            sim::Vec3f d;
            float rho;
            if (!mapper.direction(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, d, rho)) continue;
            if (horizon.obstructed(d) || d.z <= 0.f) continue;
            // The same footprint the radiance is rendered with, so the mask matches the image.
            const float tau = clouds ? k.clouds.optical_depth(d, mapper.footprint_rad) : 0.f;
            row[x] = tau >= static_cast<float>(kTruthCloudMinOpticalDepth) ? 1 : 0;
        }
    });
    return mask;
}

void write_cloud_mask_exr(const TruthCloudMask& mask, const std::filesystem::path& path) {
    const std::string name = path.string();
    const std::size_t n = static_cast<std::size_t>(mask.width_px) * static_cast<std::size_t>(mask.height_px);
    if (mask.width_px <= 0 || mask.height_px <= 0 || mask.cloud.size() != n)
        throw std::runtime_error("cloud mask for '" + name + "' has inconsistent dimensions");
    std::vector<float> rgb(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
        const float v = mask.cloud[i] == kTruthCloudNotSky ? -1.f : static_cast<float>(mask.cloud[i]);
        rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = v;
    }
    replace_file_atomically(path, [&](const std::filesystem::path& temporary) {
        try {
            write_exr_rgb(temporary, mask.width_px, mask.height_px, rgb,
                          {{"skyprobe:units", "cloud mask: 1 cloud, 0 clear, -1 not sky"},
                           {"skyprobe:cloud_min_optical_depth", std::to_string(kTruthCloudMinOpticalDepth)}});
        } catch (const std::runtime_error& e) {
            throw std::runtime_error("cannot write cloud mask '" + name + "': " + e.what());
        }
    });
}

}  // namespace skyprobe
