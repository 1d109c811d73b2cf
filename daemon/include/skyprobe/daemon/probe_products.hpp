// The daemon's products of one probe (skyprobe/products): computed on the archive writer's thread
// before the EXR is written (so its header carries them), recorded in the catalog once the probe's
// row exists, and for archived probes without them computed again by the backfill.
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/config/config.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/products/probe_geometry.hpp"
#include "skyprobe/products/sky_products.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe::daemon {

// The products' options the config sets (products.ground_albedo).
ProductOptions product_options(const ProductsConfig& config);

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

private:
    ProbeGeometryCache geometry_;
};

// The products a probe file's header carries (metadata.products_json); empty when it has none.
// Throws std::invalid_argument when the attribute does not read as products.
std::optional<SkyProducts> products_from_metadata(const ProbeMetadata& metadata);

// Records the outcome for an archived probe (products or the error); false when the catalog
// refused it. Never throws: a catalog failure is logged (the backfill tries again at the next
// start-up).
bool record_products(Catalog& catalog, std::int64_t probe_id, const ComputedProducts& computed, UtcTime now) noexcept;

struct BackfillReport {
    int from_header = 0;   // products read from the EXR header
    int computed = 0;      // products computed from the EXR's pixels
    int failed = 0;        // recorded as errors (unreadable file, another calibration, ...)
    bool stopped = false;  // `stop` was raised before the work list was done
};

// Gives every archived probe (status ok) without products its products, oldest first: the ones its
// EXR header carries, else computed from its pixels with `calibration` (none: recorded as failed).
// Failures are recorded in the catalog with their reason and tried again at the next call. Returns
// when the list is done or `stop` is raised (checked between probes). Never throws.
BackfillReport backfill_products(Archive& archive, const std::optional<Calibration>& calibration,
                                 const ProductOptions& options, const Clock& clock, const std::atomic<bool>& stop);

}  // namespace skyprobe::daemon
