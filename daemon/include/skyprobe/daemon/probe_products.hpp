// The daemon's products of one probe (skyprobe/storage/probe_products.hpp): computed on the archive
// writer's thread before the EXR is written (so its header carries them), recorded in the catalog
// once the probe's row exists, and for archived probes without them in the catalog by the start-up
// backfill (which leaves the files as they are; `skyprobe backfill` also rewrites their headers).
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/config/config.hpp"
#include "skyprobe/products/compute.hpp"
#include "skyprobe/storage/archive.hpp"
#include "skyprobe/storage/probe_products.hpp"

namespace skyprobe::daemon {

// The products' options the config sets (products.ground_albedo).
ProductOptions product_options(const ProductsConfig& config);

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
