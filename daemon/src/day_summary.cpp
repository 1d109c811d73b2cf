#include "skyprobe/daemon/day_summary.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/ephemeris.hpp"

namespace skyprobe::daemon {

namespace {

// Consecutive probes close enough to bridge, with the seconds between them.
struct Interval {
    const ProductsSeriesRow* a;
    const ProductsSeriesRow* b;
    double seconds;
};

std::vector<Interval> bridged_intervals(const std::vector<ProductsSeriesRow>& rows, double max_gap_s, int& gaps) {
    std::vector<Interval> out;
    gaps = 0;
    for (std::size_t i = 1; i < rows.size(); ++i) {
        const double dt = duration_to_seconds(rows[i].capture_start - rows[i - 1].capture_start);
        if (dt > max_gap_s) {
            ++gaps;
            continue;
        }
        out.push_back({&rows[i - 1], &rows[i], dt});
    }
    return out;
}

MeasuredValue daylight_exposure(const std::vector<Interval>& intervals) {
    double lx_s = 0.0;
    int used = 0;
    bool lower = false;
    for (const Interval& iv : intervals) {
        const MeasuredValue& e0 = iv.a->products.illuminance.ghi_lx;
        const MeasuredValue& e1 = iv.b->products.illuminance.ghi_lx;
        if (!e0.value || !e1.value) continue;
        lx_s += 0.5 * (*e0.value + *e1.value) * iv.seconds;
        lower = lower || e0.lower_bound || e1.lower_bound;
        ++used;
    }
    if (used == 0) return MeasuredValue::not_available("no two consecutive probes with GHI within products.max_gap_s");
    return MeasuredValue::of(lx_s / 3600.0, lower);
}

// The direct normal illuminance a probe says, 0 with the sun below the horizon.
std::optional<double> direct_normal_lx(const ProductsSeriesRow& row, bool& lower) {
    const SunProducts& sun = row.products.sun;
    if (sun.ephemeris_elevation_deg <= 0.0) return 0.0;
    const MeasuredValue& dni = row.products.illuminance.dni_lx;
    if (!dni.value) return std::nullopt;
    lower = lower || dni.lower_bound;
    return *dni.value;
}

// Between two probes the direct light is taken to change linearly: the share of the interval above
// the threshold is where that line lies above it.
double share_above(double e0, double e1, double threshold) {
    const bool up0 = e0 > threshold;
    const bool up1 = e1 > threshold;
    if (up0 && up1) return 1.0;
    if (!up0 && !up1) return 0.0;
    const double crossing = (threshold - e0) / (e1 - e0);  // 0..1 along the interval
    return up0 ? crossing : 1.0 - crossing;
}

MeasuredValue sunshine_duration(const std::vector<Interval>& intervals, double threshold_lx) {
    double seconds = 0.0;
    int used = 0;
    bool lower = false;
    for (const Interval& iv : intervals) {
        bool lower_here = false;
        const auto e0 = direct_normal_lx(*iv.a, lower_here);
        const auto e1 = direct_normal_lx(*iv.b, lower_here);
        if (!e0 || !e1) continue;
        const double share = share_above(*e0, *e1, threshold_lx);
        seconds += share * iv.seconds;
        // A lower bound below the threshold may be sunshine that was not counted.
        lower = lower || (lower_here && share < 1.0);
        ++used;
    }
    if (used == 0) return MeasuredValue::not_available("no two consecutive probes with DNI within products.max_gap_s");
    return MeasuredValue::of(seconds, lower);
}

struct Point {
    double air_mass;
    Rgb rgb_lx;
};

// Least squares of y on x; the residual is the RMS about the line.
struct Line {
    double intercept;
    double slope;
    double residual_rms;
};
Line fit_line(const std::vector<double>& x, const std::vector<double>& y) {
    const double n = static_cast<double>(x.size());
    double sx = 0.0, sy = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        sx += x[i];
        sy += y[i];
    }
    const double mx = sx / n, my = sy / n;
    double sxx = 0.0, sxy = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        sxx += (x[i] - mx) * (x[i] - mx);
        sxy += (x[i] - mx) * (y[i] - my);
    }
    const double slope = sxy / sxx;
    const double intercept = my - slope * mx;
    double ss = 0.0;
    for (std::size_t i = 0; i < x.size(); ++i) {
        const double r = y[i] - (intercept + slope * x[i]);
        ss += r * r;
    }
    return {intercept, slope, std::sqrt(ss / n)};
}

constexpr int kMinFitPoints = 3;
constexpr double kMinAirMassSpan = 0.5;
// A cloud only dims the sun: a point further below the first line than three robust standard
// deviations (1.4826 median absolute residuals), and at least 5% dimmer, is dropped once.
constexpr double kCloudRejectionDeviations = 3.0;
constexpr double kMinCloudDimmingLn = 0.05;

double rejection_depth(const Line& line, const std::vector<double>& x, const std::vector<double>& y) {
    std::vector<double> abs_residuals;
    for (std::size_t i = 0; i < x.size(); ++i)
        abs_residuals.push_back(std::abs(y[i] - (line.intercept + line.slope * x[i])));
    const auto mid = abs_residuals.begin() + static_cast<std::ptrdiff_t>(abs_residuals.size() / 2);
    std::nth_element(abs_residuals.begin(), mid, abs_residuals.end());
    return std::max(kCloudRejectionDeviations * 1.4826 * *mid, kMinCloudDimmingLn);
}

