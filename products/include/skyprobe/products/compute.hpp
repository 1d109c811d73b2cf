// The products of one probe (sky_products.hpp) from its calibrated radiance, its calibration and the
// site and sun reference time in its metadata.
#pragma once

#include <optional>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/clouds.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"

namespace skyprobe {

struct ProductOptions {
    // Isotropic ground reflectance for tilted planes: adds albedo · GHI · (1 − cos tilt) / 2. Empty:
    // the sky part only (the four façade figures are always the sky part).
    std::optional<double> ground_albedo;
};

// A plane by the direction its normal faces: azimuth from north through east, tilt from the horizontal
// (0 faces the zenith, 90 is a vertical wall facing `azimuth_deg`, 180 faces the ground).
struct PlaneOrientation {
    double azimuth_deg = 0.0;
    double tilt_deg = 0.0;
};

// The ephemeris at the probe's sun reference time (metadata.site, metadata.sun_reference_time).
SunPosition probe_sun_ephemeris(const Probe& probe);

// Throws std::invalid_argument naming the cause (empty or inconsistent probe, a geometry of another
// probe, a negative or non-finite albedo).
SkyProducts compute_products(const Probe& probe, const ProbeGeometry& geometry, const ProductOptions& options = {});
// The same plus the per-pixel cloud mask.
struct ProductsWithMask {
    SkyProducts products;
    CloudMask cloud_mask;
};
ProductsWithMask compute_products_with_mask(const Probe& probe, const ProbeGeometry& geometry,
                                            const ProductOptions& options = {});

// Illuminance on a plane (lux): ∫ L max(0, n·ω) dΩ over the sky, plus the ground part when an albedo is
// given. A lower bound when a saturated pixel faces the plane. Throws std::invalid_argument for a
// non-finite orientation or an albedo outside [0, 1].
MeasuredValue plane_illuminance(const Probe& probe, const ProbeGeometry& geometry, const PlaneOrientation& plane,
                                std::optional<double> ground_albedo = std::nullopt);

}  // namespace skyprobe
