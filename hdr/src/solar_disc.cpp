#include "skyprobe/hdr/solar_disc.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

namespace skyprobe {

namespace {

// Below this smaller semi-axis (a disc under two pixels across) the fit cannot tell the disc's colour
// from its position (estimate_disc_peak).
constexpr double kResolvedDiscSemiAxisPx = 1.0;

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

// A colour's aureole amplitude counts as measured when its standard error, from the fit's own
// residuals, is under this share of it. A clear sky's aureole is fitted to a few percent; behind a
// cloud the rings hold the cloud's own structure, read through a short frame's noise, and the
// amplitudes' errors are as large as they are: a red strength of 0.05 so fitted turns the disc's red
// site into a disc five times too bright.
constexpr double kAureoleAmplitudeMaxRelativeError = 0.25;

// Per colour, the least-squares line excess = amplitude·profile + offset over the aureole's sites.
struct AureoleLine {
    double n = 0, g = 0, gg = 0, e = 0, ge = 0, ee = 0;
    void add(double profile, double excess) {
        n += 1.0;
        g += profile;
        gg += profile * profile;
        e += excess;
        ge += profile * excess;
        ee += excess * excess;
    }
    // The amplitude when it is positive and clear of its standard error (kAureoleAmplitudeMaxRelativeError).
    std::optional<double> measured_amplitude() const {
        const double det = n * gg - g * g;
        if (!(det > 0.0) || n <= 2.0) return std::nullopt;
        const double amplitude = (n * ge - g * e) / det;
        const double offset = (e - amplitude * g) / n;
        const double residual = std::max(0.0, ee - amplitude * ge - offset * e);
        const double standard_error = std::sqrt(residual / (n - 2.0) * n / det);
        if (!(amplitude > 0.0) || !(standard_error < kAureoleAmplitudeMaxRelativeError * amplitude)) {
            return std::nullopt;
        }
        return amplitude;
    }
};

// Each colour's strength relative to the strongest of `level` (all positive), or empty.
std::optional<std::array<double, 3>> relative_colour(const std::array<double, 3>& level) {
    const double strongest = std::max({level[0], level[1], level[2]});
    std::array<double, 3> relative{};
    for (std::size_t c = 0; c < 3; ++c) {
        if (!(level[c] > 0.0)) return std::nullopt;
        relative[c] = level[c] / strongest;
    }
    return relative;
}

// A disc smaller than about two pixels across lands on one to four sites of two or three colours: its
// position and its three colours' fluxes are not all determined by them (fits of very different colours
// explain the window equally well). Its colour is taken instead from the circumsolar aureole around it
// (forward scattering, the sun's own colour): the five rings between the core and the border, above
// the border's level. On the simulator's 600x400 day its red/green still jitters between about 0.75
// and 1.0 from probe to probe (the true disc's is ~0.87 at high sun): the main limit of this estimate.
// With the colour known the flux needs no position: every site's share of the disc sums to one, so the
// flux in a reference colour is the core's excess, each site's divided by its colour's relative
// strength. Without a measured aureole in every colour (AureoleLine::measured_amplitude) the colour is
// the border's: what surrounds a disc whose aureole cannot be measured is mostly its light scattered by
// the cloud or haze before it, of the sun's own colour. Where the border is dark in a colour as well,
// the colours are taken as equal: each colour's flux is then the core's whole excess, a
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
    std::array<AureoleLine, 3> line{};
    for (std::size_t o = 0; o < win.excess.size(); ++o) {
        const int ring = ring_of(win, o);
        if (ring <= core_half || ring > core_half + 5) continue;
        const double r2 = std::pow(static_cast<double>(o % w) - cx, 2) + std::pow(static_cast<double>(o / w) - cy, 2);
        line[win.colour[o]].add(1.0 / std::max(r2, 0.25), win.excess[o]);
    }
    std::array<double, 3> amplitude{};
    bool aureole = true;
    for (std::size_t c = 0; c < 3; ++c) {
        const auto a = line[c].measured_amplitude();
        aureole = aureole && a.has_value();
        amplitude[c] = a.value_or(0.0);
    }
    // Each colour's strength relative to the strongest.
    std::optional<std::array<double, 3>> colour = aureole ? relative_colour(amplitude) : std::nullopt;
    if (!colour) colour = relative_colour(win.background);
    const std::array<double, 3> relative = colour.value_or(std::array<double, 3>{1.0, 1.0, 1.0});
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
    // The border's level per colour. The outermost ring of an odd window lies on one row parity and one
    // column parity and misses one of the Bayer tile's four sites: a colour it misses (red or blue) is
    // taken from the ring inside it, so its sky is never counted as disc.
    std::array<std::array<double, 3>, 2> border_sum{};
    std::array<std::array<int, 3>, 2> border_count{};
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
            const int from_edge = std::min({i, j, win.w - 1 - i, win.h - 1 - j});
            if (from_edge <= 1) {
                border_sum[static_cast<std::size_t>(from_edge)][c] += val;
                ++border_count[static_cast<std::size_t>(from_edge)][c];
            }
        }
    }
    for (std::size_t c = 0; c < 3; ++c) {
        const std::size_t ring = border_count[0][c] > 0 ? 0 : 1;
        win.background[c] = border_count[ring][c] > 0 ? border_sum[ring][c] / border_count[ring][c] : 0.0;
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

}  // namespace skyprobe