ExtinctionChannel fit_channel(const std::vector<Point>& points, std::size_t c) {
    ExtinctionChannel out;
    std::vector<double> x, y;
    for (const Point& p : points) {
        if (!(p.rgb_lx[c] > 0.0)) continue;
        x.push_back(p.air_mass);
        y.push_back(std::log(p.rgb_lx[c]));
    }
    auto not_available = [&](const std::string& why) {
        out.alpha_lx = out.beta = out.residual_rms = MeasuredValue::not_available(why);
        out.points = static_cast<int>(x.size());
        return out;
    };
    if (static_cast<int>(x.size()) < kMinFitPoints)
        return not_available("fewer than " + std::to_string(kMinFitPoints) + " probes with the sun visible");
    const auto [lo, hi] = std::minmax_element(x.begin(), x.end());
    if (*hi - *lo < kMinAirMassSpan) return not_available("the sun's air mass spans less than 0.5 over the day");
    Line line = fit_line(x, y);
    const double depth = rejection_depth(line, x, y);
    std::vector<double> kept_x, kept_y;
    for (std::size_t i = 0; i < x.size(); ++i) {
        if (y[i] - (line.intercept + line.slope * x[i]) >= -depth) {
            kept_x.push_back(x[i]);
            kept_y.push_back(y[i]);
        }
    }
    if (kept_x.size() != x.size() && static_cast<int>(kept_x.size()) >= kMinFitPoints) {
        const auto [klo, khi] = std::minmax_element(kept_x.begin(), kept_x.end());
        if (*khi - *klo >= kMinAirMassSpan) {
            line = fit_line(kept_x, kept_y);
            x = std::move(kept_x);
        }
    }
    out.points = static_cast<int>(x.size());
    const double alpha = std::exp(line.intercept);
    if (!std::isfinite(alpha) || !std::isfinite(line.slope)) return not_available("the fit is not finite");
    out.alpha_lx = MeasuredValue::of(alpha);
    out.beta = MeasuredValue::of(-line.slope);
    out.residual_rms = MeasuredValue::of(line.residual_rms);
    return out;
}

ExtinctionFit extinction_fit(const std::vector<ProductsSeriesRow>& rows, double min_elevation_deg) {
    std::vector<Point> points;
    for (const ProductsSeriesRow& r : rows) {
        const SunProducts& sun = r.products.sun;
        if (r.sun_apparent_elevation_deg < min_elevation_deg) continue;
        if (!sun.visible.value || !*sun.visible.value) continue;
        if (!sun.rgb.value || sun.rgb.lower_bound) continue;  // a saturated disc says too little
        points.push_back({kasten_young_air_mass(90.0 - r.sun_apparent_elevation_deg), *sun.rgb.value});
    }
    ExtinctionFit fit;
    fit.points = static_cast<int>(points.size());
    if (!points.empty()) {
        const auto [lo, hi] = std::minmax_element(
            points.begin(), points.end(), [](const Point& a, const Point& b) { return a.air_mass < b.air_mass; });
        fit.min_air_mass = lo->air_mass;
        fit.max_air_mass = hi->air_mass;
    }
    for (std::size_t c = 0; c < 3; ++c) fit.rgb[c] = fit_channel(points, c);
    return fit;
}

}  // namespace

DaySummary summarise_day(const std::vector<ProductsSeriesRow>& rows, const DaySummaryOptions& options) {
    DaySummary s;
    s.probes = static_cast<int>(rows.size());
    s.sunshine_threshold_lx = options.sunshine_threshold_lx;
    const std::vector<Interval> intervals = bridged_intervals(rows, options.max_gap_s, s.gaps);
    for (const Interval& iv : intervals) s.bridged_s += iv.seconds;
    s.daylight_exposure_lx_h = daylight_exposure(intervals);
    s.sunshine_duration_s = sunshine_duration(intervals, options.sunshine_threshold_lx);
    s.extinction = extinction_fit(rows, options.min_fit_elevation_deg);
    return s;
}

void to_json(nlohmann::json& j, const ExtinctionChannel& c) {
    j = {{"alpha_lx", c.alpha_lx}, {"beta", c.beta}, {"residual_rms", c.residual_rms}, {"points", c.points}};
}

void to_json(nlohmann::json& j, const DaySummary& s) {
    j = {{"probes", s.probes},
         {"daylight_exposure_lx_h", s.daylight_exposure_lx_h},
         {"sunshine_duration_s", s.sunshine_duration_s},
         {"sunshine_rule",
          {{"direct_normal_threshold_lx", s.sunshine_threshold_lx},
           {"note", "WMO: direct normal irradiance above 120 W/m2, as illuminance (products.sunshine_threshold_lx)"}}},
         {"bridged_s", s.bridged_s},
         {"gaps", s.gaps},
         {"extinction",
          {{"model", "E = alpha * exp(-beta * m), m the Kasten-Young air mass of the apparent zenith angle"},
           {"r", s.extinction.rgb[0]},
           {"g", s.extinction.rgb[1]},
           {"b", s.extinction.rgb[2]},
           {"points", s.extinction.points},
           {"min_air_mass", s.extinction.min_air_mass},
           {"max_air_mass", s.extinction.max_air_mass}}}};
}

}  // namespace skyprobe::daemon
