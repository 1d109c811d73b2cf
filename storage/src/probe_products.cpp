#include "skyprobe/storage/probe_products.hpp"

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

namespace skyprobe {

ComputedProducts ProbeProductsMaker::compute(const Probe& probe, const Calibration& calibration,
                                             const ProductOptions& options) noexcept {
    ComputedProducts out;
    out.sun_apparent_elevation_deg = probe.metadata.sun.apparent_elevation_deg;
    try {
        if (probe.metadata.calibration_id != calibration.id) {
            out.error = "the probe was taken with calibration '" + probe.metadata.calibration_id +
                        "', the daemon has '" + calibration.id + "'";
            return out;
        }
        out.products = compute_products(probe, geometry_.get(probe, calibration), options);
    } catch (const std::exception& e) {
        out.products.reset();
        out.error = std::string("computing the products failed: ") + e.what();
    }
    return out;
}

ComputedProducts ProbeProductsMaker::compute(const Probe& probe, const ProductOptions& options) noexcept {
    ComputedProducts out;
    out.sun_apparent_elevation_deg = probe.metadata.sun.apparent_elevation_deg;
    try {
        out.products = compute_products(probe, ProbeGeometry::of(probe), options);
    } catch (const std::exception& e) {
        out.products.reset();
        out.error = std::string("computing the products failed: ") + e.what();
    }
    return out;
}

std::optional<SkyProducts> products_from_metadata(const ProbeMetadata& metadata) {
    if (metadata.products_json.empty()) return std::nullopt;
    const auto j = nlohmann::json::parse(metadata.products_json, nullptr, false);
    if (j.is_discarded()) throw std::invalid_argument("the header's skyprobe:products is not JSON");
    return j.get<SkyProducts>();
}

void set_products_in_metadata(ProbeMetadata& metadata, const SkyProducts& products) {
    metadata.products_json = nlohmann::json(products).dump();
}

bool record_products(Catalog& catalog, std::int64_t probe_id, const ComputedProducts& computed, UtcTime now) noexcept {
    try {
        if (computed.products) {
            catalog.put_products(probe_id, *computed.products, computed.sun_apparent_elevation_deg, now);
        } else {
            spdlog::warn("event=products_failed id={} reason=\"{}\"", probe_id, computed.error);
            catalog.put_products_error(probe_id, computed.error, now);
        }
        return true;
    } catch (const std::exception& e) {
        spdlog::error("event=products_not_recorded id={} reason=\"{}\"", probe_id, e.what());
        return false;
    }
}

}  // namespace skyprobe
