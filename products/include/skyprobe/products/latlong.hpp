// Render-ready exports of a probe: an equirectangular (lat-long) environment map in OpenEXR's
// envmap=latlong convention, the sun as a directional light (JSON), and Radiance gendaylit's inputs.
//
// The map's frame is OpenEXR's (ImfEnvmap.h), right-handed: +x east, +y up (the zenith), +z south, so
// north is -z. Pixel (u, v) of a W x H map has longitude φ = -2π (u / (W - 1) - 0.5) and latitude
// λ = -π (v / (H - 1) - 0.5), direction (sin φ cos λ, sin λ, cos φ cos λ): row 0 is the zenith, the
// centre column faces south, east is a quarter to the left of it, north is at the left and right edges.
#pragma once

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"

namespace skyprobe {

enum class SunInMap { keep, remove };
// "keep" / "remove"; throws std::invalid_argument naming the text and the valid values.
SunInMap sun_in_map_from_name(const std::string& name);

struct LatLongOptions {
    int width_px = 2048;  // height is width / 2; even and at least 8
    SunInMap sun = SunInMap::keep;
    Rgb ground_rgb_cd_m2{0.0, 0.0, 0.0};  // the lower hemisphere's radiance
};

// The sun as a directional light in the map's frame.
struct SunLight {
    std::array<double, 3> direction{0.0, 1.0, 0.0};  // unit vector toward the sun, map frame
    double illuminance_lx = 0.0;                     // at normal incidence
    double angular_diameter_deg = 0.0;               // of the cone whose energy it carries
    Rgb rgb_lx{0.0, 0.0, 0.0};                       // per channel, ∫ RGB dΩ (sums to illuminance by luminance weights)
    bool lower_bound = false;
};
void to_json(nlohmann::json& j, const SunLight& light);
void from_json(const nlohmann::json& j, SunLight& light);

struct LatLongMap {
    int width_px = 0;
    int height_px = 0;
    std::vector<float> rgb;  // interleaved linear Rec.709, cd/m²
    // With the sun removed: the energy taken out of the map. Empty when the sun was kept, or when it
    // is below the horizon or unmeasured.
    std::optional<SunLight> sun_light;
};

// A direction (x east, y north, z up) in the map's frame, and back.
std::array<double, 3> to_map_frame(const std::array<double, 3>& east_north_up);
std::array<double, 3> from_map_frame(const std::array<double, 3>& map);

// The unit direction (map frame) of map pixel (u, v) and the solid angle the pixel stands for: its
// band of latitude halfway to its neighbours (the first and last rows reach the poles) times its
// longitude width (the first and last columns, on the same meridian, half each).
std::array<double, 3> latlong_pixel_direction(int width_px, int height_px, int u, int v);
double latlong_pixel_solid_angle_sr(int width_px, int height_px, int u, int v);
// The map pixel nearest a unit direction in the map frame.
std::array<int, 2> latlong_pixel_of(int width_px, int height_px, const std::array<double, 3>& map_direction);

// Area-correct resampling: every probe pixel's radiance × solid angle lands in the map pixel its
// direction falls in (weighted by solid angle), so ∫ L dΩ over any large region is kept; map pixels no
// probe pixel reaches (near the zenith the map is finer than the probe) take the probe's value at
// their centre. Throws std::invalid_argument for a bad width or geometry.
LatLongMap make_latlong(const Probe& probe, const ProbeGeometry& geometry, const LatLongOptions& options = {});
// The sun light of a probe with the disc plus circumsolar cone (sun_energy's 5° around the disc) as
// measured; empty when the sun is below the horizon or has no energy above the surround.
std::optional<SunLight> measure_sun_light(const Probe& probe, const ProbeGeometry& geometry);

// Writes a float32 RGB OpenEXR with envmap=latlong and skyprobe:frame attributes, atomically.
// Throws ProbeFileError naming the path.
void write_latlong_exr(const LatLongMap& map, const Probe& probe, const std::filesystem::path& path);

// Radiance's gendaylit rebuilds a Perez sky from the sun's position and two measured values; with -L
// they are direct normal and diffuse horizontal illuminance in lux (no luminous-efficacy model
// needed). Its -ang azimuth is measured from south, positive toward west.
struct GendaylitInputs {
    double altitude_deg = 0.0;
    double azimuth_deg = 0.0;  // gendaylit's convention: from south, west positive
    double direct_normal_lx = 0.0;
    double diffuse_horizontal_lx = 0.0;
    std::string command_line() const;  // "gendaylit -ang ALT AZ -L DN DH"
};
void to_json(nlohmann::json& j, const GendaylitInputs& g);
// Empty when the sun is below the horizon or DNI/DHI are not available.
std::optional<GendaylitInputs> gendaylit_inputs(const SkyProducts& products);

}  // namespace skyprobe
