// The rig's calibration file (JSON) as a user hands it over: every input is read into a
// calibration that validates and survives the JSON round trip, or refused with
// std::invalid_argument naming the key; an accepted calibration's geometry answers finitely.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/calibration.hpp"

namespace {

skyprobe::Calibration parse(const std::string& text) {
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception&) {
        throw std::invalid_argument("not JSON");
    }
    return skyprobe::calibration_from_json(j);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    skyprobe::Calibration c;
    try {
        c = parse(text);
    } catch (const std::invalid_argument&) {
        return 0;
    }
    c.validate();  // an accepted file is a valid calibration (throws, and so fails, otherwise)
    const skyprobe::Calibration again = skyprobe::calibration_from_json(skyprobe::to_json(c));
    if (skyprobe::to_json(again) != skyprobe::to_json(c)) std::abort();
    // The image centre and a pixel near the edge: directions, solid angles, vignetting.
    for (const double x : {c.fisheye.center_x_px, 0.5, c.width_px - 0.5}) {
        if (const auto d = c.direction_of_pixel(x, c.fisheye.center_y_px)) {
            if (!std::isfinite(d->azimuth_deg) || !std::isfinite(d->elevation_deg)) std::abort();
            (void)c.pixel_of_direction(*d);
            (void)c.is_sky(*d);
        }
    }
    for (const auto& v : c.vignetting) (void)c.vignetting_at(v.f_number, 0.5);
    (void)c.pixel_solid_angle_sr(0.5);
    (void)c.noise.at_iso(c.noise.reference_iso * 2).variance_dn2(100.0);
    return 0;
}
