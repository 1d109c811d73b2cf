// `skyprobe products PROBE.exr [--calibration FILE]`: the probe's sky products (products/README.md)
// and Radiance gendaylit's inputs, as one JSON object on stdout.
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/calibration.hpp"
#include "commands.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/base/options.hpp"
#include "products_options.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/latlong.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe products PROBE.exr [--calibration FILE]\n"
    "  prints the probe's illuminance (GHI, DHI, DNI, facades), sun and cloud products and\n"
    "  gendaylit's inputs as one JSON object; without --calibration the probe's own fisheye is used\n";

}  // namespace

int cmd_products(const Args& args) {
    const auto o = parse_command_line(args, {"--calibration"}, {}, kUsage, PositionalArguments::allowed);
    if (!o) return 0;
    if (o->positional().size() != 1) throw UsageError("products takes one PROBE.exr");
    const std::filesystem::path file = o->positional()[0];
    const Probe probe = read_probe_exr(file);
    const ProbeGeometry geometry = probe_geometry_for(probe, o->get("--calibration"));
    const SkyProducts products = compute_products(probe, geometry);
    const auto gendaylit = gendaylit_inputs(products);
    const nlohmann::json j{{"file", file.string()},
                           {"products", products},
                           {"gendaylit", gendaylit ? nlohmann::json(*gendaylit) : nlohmann::json(nullptr)}};
    std::cout << j.dump(2) << "\n";
    return 0;
}

}  // namespace skyprobe::cli
