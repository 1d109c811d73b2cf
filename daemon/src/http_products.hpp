// The products' routes of the HTTP API: a day's series and summary (from the catalog alone) and one
// probe's products, lat-long map, sun light and illuminance on a plane. Internal to the daemon.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/storage/catalog.hpp"

namespace httplib {
class Server;
}

namespace skyprobe::daemon {

class Service;

// GET /api/v1/days, /api/v1/days/{date}, /api/v1/probes/{id}/products, /latlong.exr, /sun.json,
// /illuminance.
void install_product_routes(httplib::Server& server, Service& service);

// What a probe's JSON says of its products: the products, {"error": ...} when computing them failed,
// or null while they are not computed.
nlohmann::json probe_products_json(const Catalog& catalog, std::int64_t probe_id);

// A day's series as CSV: one header line (units in the column names), one line per probe.
std::string day_series_csv(const std::vector<ProductsSeriesRow>& rows);
// The chart's series of a day, one array per column (the CSV's names, and frame_count), figures to six significant
// digits, null where not available: GET /api/v1/days/{date}?format=series.
nlohmann::json day_series_columns(const std::vector<ProductsSeriesRow>& rows);

}  // namespace skyprobe::daemon
