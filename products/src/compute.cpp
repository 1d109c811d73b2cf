// The products of one probe: one pass over the geometry's sky pixels for the horizontal and façade
// integrals (collecting the pixels near the sun on the way), then the sun from those few pixels.
#include "skyprobe/products/compute.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "clear_sky_sun.hpp"
#include "cloud_reference.hpp"
#include "sky_pass.hpp"
#include "skyprobe/capture/probe_flag.hpp"
#include "sun_measure.hpp"
#include "skyprobe/hdr/integrals.hpp"

namespace skyprobe {

namespace {

using products_detail::NearSun;
using products_detail::SunMeasurement;
using products_detail::dot;
using products_detail::luminance;
using products_detail::measure_sun;

constexpr double kDeg = std::numbers::pi / 180.0;
// Below this elevation sin(altitude) turns the small (GH − DH) into a large, unreliable DN.
constexpr double kDifferenceMinElevationDeg = 2.0;
// A probe merged without a site has no ephemeris: no sun to look for, no clear sky to compare with.
constexpr const char* kSiteUnknown = "site unknown: the sun's position was not computed";

using Integral = products_detail::FlaggedSum;
MeasuredValue measured(const Integral& i) { return MeasuredValue::of(i.sum.value(), i.lower_bound); }

// Calls fn(luminance × solid angle, direction, saturated) for every sky pixel with a sample.
template <class Fn>
void for_each_sky_pixel(const Probe& probe, const ProbeGeometry& g, Fn&& fn) {
    const Rgb& w = probe.luminance_weights;
    for (std::size_t k = 0; k < g.size(); ++k) {
        const std::size_t o = g.pixel_index(k);
        const auto v = static_cast<Validity>(probe.validity[o]);
        if (v == Validity::outside_image) continue;
        fn(luminance(&probe.rgb_cd_m2[3 * o], w) * g.solid_angle_sr(k), g.direction(k), v == Validity::saturated_all);
    }
}

void fill_sun_down(SkyProducts& p, const MeasuredValue& ghi, const std::string& reason) {
    p.illuminance.dhi_lx = ghi;
    p.illuminance.dni_lx = MeasuredValue::not_available(reason);
    p.illuminance.dni_from_difference_lx = MeasuredValue::not_available(reason);
    p.illuminance.dni_disagreement_fraction = MeasuredValue::not_available(reason);
    SunProducts& s = p.sun;
    s.azimuth_deg = s.elevation_deg = s.illuminance_lx = s.solid_angle_sr = s.ephemeris_offset_deg = s.direct_share =
        MeasuredValue::not_available(reason);
    s.rgb = MeasuredRgb::not_available(reason);
    s.visible = MeasuredFlag::not_available(reason);
}

void fill_sun(SkyProducts& p, const SunMeasurement& m, const MeasuredValue& ghi, std::size_t saturated_pixels,
              const SunPosition& ephemeris) {
    IlluminanceProducts& il = p.illuminance;
    SunProducts& s = p.sun;
    const bool cone_lb = m.excess_lx.lower_bound;
    const double cone_lx = m.excess_lx.sum.value() + m.surround_lx;
    il.dni_lx = MeasuredValue::of(cone_lx, cone_lb);
    // DHI has the cone's pixels removed: it is a lower bound only for a saturated pixel outside it.
    const double dhi = *ghi.value - m.excess_horizontal_lx.sum.value() - m.surround_horizontal_lx;
    il.dhi_lx = MeasuredValue::of(dhi, saturated_pixels > m.cone_saturated_pixels);
    const SkyDirection centre = from_unit_vector(m.centre);
    if (centre.elevation_deg >= kDifferenceMinElevationDeg) {
        const double dn = (*ghi.value - dhi) / std::sin(centre.elevation_deg * kDeg);
        il.dni_from_difference_lx = MeasuredValue::of(dn, cone_lb);
        il.dni_disagreement_fraction =
            cone_lx > 0.0 ? MeasuredValue::of((dn - cone_lx) / cone_lx)
                       : MeasuredValue::not_available("no direct light in the cone");
    } else {
        const std::string reason = "sun below " + std::to_string(static_cast<int>(kDifferenceMinElevationDeg)) +
                                   " deg: (GH - DH) / sin(altitude) is unreliable";
        il.dni_from_difference_lx = MeasuredValue::not_available(reason);
        il.dni_disagreement_fraction = MeasuredValue::not_available(reason);
    }

    const double clear_lx = products_detail::clear_sky_direct_normal_lx(ephemeris.apparent_elevation_deg);
    const double excess_lx = std::max(0.0, m.excess_lx.sum.value());
    s.illuminance_lx = MeasuredValue::of(excess_lx, m.excess_lx.lower_bound);
    s.solid_angle_sr = MeasuredValue::of(m.cone_sr);
    s.rgb = MeasuredRgb::of({std::max(0.0, m.excess_rgb[0].value()), std::max(0.0, m.excess_rgb[1].value()),
                             std::max(0.0, m.excess_rgb[2].value())},
                            m.excess_lx.lower_bound);
    if (clear_lx > 0.0) {
        const double share = excess_lx / clear_lx;
        s.direct_share = MeasuredValue::of(share, m.excess_lx.lower_bound);
        // A disc saturated even in the shortest frame is far brighter than any sky, so it shows,
        // whatever share its lower-bound energy reaches.
        s.visible = MeasuredFlag::of(share >= kSunVisibleShare || m.excess_lx.lower_bound);
    } else {
        s.direct_share = MeasuredValue::not_available("the clear-sky sun has no direct light at this elevation");
        s.visible = MeasuredFlag::of(excess_lx > 0.0);
    }
    if (s.visible.value.value_or(false)) {
        s.azimuth_deg = MeasuredValue::of(centre.azimuth_deg);
        s.elevation_deg = MeasuredValue::of(centre.elevation_deg);
        s.ephemeris_offset_deg = MeasuredValue::of(
            angular_distance_deg(centre, {ephemeris.azimuth_deg, ephemeris.apparent_elevation_deg}));
    } else {
        const std::string reason = "sun not visible: its disc does not stand out of its surround";
        s.azimuth_deg = s.elevation_deg = s.ephemeris_offset_deg = MeasuredValue::not_available(reason);
    }
}

void check_albedo(std::optional<double> albedo) {
    if (albedo && !(*albedo >= 0.0 && *albedo <= 1.0)) {
        throw std::invalid_argument("ground albedo must be in [0, 1], got " + std::to_string(*albedo));
    }
}

}  // namespace

SunPosition probe_sun_ephemeris(const Probe& probe) { return probe.metadata.sun; }

ProductsWithMask compute_products_with_mask(const Probe& probe, const ProbeGeometry& geometry,
                                            const ProductOptions& options) {
    geometry.require_match(probe, "products");
    check_albedo(options.ground_albedo);
    const SunPosition ephemeris = probe_sun_ephemeris(probe);
    const auto& flags = probe.metadata.flags;
    const bool site_known = !has_flag(flags, ProbeFlag::site_unknown);
    const bool sun_up = site_known && ephemeris.apparent_elevation_deg > -0.265;
    const auto ephemeris_dir = to_unit_vector({ephemeris.azimuth_deg, ephemeris.apparent_elevation_deg});
    ProductsWithMask out;
    products_detail::SkyPassRequest request;
    request.sun_dir = ephemeris_dir;
    request.collect_near_sun = sun_up;
    std::optional<products_detail::CloudReference> clouds;
    std::string clouds_why_not = kSiteUnknown;
    if (site_known) clouds = products_detail::CloudReference::prepare(probe, geometry, ephemeris, clouds_why_not);
    if (clouds) {
        out.cloud_mask.width_px = probe.width_px;
        out.cloud_mask.height_px = probe.height_px;
        out.cloud_mask.classes.assign(probe.validity.size(), static_cast<std::uint8_t>(CloudClass::not_sky));
        request.clouds = &*clouds;
        request.mask = &out.cloud_mask;
    }
    const products_detail::SkyPass pass = products_detail::run_sky_pass(probe, geometry, request);

    SkyProducts& p = out.products;
    p.sun.ephemeris_azimuth_deg = ephemeris.azimuth_deg;
    p.sun.ephemeris_elevation_deg = ephemeris.apparent_elevation_deg;
    p.illuminance.ghi_lx = measured(pass.ghi);
    p.illuminance.vertical_lx = {measured(pass.facade[0]), measured(pass.facade[1]), measured(pass.facade[2]),
                                 measured(pass.facade[3])};
    if (sun_up) {
        fill_sun(p, measure_sun(probe, geometry, pass.near_sun, ephemeris_dir), p.illuminance.ghi_lx,
                 pass.saturated_pixels, ephemeris);
    } else {
        fill_sun_down(p, p.illuminance.ghi_lx, site_known ? "sun below the horizon" : kSiteUnknown);
    }
    p.clouds.fraction = clouds ? products_detail::cloud_fraction(pass) : MeasuredValue::not_available(clouds_why_not);
    return out;
}

SkyProducts compute_products(const Probe& probe, const ProbeGeometry& geometry, const ProductOptions& options) {
    return compute_products_with_mask(probe, geometry, options).products;
}

MeasuredValue plane_illuminance(const Probe& probe, const ProbeGeometry& geometry, const PlaneOrientation& plane,
                                std::optional<double> ground_albedo) {
    geometry.require_match(probe, "plane illuminance");
    check_albedo(ground_albedo);
    if (!std::isfinite(plane.azimuth_deg) || !(plane.tilt_deg >= 0.0 && plane.tilt_deg <= 180.0)) {
        throw std::invalid_argument("plane illuminance: azimuth must be finite and tilt in [0, 180] deg");
    }
    const double st = std::sin(plane.tilt_deg * kDeg), ct = std::cos(plane.tilt_deg * kDeg);
    const std::array<double, 3> n{st * std::sin(plane.azimuth_deg * kDeg), st * std::cos(plane.azimuth_deg * kDeg), ct};
    Integral sky, ghi;
    for_each_sky_pixel(probe, geometry, [&](double e, const float* d, bool saturated) {
        const double c = dot(d, n);
        if (c > 0.0) sky.add(e * c, saturated);
        if (ground_albedo) ghi.add(e * d[2], saturated);
    });
    double total = sky.sum.value();
    bool lower_bound = sky.lower_bound;
    if (ground_albedo) {
        // Isotropic ground of albedo ρ lit by GHI: radiance ρ·GHI/π over the plane's view of the ground.
        total += *ground_albedo * ghi.sum.value() * (1.0 - ct) / 2.0;
        lower_bound = lower_bound || (ghi.lower_bound && *ground_albedo > 0.0 && ct < 1.0);
    }
    return MeasuredValue::of(total, lower_bound);
}

}  // namespace skyprobe
