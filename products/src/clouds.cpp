#include "skyprobe/products/clouds.hpp"

#include "cloud_reference.hpp"
#include "sky_pass.hpp"

namespace skyprobe {

CloudDetection detect_clouds(const Probe& probe, const ProbeGeometry& geometry, const SunPosition& sun) {
    geometry.require_match(probe, "clouds");
    CloudDetection out;
    out.mask.width_px = probe.width_px;
    out.mask.height_px = probe.height_px;
    out.mask.classes.assign(probe.validity.size(), static_cast<std::uint8_t>(CloudClass::not_sky));
    std::string why_not;
    const auto reference = products_detail::CloudReference::prepare(probe, geometry, sun, why_not);
    if (!reference) {
        out.fraction = MeasuredValue::not_available(why_not);
        return out;
    }
    products_detail::SkyPassRequest request;
    request.sun_dir = to_unit_vector({sun.azimuth_deg, sun.apparent_elevation_deg});
    request.clouds = &*reference;
    request.mask = &out.mask;
    const products_detail::SkyPass pass = products_detail::run_sky_pass(probe, geometry, request);
    out.fraction = cloud_fraction(pass);
    return out;
}

}  // namespace skyprobe
