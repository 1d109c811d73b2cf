// A day's series of probes summarised: daylight exposure, sunshine duration by WMO's rule, and the
// sun's extinction per channel (the seed's alpha * exp(-beta * m), a Langley fit of the day's
// unoccluded sun against the Kasten-Young air mass).
#pragma once

#include <array>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/products/sky_products.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::daemon {

struct DaySummaryOptions {
    double sunshine_threshold_lx = 12000.0;  // direct normal illuminance above which the sun shines
    double max_gap_s = 900.0;                // two probes further apart are not bridged
    // The Langley fit takes the sun from this apparent elevation up (air mass below ~10): lower,
    // the horizon, refraction and the air mass formula's own error dominate.
    double min_fit_elevation_deg = 5.0;
};

// ln(E) = ln(alpha) - beta * m over the fit's points, for one channel of the sun's RGB illuminance.
struct ExtinctionChannel {
    MeasuredValue alpha_lx;      // the sun's channel illuminance extrapolated to air mass 0
    MeasuredValue beta;          // per unit air mass
    MeasuredValue residual_rms;  // of ln(E) about the line
    int points = 0;
};

struct ExtinctionFit {
    std::array<ExtinctionChannel, 3> rgb;  // linear Rec.709 R, G, B
    double min_air_mass = 0.0;
    double max_air_mass = 0.0;
    int points = 0;  // probes with the sun visible and measured at or above min_fit_elevation_deg
};

struct DaySummary {
    int probes = 0;
    MeasuredValue daylight_exposure_lx_h;  // ∫ GHI dt
    MeasuredValue sunshine_duration_s;     // time with direct normal illuminance above the threshold
    double sunshine_threshold_lx = 0.0;
    double bridged_s = 0.0;  // time between consecutive probes no further apart than max_gap_s
    int gaps = 0;            // consecutive probes further apart than max_gap_s
    ExtinctionFit extinction;
};

// `rows` ascending by capture time (Catalog::products_series).
DaySummary summarise_day(const std::vector<ProductsSeriesRow>& rows, const DaySummaryOptions& options);

void to_json(nlohmann::json& j, const ExtinctionChannel& c);
void to_json(nlohmann::json& j, const DaySummary& s);

}  // namespace skyprobe::daemon
