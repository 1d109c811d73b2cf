#include "skyprobe/hdr/integrals.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <spdlog/spdlog.h>

#include "skyprobe/base/parallel_rows.hpp"

namespace skyprobe {

namespace {

constexpr double kSunDiscRadiusDeg = 0.265;
// Below this smaller semi-axis (a disc under two pixels across) the fit cannot tell the disc's colour
// from its position (estimate_disc_peak).
constexpr double kResolvedDiscSemiAxisPx = 1.0;

struct Accum {
    std::array<NeumaierSum, 3> rgb;
    NeumaierSum luminance;
    NeumaierSum solid_angle;
    NeumaierSum vx, vy, vz;  // energy-weighted direction (directional_sun)
    std::uint64_t pixels = 0;
    bool lower_bound = false;

    void add(const Accum& o) {
        for (std::size_t c = 0; c < 3; ++c) {
            rgb[c].add(o.rgb[c]);
        }
        luminance.add(o.luminance);
        solid_angle.add(o.solid_angle);
        vx.add(o.vx);
        vy.add(o.vy);
        vz.add(o.vz);
        pixels += o.pixels;
        lower_bound = lower_bound || o.lower_bound;
    }
    ProbeIntegral result() const {
        ProbeIntegral r;
        for (std::size_t c = 0; c < 3; ++c) {
            r.rgb_sr[c] = rgb[c].value();
        }
        r.luminance_lx = luminance.value();
        r.solid_angle_sr = solid_angle.value();
        r.pixels = pixels;
        r.lower_bound = lower_bound;
        return r;
    }
};

void check_probe(const Probe& p, const char* what) {
    const std::size_t n = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
    if (p.width_px <= 0 || p.height_px <= 0 || p.rgb_cd_m2.size() != 3 * n || p.validity.size() != n ||
        !(p.fisheye.radius_px > 0.0)) {
        throw std::invalid_argument(std::string(what) + ": the probe is empty, inconsistent or has no fisheye radius");
    }
}

// Calls fn(i, j, unit_vector, solid_angle, rgb pointer, validity) for every probe pixel inside the
// circle, on two row bands, and combines the bands' compensated sums.
template <class Fn>
Accum for_each_pixel(const Probe& p, const Calibration& cal, Fn&& fn) {
    Accum bands[2];
    auto run = [&](int row_begin, int row_end, Accum& acc) {
        for (int j = row_begin; j < row_end; ++j) {
            for (int i = 0; i < p.width_px; ++i) {
                const std::size_t o =
                    static_cast<std::size_t>(j) * static_cast<std::size_t>(p.width_px) + static_cast<std::size_t>(i);
                const auto v = static_cast<Validity>(p.validity[o]);
                if (v == Validity::outside_image) {
                    continue;
                }
                const double dx = i + 0.5 - p.fisheye.center_x_px;
                const double dy = j + 0.5 - p.fisheye.center_y_px;
                const double rho = std::hypot(dx, dy) / p.fisheye.radius_px;
                if (rho > 1.0) {
                    continue;
                }
                const auto dir = probe_pixel_direction(p, i, j);
                fn(acc, *dir, probe_pixel_solid_angle_sr(p, cal, rho), &p.rgb_cd_m2[3 * o], v);
            }
        }
    };
    parallel_row_bands(p.height_px, 2, [&](int row_begin, int row_end, int band) { run(row_begin, row_end, bands[band]); });
    bands[0].add(bands[1]);
    return bands[0];
}

void add_weighted(Accum& acc, const float* rgb, const Rgb& lw, double weight_sr, double solid_angle, Validity v) {
    double lum = 0.0;
    for (std::size_t c = 0; c < 3; ++c) {
        acc.rgb[c].add(static_cast<double>(rgb[c]) * weight_sr);
        lum += lw[c] * static_cast<double>(rgb[c]);
    }
    acc.luminance.add(lum * weight_sr);
    acc.solid_angle.add(solid_angle);
    ++acc.pixels;
    acc.lower_bound = acc.lower_bound || v == Validity::saturated_all;
}

double luminance_of(const float* rgb, const Rgb& lw) {
    return lw[0] * static_cast<double>(rgb[0]) + lw[1] * static_cast<double>(rgb[1]) +
           lw[2] * static_cast<double>(rgb[2]);
}

}  // namespace

std::optional<std::array<double, 3>> probe_point_direction(const Probe& probe, double x_px, double y_px) {
    const double dx = x_px - probe.fisheye.center_x_px;
    const double dy = y_px - probe.fisheye.center_y_px;
    const double r = std::hypot(dx, dy);
    if (!(r <= probe.fisheye.radius_px)) {
        return std::nullopt;
    }
    if (r == 0.0) {
        return std::array<double, 3>{0.0, 0.0, 1.0};
    }
    // Equidistant; image top is north_azimuth_deg and east is to the left (looking up): the relative
    // azimuth a has sin a = -dx/r, cos a = -dy/r, as in Calibration::direction_of_pixel.
    const double theta = std::numbers::pi / 2.0 * r / probe.fisheye.radius_px;
    const double sin_a = -dx / r;
    const double cos_a = -dy / r;
    const double n = probe.fisheye.north_azimuth_deg * std::numbers::pi / 180.0;
    const double sin_az = sin_a * std::cos(n) + cos_a * std::sin(n);
    const double cos_az = cos_a * std::cos(n) - sin_a * std::sin(n);
    const double st = std::sin(theta);
    return std::array<double, 3>{st * sin_az, st * cos_az, std::cos(theta)};
}

std::optional<std::array<double, 3>> probe_pixel_direction(const Probe& probe, int i, int j) {
    return probe_point_direction(probe, i + 0.5, j + 0.5);
}

double probe_pixel_solid_angle_sr(const Probe& probe, const Calibration& calibration, double rho) {
    const double scale = calibration.fisheye.radius_px / probe.fisheye.radius_px;
    return calibration.pixel_solid_angle_sr(rho) * scale * scale;
}

ProbeIntegral global_horizontal_illuminance(const Probe& probe, const Calibration& calibration) {
    check_probe(probe, "global_horizontal_illuminance");
    const Rgb lw = probe.luminance_weights;
    return for_each_pixel(probe, calibration,
                          [&](Accum& acc, const std::array<double, 3>& dir, double omega, const float* rgb,
                              Validity v) { add_weighted(acc, rgb, lw, dir[2] * omega, omega, v); })
        .result();
}

ProbeIntegral integrate_cone(const Probe& probe, const Calibration& calibration, const SkyDirection& centre,
                             double half_angle_deg) {
    check_probe(probe, "integrate_cone");
    if (!(half_angle_deg > 0.0) || half_angle_deg > 180.0) {
        throw std::invalid_argument("integrate_cone: half_angle_deg must be in (0, 180], got " +
                                    std::to_string(half_angle_deg));
    }
    const auto c = to_unit_vector(centre);
    const double cos_limit = std::cos(half_angle_deg * std::numbers::pi / 180.0);
    const Rgb lw = probe.luminance_weights;
    return for_each_pixel(
               probe, calibration,
               [&](Accum& acc, const std::array<double, 3>& dir, double omega, const float* rgb, Validity v) {
                   if (dir[0] * c[0] + dir[1] * c[1] + dir[2] * c[2] >= cos_limit) {
                       add_weighted(acc, rgb, lw, omega, omega, v);
                   }
               })
        .result();
}

ProbeIntegral sun_energy(const Probe& probe, const Calibration& calibration, const SkyDirection& sun,
                         double circumsolar_deg) {
    return integrate_cone(probe, calibration, sun, kSunDiscRadiusDeg + circumsolar_deg);
}

DirectionalLight directional_sun(const Probe& probe, const Calibration& calibration, double threshold_cd_m2) {
    check_probe(probe, "directional_sun");
    const Rgb lw = probe.luminance_weights;
    const Accum acc =
        for_each_pixel(probe, calibration,
                       [&](Accum& a, const std::array<double, 3>& dir, double omega, const float* rgb, Validity v) {
                           const double lum = luminance_of(rgb, lw);
                           if (lum > threshold_cd_m2) {
                               add_weighted(a, rgb, lw, omega, omega, v);
                               const double e = lum * omega;
                               a.vx.add(dir[0] * e);
                               a.vy.add(dir[1] * e);
                               a.vz.add(dir[2] * e);
                           }
                       });
    DirectionalLight light;
    light.energy = acc.result();
    if (light.energy.pixels > 0) {
        light.direction = from_unit_vector({acc.vx.value(), acc.vy.value(), acc.vz.value()});
    }
    return light;
}

namespace {

// ∫ from −c to s of the unnormalised limb-darkened profile (1 − u) + u·√(c² − t²) along one chord of
// the unit disc (c its half length), s clamped to the chord.
double chord_primitive(double s, double c, double u) {
    const double t = std::clamp(s, -c, c);
    const double root = std::sqrt(std::max(0.0, c * c - t * t));
    return (1.0 - u) * (t + c) + 0.5 * u * (t * root + c * c * (std::asin(t / c) + std::numbers::pi / 2.0));
}

// Sub-rows per pixel row: at least 32 across the disc's smaller diameter, so the row quadrature of the
// disc's edge (a square-root profile) errs by well under 1% of a pixel's share.
int sub_rows_per_pixel(const SolarDiscImage& d) {
    const double smaller = std::min(d.radial_semi_axis_px, d.tangential_semi_axis_px);
    return std::clamp(static_cast<int>(std::ceil(16.0 / std::max(smaller, 1e-3))), 2, 64);
}

// The disc's flux shares over a window [x0, x0+w) x [y0, y0+h), row-major into `shares` (resized);
// the disc may reach beyond the window (those shares are lost). Each sub-row crosses the ellipse along
// a chord whose limb-darkened integral is exact per pixel column. The shares are normalised by the
// whole disc's quadrature, so all pixels' shares sum to exactly 1.
void disc_shares(const SolarDiscImage& d, int x0, int y0, int w, int h, std::vector<double>& shares) {
    shares.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), 0.0);
    const double rx = d.radial_x, ry = d.radial_y;
    const double tx = -ry, ty = rx;
    const double ar = d.radial_semi_axis_px, at = d.tangential_semi_axis_px;
    // Along a row, the ellipse's normalised coordinates are α + β·(x − centre_x).
    const double bx = rx / ar, by = tx / at;
    const double a_coef = bx * bx + by * by;
    const double sqrt_a = std::sqrt(a_coef);
    const double half_height = std::hypot(ar * ry, at * ty);
    const int n = sub_rows_per_pixel(d);
    const double u = d.limb_darkening_u;
    const int row_first = static_cast<int>(std::floor(d.centre_y_px - half_height));
    const int row_last = static_cast<int>(std::floor(d.centre_y_px + half_height));
    double total = 0.0;
    for (int j = row_first; j <= row_last; ++j) {
        const bool row_in_window = j >= y0 && j < y0 + h;
        for (int k = 0; k < n; ++k) {
            const double dy = j + (k + 0.5) / n - d.centre_y_px;
            const double ax = dy * ry / ar, ay = dy * ty / at;
            const double b_coef = ax * bx + ay * by;
            const double c2 = 1.0 - (ax * ax + ay * ay - b_coef * b_coef / a_coef);
            if (!(c2 > 0.0)) continue;
            const double c = std::sqrt(c2);
            total += (1.0 - u) * 2.0 * c + u * std::numbers::pi / 2.0 * c2;
            if (!row_in_window) continue;
            // s(x) = √A·(x − x_mid): the chord spans s in [−c, c].
            const double x_mid = d.centre_x_px - b_coef / a_coef;
            const int col_first = std::max(x0, static_cast<int>(std::floor(x_mid - c / sqrt_a)));
            const int col_last = std::min(x0 + w - 1, static_cast<int>(std::floor(x_mid + c / sqrt_a)));
            double left = chord_primitive(sqrt_a * (col_first - x_mid), c, u);
            double* row = &shares[static_cast<std::size_t>(j - y0) * static_cast<std::size_t>(w)];
            for (int i = col_first; i <= col_last; ++i) {
                const double right = chord_primitive(sqrt_a * (i + 1 - x_mid), c, u);
                row[i - x0] += right - left;
                left = right;
            }
        }
    }
    if (total > 0.0) {
        for (double& v : shares) v /= total;
    }
}

