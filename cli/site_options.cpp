#include "site_options.hpp"

#include <cmath>
#include <string>

namespace skyprobe::cli {

std::optional<Site> site_options(const Options& o) {
    if (!o.has("--lat") && !o.has("--lon")) {
        if (o.has("--elevation")) throw UsageError("--elevation needs --lat and --lon");
        return std::nullopt;
    }
    Site site;
    site.latitude_deg = o.require_number("--lat");
    site.longitude_deg = o.require_number("--lon");
    site.elevation_m = o.number("--elevation", 0.0);
    if (!(std::abs(site.latitude_deg) <= 90.0)) throw UsageError("--lat must be within [-90, 90]");
    if (!(std::abs(site.longitude_deg) <= 180.0)) throw UsageError("--lon must be within [-180, 180]");
    if (!(site.elevation_m >= -500.0 && site.elevation_m <= 9000.0)) {
        throw UsageError("--elevation must be within [-500, 9000] m");
    }
    return site;
}

}  // namespace skyprobe::cli
