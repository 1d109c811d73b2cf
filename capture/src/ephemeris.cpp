#include "skyprobe/capture/ephemeris.hpp"

#include <erfa.h>
#include <erfam.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace skyprobe {

namespace {

constexpr double kRadPerDeg = ERFA_DD2R;
constexpr double kDegPerRad = ERFA_DR2D;
// Refraction model inputs for the "standard" apparent elevation: 10 °C, moderate humidity,
// visible light (the camera's green channel).
constexpr double kStandardTemperatureC = 10.0;
constexpr double kStandardRelativeHumidity = 0.5;
constexpr double kVisibleWavelengthUm = 0.55;

void validate_site(const Site& site) {
    if (!(site.latitude_deg >= -90.0 && site.latitude_deg <= 90.0)) {
        throw std::invalid_argument("site latitude " + std::to_string(site.latitude_deg) +
                                    " deg is out of range [-90, 90]");
    }
    if (!(site.longitude_deg >= -180.0 && site.longitude_deg <= 180.0)) {
        throw std::invalid_argument("site longitude " + std::to_string(site.longitude_deg) +
                                    " deg is out of range [-180, 180]");
    }
    if (!(site.elevation_m >= -1000.0 && site.elevation_m <= 10000.0)) {
        throw std::invalid_argument("site elevation " + std::to_string(site.elevation_m) +
                                    " m is out of range [-1000, 10000]");
    }
}

// Standard pressure at a height, as the ERFA documentation suggests for eraRefco.
double standard_pressure_hpa(double elevation_m) {
    return 1013.25 * std::exp(-elevation_m / (29.3 * (273.15 + kStandardTemperatureC)));
}

// UTC as ERFA's two-part quasi Julian date (leap-second aware).
void utc_julian_date(UtcTime t, double& utc1, double& utc2) {
    const auto day = std::chrono::floor<std::chrono::days>(t);
    const std::chrono::year_month_day ymd{day};
    const double seconds_of_day = duration_to_seconds(t - day);
    const int hours = static_cast<int>(seconds_of_day / 3600.0);
    const int minutes = static_cast<int>((seconds_of_day - hours * 3600.0) / 60.0);
    const double seconds = seconds_of_day - hours * 3600.0 - minutes * 60.0;
    const int status = eraDtf2d("UTC", static_cast<int>(ymd.year()), static_cast<int>(unsigned(ymd.month())),
                                static_cast<int>(unsigned(ymd.day())), hours, minutes, seconds, &utc1, &utc2);
    // +1 is "dubious year" (beyond ERFA's leap-second table): still the best available answer.
    if (status < 0) {
        throw std::invalid_argument("ERFA cannot convert time " + format_iso8601_utc(t) + " (status " +
                                    std::to_string(status) + ")");
    }
}

struct Observed {
    double azimuth_deg;
    double zenith_deg;
};

// ICRS -> observed for the Sun. The Sun's barycentric position comes from the same ERFA context
// (SSB->observer minus Sun->observer). Handing ERFA that direction with the matching parallax
// makes its proper-motion/parallax step (linear in the parallax) produce exactly the vector
// from the observer to the Sun; aberration and (negligible) light deflection follow as for a star.
Observed observe_sun(eraASTROM& astrom) {
    double sun_b[3];
    for (int i = 0; i < 3; ++i) {
        sun_b[i] = astrom.eb[i] - astrom.eh[i] * astrom.em;
    }
    double ra = 0.0;
    double dec = 0.0;
    eraC2s(sun_b, &ra, &dec);
    const double sun_ssb_au = eraPm(sun_b);
    const double parallax_arcsec = (1.0 / sun_ssb_au) / ERFA_DAS2R;

    double ri = 0.0;
    double di = 0.0;
    eraAtciq(ra, dec, 0.0, 0.0, parallax_arcsec, 0.0, &astrom, &ri, &di);
    double aob = 0.0;
    double zob = 0.0;
    double hob = 0.0;
    double dob = 0.0;
    double rob = 0.0;
    eraAtioq(ri, di, &astrom, &aob, &zob, &hob, &dob, &rob);
    return {eraAnp(aob) * kDegPerRad, zob * kDegPerRad};
}

struct SunContext {
    eraASTROM astrom;
    double distance_au;
};

SunContext prepare(const Site& site, UtcTime t, double pressure_hpa) {
    double utc1 = 0.0;
    double utc2 = 0.0;
    utc_julian_date(t, utc1, utc2);
    SunContext ctx{};
    double eo = 0.0;
    // dut1 = 0 (UT1 ~ UTC to 0.9 s, < 0.004 deg of hour angle) and no polar motion: a sky camera
    // needs neither IERS bulletins nor a network.
    const int status = eraApco13(utc1, utc2, 0.0, site.longitude_deg * kRadPerDeg, site.latitude_deg * kRadPerDeg,
                                 site.elevation_m, 0.0, 0.0, pressure_hpa, kStandardTemperatureC,
                                 kStandardRelativeHumidity, kVisibleWavelengthUm, &ctx.astrom, &eo);
    if (status < 0) {
        throw std::invalid_argument("ERFA rejects time " + format_iso8601_utc(t) + " (status " +
                                    std::to_string(status) + ")");
    }
    ctx.distance_au = ctx.astrom.em;
    return ctx;
}

double geometric_elevation_deg(const Site& site, UtcTime t) {
    SunContext ctx = prepare(site, t, 0.0);
    return 90.0 - observe_sun(ctx.astrom).zenith_deg;
}

// Golden-section search for the maximum of a unimodal f on [a, b], to a second.
template <typename F>
std::pair<UtcTime, double> maximize(const F& f, UtcTime a, UtcTime b) {
    const double ratio = (std::sqrt(5.0) - 1.0) / 2.0;
    double lo = 0.0;
    double hi = duration_to_seconds(b - a);
    const auto at = [&](double s) { return a + seconds_to_duration(s); };
    double x1 = hi - ratio * (hi - lo);
    double x2 = lo + ratio * (hi - lo);
    double f1 = f(at(x1));
    double f2 = f(at(x2));
    while (hi - lo > 1.0) {
        if (f1 < f2) {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + ratio * (hi - lo);
            f2 = f(at(x2));
        } else {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - ratio * (hi - lo);
            f1 = f(at(x1));
        }
    }
    return f1 >= f2 ? std::pair{at(x1), f1} : std::pair{at(x2), f2};
}

}  // namespace