// The fit's window: the brightest site's neighbourhood, the disc's values above the border's
// background per colour.
struct DiscWindow {
    int x0 = 0, y0 = 0, w = 0, h = 0;
    std::vector<double> excess;        // value − background of its colour
    std::vector<std::uint8_t> colour;  // CfaColor index
    std::array<double, 3> background{};
    double excess_sum_squares = 0.0;
};

// The flux per colour that best explains the window for a disc at d's position (least squares, linear
// in the fluxes), and how much of the excess's sum of squares it explains.
struct DiscFit {
    std::array<double, 3> flux{};
    double explained = -1.0;
};

DiscFit fit_at(const DiscWindow& win, const SolarDiscImage& d, std::vector<double>& shares) {
    disc_shares(d, win.x0, win.y0, win.w, win.h, shares);
    std::array<double, 3> num{}, den{};
    for (std::size_t i = 0; i < shares.size(); ++i) {
        const double f = shares[i];
        if (f == 0.0 || win.colour[i] > 2) continue;
        num[win.colour[i]] += win.excess[i] * f;
        den[win.colour[i]] += f * f;
    }
    DiscFit fit;
    fit.explained = 0.0;
    for (std::size_t c = 0; c < 3; ++c) {
        if (den[c] > 0.0) {
            fit.flux[c] = std::max(0.0, num[c] / den[c]);
            fit.explained += num[c] * num[c] / den[c];
        }
    }
    return fit;
}

