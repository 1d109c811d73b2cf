#include "skyprobe/daemon/probe_products.hpp"

#include <set>

#include <spdlog/spdlog.h>

namespace skyprobe::daemon {

ProductOptions product_options(const ProductsConfig& config) {
    ProductOptions options;
    options.ground_albedo = config.ground_albedo;
    return options;
}

namespace {

// One archived probe's products: from its header when it carries them, else from its pixels.
ComputedProducts products_of_file(const Archive& archive, const ProbeRow& row,
                                  const std::optional<Calibration>& calibration, const ProductOptions& options,
                                  ProbeProductsMaker& maker, bool& from_header) {
    const auto path = archive.absolute_path(row.exr_path);
    ComputedProducts out;
    try {
        const ProbeMetadata metadata = read_probe_metadata(path);
        out.sun_apparent_elevation_deg = metadata.sun.apparent_elevation_deg;
        if (auto products = products_from_metadata(metadata)) {
            from_header = true;
            out.products = std::move(products);
            return out;
        }
    } catch (const std::exception& e) {
        out.error = std::string("reading the probe file failed: ") + e.what();
        return out;
    }
    if (!calibration) {
        out.error = "no calibration to compute the products with (the camera is not set up)";
        return out;
    }
    try {
        return maker.compute(read_probe_exr(path), *calibration, options);
    } catch (const std::exception& e) {
        out.error = std::string("reading the probe file failed: ") + e.what();
        return out;
    }
}

}  // namespace

BackfillReport backfill_products(Archive& archive, const std::optional<Calibration>& calibration,
                                 const ProductOptions& options, const Clock& clock, const std::atomic<bool>& stop) {
    BackfillReport report;
    ProbeProductsMaker maker;
    std::set<std::int64_t> failed_now;  // stay on the work list until the next call
    constexpr int kBatch = 64;
    try {
        while (!stop) {
            const auto batch = archive.catalog().probes_without_products(kBatch + static_cast<int>(failed_now.size()));
            bool progressed = false;
            for (const ProbeRow& row : batch) {
                if (stop) break;
                if (failed_now.count(row.id)) continue;
                progressed = true;
                bool from_header = false;
                const ComputedProducts computed =
                    products_of_file(archive, row, calibration, options, maker, from_header);
                const bool recorded = record_products(archive.catalog(), row.id, computed, clock.now());
                if (!computed.products || !recorded) {
                    failed_now.insert(row.id);
                    ++report.failed;
                } else if (from_header) {
                    ++report.from_header;
                } else {
                    ++report.computed;
                }
            }
            if (!progressed) break;
        }
    } catch (const std::exception& e) {
        spdlog::error("event=products_backfill_failed reason=\"{}\"", e.what());
    }
    report.stopped = stop;
    spdlog::info("event=products_backfilled from_header={} computed={} failed={} stopped={}", report.from_header,
                 report.computed, report.failed, report.stopped);
    return report;
}

}  // namespace skyprobe::daemon
