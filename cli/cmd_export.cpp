// `skyprobe export PROBE.exr --latlong OUT.exr [--width N] [--sun keep|remove] [--sun-json OUT.json]`:
// the probe as an equirectangular environment map (OpenEXR latlong convention) and its sun as a
// directional light (JSON). With --sun remove the map's sun cone is filled from its surround and the
// light carries exactly what was taken out.
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/base/atomic_file.hpp"
#include "commands.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/base/options.hpp"
#include "products_options.hpp"
#include "skyprobe/products/latlong.hpp"

namespace skyprobe::cli {

namespace {

constexpr const char* kUsage =
    "usage: skyprobe export PROBE.exr --latlong OUT.exr [--width N] [--sun keep|remove]\n"
    "         [--sun-json OUT.json] [--calibration FILE]\n"
    "  writes a 2:1 float lat-long map (+y up, north at -z, OpenEXR envmap=latlong; default width 2048)\n"
    "  and, with --sun-json, the sun as a directional light in the map's frame\n";

void write_json_file(const std::filesystem::path& path, const nlohmann::json& j) {
    const std::string text = j.dump(2) + "\n";
    write_file_atomically(path, {reinterpret_cast<const unsigned char*>(text.data()), text.size()});
}

}  // namespace

int cmd_export(const Args& args) {
    const auto o = parse_command_line(args, {"--latlong", "--width", "--sun", "--sun-json", "--calibration"}, {},
                                      kUsage, PositionalArguments::allowed);
    if (!o) return 0;
    if (o->positional().size() != 1) throw UsageError("export takes one PROBE.exr");
    const std::filesystem::path out = o->require("--latlong");
    LatLongOptions options;
    const long long width = o->integer("--width", options.width_px);
    if (width < 8 || width > 65536 || width % 2 != 0) {
        throw UsageError("--width must be an even number of pixels from 8 to 65536, got " + std::to_string(width));
    }
    options.width_px = static_cast<int>(width);
    try {
        options.sun = sun_in_map_from_name(o->get_or("--sun", "keep"));
    } catch (const std::invalid_argument& e) {
        throw UsageError(std::string("--sun: ") + e.what());
    }
    const Probe probe = read_probe_exr(o->positional()[0]);
    const ProbeGeometry geometry = probe_geometry_for(probe, o->get("--calibration"));
    const LatLongMap map = make_latlong(probe, geometry, options);
    write_latlong_exr(map, probe, out);
    const std::optional<SunLight> light = options.sun == SunInMap::remove ? map.sun_light : measure_sun_light(probe, geometry);
    nlohmann::json summary{{"latlong", out.string()},
                           {"width_px", map.width_px},
                           {"height_px", map.height_px},
                           {"sun", options.sun == SunInMap::remove ? "remove" : "keep"},
                           {"sun_light", light ? nlohmann::json(*light) : nlohmann::json(nullptr)}};
    if (const auto json_path = o->get("--sun-json")) {
        // No light (the sun down or not seen) is written as null, so a renderer's script sees why.
        write_json_file(*json_path, light ? nlohmann::json(*light) : nlohmann::json(nullptr));
        summary["sun_json"] = *json_path;
    }
    std::cout << summary.dump() << "\n";
    return 0;
}

}  // namespace skyprobe::cli