// Chebyshev distance of window site o from the window's centre.
int ring_of(const DiscWindow& win, std::size_t o) {
    const int half = win.w / 2;
    const int i = static_cast<int>(o % static_cast<std::size_t>(win.w)) - half;
    const int j = static_cast<int>(o / static_cast<std::size_t>(win.w)) - half;
    return std::max(std::abs(i), std::abs(j));
}

// A disc smaller than about two pixels across lands on one to four sites of two or three colours: its
// position and its three colours' fluxes are not all determined by them (fits of very different colours
// explain the window equally well). Its colour is taken instead from the circumsolar aureole around it
// (forward scattering, the sun's own colour): the five rings between the core and the border, above
// the border's level. On the simulator's 600x400 day its red/green still jitters between about 0.75
// and 1.0 from probe to probe (the true disc's is ~0.87 at high sun): the main limit of this estimate. With the colour
// known the flux needs no position: every site's share of the disc sums to one, so the flux in a reference colour is
// the core's excess, each site's divided by its colour's relative strength. Without a measurable aureole (excess not
// positive in every colour) the colours are taken as equal: each colour's flux is then the core's whole excess, a
// coverage-weighted mean of them.
std::optional<DiscPeakEstimate> unresolved_disc_peak(const DiscWindow& win, const SolarDiscImage& shape, int core_half,
                                                     double recorded) {
    // The aureole falls off about as 1/γ² and the rings' sites of each colour lie at different distances
    // from the disc (on a ring of even Chebyshev radius the centre's colour sits at the corners): each
    // colour's amplitude is fitted to that profile around the core's centroid, not averaged.
    double weight = 0.0, cx = 0.0, cy = 0.0;
    const auto w = static_cast<std::size_t>(win.w);
    for (std::size_t o = 0; o < win.excess.size(); ++o) {
        if (ring_of(win, o) > core_half) continue;
        const double e = std::max(0.0, win.excess[o]);
        weight += e;
        cx += e * static_cast<double>(o % w);
        cy += e * static_cast<double>(o / w);
    }
    if (!(weight > 0.0)) return std::nullopt;
    cx /= weight;
    cy /= weight;
    // Per colour, excess = amplitude·profile + offset by least squares (the sky's own level and the
    // border's share of the aureole are the offset).
    struct Line {
        double n = 0, g = 0, gg = 0, e = 0, ge = 0;
    };
    std::array<Line, 3> line{};
    for (std::size_t o = 0; o < win.excess.size(); ++o) {
        const int ring = ring_of(win, o);
        if (ring <= core_half || ring > core_half + 5) continue;
        const double r2 = std::pow(static_cast<double>(o % w) - cx, 2) + std::pow(static_cast<double>(o / w) - cy, 2);
        const double profile = 1.0 / std::max(r2, 0.25);
        Line& l = line[win.colour[o]];
        l.n += 1.0;
        l.g += profile;
        l.gg += profile * profile;
        l.e += win.excess[o];
        l.ge += profile * win.excess[o];
    }
    std::array<double, 3> relative{1.0, 1.0, 1.0};  // each colour's strength relative to the strongest
    bool aureole = true;
    for (std::size_t c = 0; c < 3; ++c) {
        const Line& l = line[c];
        const double det = l.n * l.gg - l.g * l.g;
        relative[c] = det > 0.0 ? (l.n * l.ge - l.g * l.e) / det : 0.0;
        aureole = aureole && relative[c] > 0.0;
    }
    if (aureole) {
        const double strongest = std::max({relative[0], relative[1], relative[2]});
        for (double& r : relative) r /= strongest;
    } else {
        relative = {1.0, 1.0, 1.0};
    }
    double strongest_flux = 0.0;
    for (std::size_t o = 0; o < win.excess.size(); ++o) {
        if (ring_of(win, o) <= core_half) strongest_flux += win.excess[o] / relative[win.colour[o]];
    }
    if (!(strongest_flux > 0.0)) return std::nullopt;
    DiscPeakEstimate e;
    e.recorded_peak = recorded;
    e.background = win.background;
    e.disc = shape;
    e.largest_pixel_share = solar_disc_largest_pixel_share(shape);
    e.aureole_colour = aureole;
    for (std::size_t c = 0; c < 3; ++c) {
        e.flux[c] = strongest_flux * relative[c];
        e.centred_peak = std::max(e.centred_peak, e.flux[c] * e.largest_pixel_share + e.background[c]);
    }
    if (!std::isfinite(e.centred_peak)) return std::nullopt;
    return e;
}

}  // namespace

