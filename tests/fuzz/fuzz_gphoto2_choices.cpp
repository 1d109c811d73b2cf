// The gphoto2 backend's reading of the choices a camera lists for its shutter, aperture and ISO
// widgets ("1/8000", "0,0100s", "f/5.6", "ISO 400"): every string is parsed or refused, and what
// parses is a positive finite value.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "skyprobe/capture/gphoto2_camera.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string choice(reinterpret_cast<const char*>(data), size);
    if (const auto s = skyprobe::parse_shutter_choice(choice); s && !(std::isfinite(*s) && *s > 0.0)) std::abort();
    if (const auto f = skyprobe::parse_aperture_choice(choice); f && !(std::isfinite(*f) && *f > 0.0)) std::abort();
    if (const auto iso = skyprobe::parse_iso_choice(choice); iso && *iso <= 0) std::abort();
    return 0;
}
