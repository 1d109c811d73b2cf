// Internal: the one pass over a probe's sky pixels that every per-probe product reads from: the
// horizontal and façade integrals, the pixels near the sun, and each pixel's cloud class. One pass,
// because at full size the probe's pixels and the geometry's tables are far larger than the caches:
// the products cost what reading them once costs.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "cloud_reference.hpp"
#include "skyprobe/hdr/integrals.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/clouds.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"
#include "sun_measure.hpp"

namespace skyprobe::products_detail {

struct SkyPass {
    FlaggedSum ghi;                    // ∫ L cosθ dΩ
    std::array<FlaggedSum, 4> facade;  // N, E, S, W: ∫ L max(0, cos to the façade's normal) dΩ
    std::vector<NearSun> near_sun;     // the pixels within kSunSearchDeg of the sun, in table order
    std::size_t saturated_pixels = 0;
    NeumaierSum cloud_sr, classified_sr;
};

// What the pass looks for besides the integrals.
struct SkyPassRequest {
    std::array<double, 3> sun_dir{0.0, 0.0, 1.0};  // the ephemeris (x east, y north, z up)
    bool collect_near_sun = false;
    const CloudReference* clouds = nullptr;  // with `mask`: classify every sky pixel into it
    CloudMask* mask = nullptr;               // the probe's size, initialised to not_sky
};

SkyPass run_sky_pass(const Probe& probe, const ProbeGeometry& geometry, const SkyPassRequest& request);

// The classified pixels' cloud share by solid angle.
MeasuredValue cloud_fraction(const SkyPass& pass);

}  // namespace skyprobe::products_detail