SolarDiscImage solar_disc_image(const Calibration& cal, double centre_x_px, double centre_y_px,
                                double limb_darkening_u) {
    SolarDiscImage d;
    d.centre_x_px = centre_x_px;
    d.centre_y_px = centre_y_px;
    d.limb_darkening_u = limb_darkening_u;
    const double dx = centre_x_px - cal.fisheye.center_x_px, dy = centre_y_px - cal.fisheye.center_y_px;
    const double r = std::hypot(dx, dy);
    if (r > 0.0) {
        d.radial_x = dx / r;
        d.radial_y = dy / r;
    }
    const double px_per_rad = cal.fisheye.radius_px / (std::numbers::pi / 2.0);
    const double theta = std::min(r / px_per_rad, std::numbers::pi / 2.0);
    d.radial_semi_axis_px = kSunDiscRadiusDeg * std::numbers::pi / 180.0 * px_per_rad;
    d.tangential_semi_axis_px = d.radial_semi_axis_px * (theta > 1e-6 ? theta / std::sin(theta) : 1.0);
    return d;
}

double solar_disc_pixel_share(const SolarDiscImage& disc, int x_px, int y_px) {
    std::vector<double> share;
    disc_shares(disc, x_px, y_px, 1, 1, share);
    return share[0];
}