SunPosition sun_position(const Site& site, UtcTime t) {
    validate_site(site);
    SunContext ctx = prepare(site, t, standard_pressure_hpa(site.elevation_m));
    const Observed apparent = observe_sun(ctx.astrom);
    // The same context without refraction (ERFA's refraction is only its A/B constants).
    ctx.astrom.refa = 0.0;
    ctx.astrom.refb = 0.0;
    const Observed geometric = observe_sun(ctx.astrom);

    SunPosition sun;
    sun.azimuth_deg = geometric.azimuth_deg >= 360.0 ? 0.0 : geometric.azimuth_deg;
    sun.elevation_deg = 90.0 - geometric.zenith_deg;
    sun.apparent_elevation_deg = 90.0 - apparent.zenith_deg;
    sun.distance_au = ctx.distance_au;
    return sun;
}

std::optional<UtcTime> next_sun_crossing(const Site& site, UtcTime from, double elevation_deg, bool rising,
                                         Duration horizon) {
    validate_site(site);
    if (!(elevation_deg >= -90.0 && elevation_deg <= 90.0)) {
        throw std::invalid_argument("sun crossing elevation " + std::to_string(elevation_deg) +
                                    " deg is out of range [-90, 90]");
    }
    if (horizon <= Duration::zero() || horizon > std::chrono::days(400)) {
        throw std::invalid_argument("sun crossing search horizon must be between 0 and 400 days, got " +
                                    std::to_string(duration_to_seconds(horizon)) + " s");
    }
    // The sun's elevation moves at most 0.25 deg/min, so 5-minute steps see every crossing except
    // a graze (the sun peaking just past the threshold between two samples, as it does near the
    // start and end of polar night); a sampled local extremum is therefore refined before moving on.
    const Duration step = std::chrono::minutes(5);
    // For a rising crossing f goes from < 0 to >= 0; for a setting one it does so for -f.
    const auto f = [&](UtcTime t) {
        const double above = geometric_elevation_deg(site, t) - elevation_deg;
        return rising ? above : -above;
    };
    const auto bisect = [&](UtcTime a, UtcTime b) {  // f(a) < 0 <= f(b)
        while (b - a > std::chrono::seconds(1)) {
            const UtcTime mid = a + (b - a) / 2;
            if (f(mid) >= 0.0) {
                b = mid;
            } else {
                a = mid;
            }
        }
        return b;
    };
    const UtcTime end = from + horizon;
    UtcTime t0 = from;
    double f0 = f(t0);
    std::optional<std::pair<UtcTime, double>> previous;
    while (t0 < end) {
        const UtcTime t1 = std::min(t0 + step, end);
        const double f1 = f(t1);
        if (f0 < 0.0 && f1 >= 0.0) {
            return bisect(t0, t1);
        }
        if (previous && f0 < 0.0 && f0 > previous->second && f0 >= f1) {
            // A sampled peak below zero: f may poke above zero between the samples.
            const auto [t_peak, f_peak] = maximize(f, previous->first, t1);
            if (f_peak >= 0.0) {
                return bisect(previous->first, t_peak);
            }
        }
        if (previous && f0 >= 0.0 && f0 < previous->second && f0 <= f1) {
            // A sampled trough at or above zero: f may dip below zero and come back up.
            const auto [t_trough, minus_f] = maximize([&](UtcTime t) { return -f(t); }, previous->first, t1);
            if (-minus_f < 0.0) {
                return bisect(t_trough, t1);
            }
        }
        previous = std::pair{t0, f0};
        t0 = t1;
        f0 = f1;
    }
    return std::nullopt;
}

double kasten_young_air_mass(double zenith_deg) {
    return 1.0 / (std::cos(zenith_deg / kDegPerRad) + 0.50572 * std::pow(96.07995 - zenith_deg, -1.6364));
}

}  // namespace skyprobe
