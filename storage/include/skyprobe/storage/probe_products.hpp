// An archived probe's products (skyprobe/products) and where they live: computed from its pixels,
// carried in its EXR header (skyprobe:products), recorded in the catalog. Shared by the daemon
// (after each merge, and its start-up backfill) and `skyprobe backfill`.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe {

// The products of a probe, or why there are none.
struct ComputedProducts {
    std::optional<SkyProducts> products;
    std::string error;                        // set exactly when products is empty
    double sun_apparent_elevation_deg = 0.0;  // metadata.sun: the air mass its light crossed
};

// Computes products, keeping the per-pixel tables of the last geometry (ProbeGeometryCache). One
// per thread.
class ProbeProductsMaker {
public:
    // Never throws. A probe whose calibration id is not `calibration`'s is refused: the tables
    // would put its pixels in the wrong directions.
    ComputedProducts compute(const Probe& probe, const Calibration& calibration,
                             const ProductOptions& options) noexcept;
    // With the geometry the probe's own header gives (its fisheye, no calibration file), as
    // `skyprobe products PROBE.exr` computes them.
    ComputedProducts compute(const Probe& probe, const ProductOptions& options) noexcept;

private:
    ProbeGeometryCache geometry_;
};

// The products a probe file's header carries (metadata.products_json); empty when it has none.
// Throws std::invalid_argument when the attribute does not read as products.
std::optional<SkyProducts> products_from_metadata(const ProbeMetadata& metadata);
// Puts the products in the header attribute, in their one JSON serialisation.
void set_products_in_metadata(ProbeMetadata& metadata, const SkyProducts& products);

// Records the outcome for an archived probe (products or the error); false when the catalog
// refused it. Never throws: a catalog failure is logged.
bool record_products(Catalog& catalog, std::int64_t probe_id, const ComputedProducts& computed, UtcTime now) noexcept;

}  // namespace skyprobe