double solar_disc_largest_pixel_share(const SolarDiscImage& disc) {
    SolarDiscImage centred = disc;
    centred.centre_x_px = std::floor(disc.centre_x_px) + 0.5;
    centred.centre_y_px = std::floor(disc.centre_y_px) + 0.5;
    return solar_disc_pixel_share(centred, static_cast<int>(std::floor(disc.centre_x_px)),
                                  static_cast<int>(std::floor(disc.centre_y_px)));
}

std::optional<DiscPeakEstimate> estimate_disc_peak(const MergedMosaic& m, const Calibration& cal, int x_px, int y_px) {
    if (x_px < 0 || y_px < 0 || x_px >= m.width_px || y_px >= m.height_px ||
        m.value.size() != static_cast<std::size_t>(m.width_px) * static_cast<std::size_t>(m.height_px) ||
        m.validity.size() != m.value.size()) {
        throw std::invalid_argument("estimate_disc_peak: the site is outside the mosaic or the mosaic is inconsistent");
    }
    const SolarDiscImage shape = solar_disc_image(cal, x_px + 0.5, y_px + 0.5);
    const double major = std::max(shape.radial_semi_axis_px, shape.tangential_semi_axis_px);
    const double minor = std::min(shape.radial_semi_axis_px, shape.tangential_semi_axis_px);
    const bool resolved = minor >= kResolvedDiscSemiAxisPx;
    // The disc's centre lies within about a semi-axis of its brightest site: the core (Chebyshev distance
    // up to core_half) holds the disc wherever it is. A resolved disc's window reaches a disc diameter
    // and a half beyond its brightest site and its border holds only the sky; an unresolved one's keeps
    // five rings of aureole between the core and the border.
    const int core_half = std::max(1, static_cast<int>(std::ceil(major + 0.2)));
    const int half = resolved ? static_cast<int>(std::ceil(2.0 * major + 1.5)) : core_half + 6;
    DiscWindow win;
    win.x0 = x_px - half;
    win.y0 = y_px - half;
    win.w = win.h = 2 * half + 1;
    if (win.x0 < 0 || win.y0 < 0 || win.x0 + win.w > m.width_px || win.y0 + win.h > m.height_px) {
        return std::nullopt;
    }
    const std::size_t n = static_cast<std::size_t>(win.w) * static_cast<std::size_t>(win.h);
    std::vector<double> value(n);
    win.colour.resize(n);
    std::array<double, 3> border_sum{};
    std::array<int, 3> border_count{};
    double recorded = 0.0;
    for (int j = 0; j < win.h; ++j) {
        for (int i = 0; i < win.w; ++i) {
            const int x = win.x0 + i, y = win.y0 + j;
            const std::size_t o =
                static_cast<std::size_t>(j) * static_cast<std::size_t>(win.w) + static_cast<std::size_t>(i);
            const Validity v = m.validity_at(x, y);
            const double val = m.value_at(x, y);
            if (v == Validity::saturated_all || v == Validity::outside_image || !std::isfinite(val)) {
                return std::nullopt;
            }
            value[o] = val;
            recorded = std::max(recorded, val);
            const auto c = static_cast<std::uint8_t>(m.cfa.color(x, y));
            win.colour[o] = c;
            if (i == 0 || j == 0 || i == win.w - 1 || j == win.h - 1) {
                border_sum[c] += val;
                ++border_count[c];
            }
        }
    }
    for (std::size_t c = 0; c < 3; ++c) {
        win.background[c] = border_count[c] > 0 ? border_sum[c] / border_count[c] : 0.0;
    }
    win.excess.resize(n);
    double weight = 0.0, cx = 0.0, cy = 0.0;
    for (std::size_t o = 0; o < n; ++o) {
        win.excess[o] = value[o] - win.background[win.colour[o]];
        win.excess_sum_squares += win.excess[o] * win.excess[o];
        const double e = std::max(0.0, win.excess[o]);
        weight += e;
        cx += e * (win.x0 + static_cast<double>(o % static_cast<std::size_t>(win.w)) + 0.5);
        cy += e * (win.y0 + static_cast<double>(o / static_cast<std::size_t>(win.w)) + 0.5);
    }
    if (!(weight > 0.0)) return std::nullopt;
    if (!resolved) return unresolved_disc_peak(win, shape, core_half, recorded);

    // Position: a 5x5 grid a quarter pixel apart around the excess's centroid (which a disc smaller than
    // a pixel pulls toward pixel centres), then a pattern search down to 1/64 px.
    std::vector<double> shares;
    SolarDiscImage best = shape;
    DiscFit best_fit;
    auto try_at = [&](double x, double y) {
        SolarDiscImage d = shape;
        d.centre_x_px = x;
        d.centre_y_px = y;
        const DiscFit fit = fit_at(win, d, shares);
        if (fit.explained > best_fit.explained) {
            best_fit = fit;
            best = d;
            return true;
        }
        return false;
    };
    const double start_x = cx / weight, start_y = cy / weight;
    for (int gy = -2; gy <= 2; ++gy) {
        for (int gx = -2; gx <= 2; ++gx) try_at(start_x + 0.25 * gx, start_y + 0.25 * gy);
    }
    // Each move strictly improves the fit; the cap only bounds a flat landscape (no disc in the window).
    int moves_left = 64;
    for (double step = 0.125; step >= 1.0 / 64.0 && moves_left > 0; --moves_left) {
        const double bx = best.centre_x_px, by = best.centre_y_px;
        bool moved = false;
        for (int gy = -1; gy <= 1; ++gy) {
            for (int gx = -1; gx <= 1; ++gx) {
                if (gx != 0 || gy != 0) moved = try_at(bx + step * gx, by + step * gy) || moved;
            }
        }
        if (!moved) step /= 2.0;
    }

    DiscPeakEstimate e;
    e.position_fitted = true;
    e.recorded_peak = recorded;
    e.flux = best_fit.flux;
    e.background = win.background;
    e.disc = best;
    e.largest_pixel_share = solar_disc_largest_pixel_share(best);
    e.residual_fraction =
        win.excess_sum_squares > 0.0 ? std::max(0.0, 1.0 - best_fit.explained / win.excess_sum_squares) : 0.0;
    for (std::size_t c = 0; c < 3; ++c) {
        e.centred_peak = std::max(e.centred_peak, e.flux[c] * e.largest_pixel_share + e.background[c]);
    }
    if (!std::isfinite(e.centred_peak)) return std::nullopt;
    return e;
}

SkyRadianceSummary summarize_for_planning(const MergedMosaic& m, const Calibration& cal, UtcTime captured_at) {
    if (m.value.size() != static_cast<std::size_t>(m.width_px) * static_cast<std::size_t>(m.height_px) ||
        m.validity.size() != m.value.size() || m.f_numbers.empty()) {
        throw std::invalid_argument("summarize_for_planning: the mosaic is empty or inconsistent");
    }
    const bool horizon = !cal.horizon_min_elevation_deg.empty();
    // 4096 bins from the float's exponent and top 4 mantissa bits: monotonic in the value.
    std::vector<std::uint64_t> low_hist(4096, 0);
    std::vector<std::uint64_t> high_hist(4096, 0);
    auto bin_of = [](double v) -> std::size_t {
        if (!(v > 0.0)) {
            return 0;
        }
        const float f = static_cast<float>(std::min(v, 3.0e38));
        return static_cast<std::size_t>(std::bit_cast<std::uint32_t>(f) >> 19);
    };
    auto value_of_bin = [](std::size_t bin) -> double {
        if (bin == 0) {
            return 0.0;
        }
        return std::bit_cast<float>(static_cast<std::uint32_t>((bin << 19) | (1u << 18)));
    };
    SkyRadianceSummary s;
    s.captured_at = captured_at;
    std::uint64_t count = 0;
    int brightest_x = -1, brightest_y = -1;
    double brightest_vignetting = 1.0;
    for (int y = 0; y < m.height_px; y += 2) {
        for (int x = 0; x < m.width_px; x += 2) {
            // The horizon test per 2x2 block: one direction for four samples.
            if (horizon) {
                const auto d = cal.direction_of_pixel(x + 0.5, y + 0.5);
                if (!d || !cal.is_sky(*d)) {
                    continue;
                }
            }
            for (int k = 0; k < 4; ++k) {
                const int xx = x + (k & 1);
                const int yy = y + (k >> 1);
                const Validity v = m.validity_at(xx, yy);
                if (v == Validity::outside_image) {
                    continue;
                }
                const double rho = std::hypot(xx + 0.5 - cal.fisheye.center_x_px, yy + 0.5 - cal.fisheye.center_y_px) /
                                   cal.fisheye.radius_px;
                double v_min = std::numeric_limits<double>::infinity();
                double v_max = 0.0;
                for (const double f : m.f_numbers) {
                    const double vig = cal.vignetting_at(f, std::min(rho, 1.0));
                    v_min = std::min(v_min, vig);
                    v_max = std::max(v_max, vig);
                }
                const double value = m.value_at(xx, yy);
                ++low_hist[bin_of(value * v_min)];
                ++high_hist[bin_of(value * v_max)];
                ++count;
                if (value * v_max > s.brightest_site_dn_per_exposure) {
                    s.brightest_site_dn_per_exposure = value * v_max;
                    brightest_x = xx;
                    brightest_y = yy;
                    brightest_vignetting = v_max;
                }
                if (v == Validity::saturated_all) {
                    s.peak_is_lower_bound = true;
                }
            }
        }
    }
    if (count == 0) {
        return s;  // no sky: an invalid summary, the strategy falls back to metering
    }
    s.peak_dn_per_exposure = s.brightest_site_dn_per_exposure;
    // A sky with no site above zero (a noise-free night) has no brightest site to fit a disc around.
    const auto disc = brightest_x >= 0 ? estimate_disc_peak(m, cal, brightest_x, brightest_y) : std::nullopt;
    if (disc) {
        // Only ever raised: the brightest site as recorded is a floor the next probe's can reach.
        s.peak_dn_per_exposure = std::max(s.peak_dn_per_exposure, disc->centred_peak * brightest_vignetting);
        spdlog::debug(
            "event=planning_peak recorded={:.4g} centred={:.4g} flux_rgb={:.4g},{:.4g},{:.4g} share={:.4f} "
            "centre_px={:.3f},{:.3f} residual={:.4f}",
            disc->recorded_peak, disc->centred_peak, disc->flux[0], disc->flux[1], disc->flux[2],
            disc->largest_pixel_share, disc->disc.centre_x_px, disc->disc.centre_y_px, disc->residual_fraction);
    }
    auto percentile = [&](const std::vector<std::uint64_t>& hist, double q) {
        const auto target = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count)));
        std::uint64_t cumulative = 0;
        for (std::size_t b = 0; b < hist.size(); ++b) {
            cumulative += hist[b];
            if (cumulative >= std::max<std::uint64_t>(target, 1)) {
                return value_of_bin(b);
            }
        }
        return value_of_bin(hist.size() - 1);
    };
    s.low_dn_per_exposure = percentile(low_hist, kPlanningLowPercentile);
    s.high_dn_per_exposure = percentile(high_hist, kPlanningHighPercentile);
    return s;
}

}  // namespace skyprobe
