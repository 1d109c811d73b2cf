#include "skyprobe/capture/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/base/json_reader.hpp"

namespace skyprobe {

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kRadPerDeg = std::numbers::pi / 180.0;

double wrap_azimuth_deg(double azimuth_deg) {
    double a = std::fmod(azimuth_deg, 360.0);
    if (a < 0.0) {
        a += 360.0;
    }
    // fmod of a tiny negative number can round back up to exactly 360.
    return a >= 360.0 ? 0.0 : a;
}

bool all_finite(const Matrix3& m) {
    return std::all_of(m.begin(), m.end(), [](double v) { return std::isfinite(v); });
}

double determinant(const Matrix3& m) {
    return m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6]);
}

}  // namespace

Rgb multiply(const Matrix3& m, const Rgb& v) {
    return {m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2]};
}

Matrix3 multiply(const Matrix3& a, const Matrix3& b) {
    Matrix3 out{};
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (int k = 0; k < 3; ++k) {
                sum += a[static_cast<std::size_t>(r * 3 + k)] * b[static_cast<std::size_t>(k * 3 + c)];
            }
            out[static_cast<std::size_t>(r * 3 + c)] = sum;
        }
    }
    return out;
}

Matrix3 invert(const Matrix3& m) {
    const double det = determinant(m);
    double scale = 0.0;
    for (const double v : m) {
        scale = std::max(scale, std::abs(v));
    }
    // Relative test: a matrix of ~1000s (the ND correction) is not "nearly singular" because its
    // determinant is large, and a matrix of 1e-6s is not singular because its determinant is tiny.
    if (!all_finite(m) || scale == 0.0 || !std::isfinite(det) || std::abs(det) <= 1e-12 * scale * scale * scale) {
        throw std::domain_error("matrix is singular or not finite; cannot invert");
    }
    const double inv = 1.0 / det;
    return {(m[4] * m[8] - m[5] * m[7]) * inv, (m[2] * m[7] - m[1] * m[8]) * inv, (m[1] * m[5] - m[2] * m[4]) * inv,
            (m[5] * m[6] - m[3] * m[8]) * inv, (m[0] * m[8] - m[2] * m[6]) * inv, (m[2] * m[3] - m[0] * m[5]) * inv,
            (m[3] * m[7] - m[4] * m[6]) * inv, (m[1] * m[6] - m[0] * m[7]) * inv, (m[0] * m[4] - m[1] * m[3]) * inv};
}

std::array<double, 3> to_unit_vector(const SkyDirection& d) {
    const double az = d.azimuth_deg * kRadPerDeg;
    const double el = d.elevation_deg * kRadPerDeg;
    return {std::cos(el) * std::sin(az), std::cos(el) * std::cos(az), std::sin(el)};
}

SkyDirection from_unit_vector(const std::array<double, 3>& v) {
    const double horizontal = std::hypot(v[0], v[1]);
    if (!(horizontal > 0.0 || std::abs(v[2]) > 0.0) || !std::isfinite(horizontal) || !std::isfinite(v[2])) {
        throw std::domain_error("cannot take the direction of a zero or non-finite vector");
    }
    SkyDirection d;
    d.elevation_deg = std::atan2(v[2], horizontal) * kDegPerRad;
    // At the zenith the azimuth is undefined; atan2(0, 0) = 0 picks north.
    d.azimuth_deg = wrap_azimuth_deg(std::atan2(v[0], v[1]) * kDegPerRad);
    return d;
}

double angular_distance_deg(const SkyDirection& a, const SkyDirection& b) {
    const auto u = to_unit_vector(a);
    const auto v = to_unit_vector(b);
    // atan2(|u x v|, u . v) stays accurate for tiny angles (the sun disc) where acos does not.
    const double cx = u[1] * v[2] - u[2] * v[1];
    const double cy = u[2] * v[0] - u[0] * v[2];
    const double cz = u[0] * v[1] - u[1] * v[0];
    const double dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), dot) * kDegPerRad;
}

double VignettingPolynomial::evaluate(double rho) const {
    double value = 0.0;
    for (auto it = coefficients.rbegin(); it != coefficients.rend(); ++it) {
        value = value * rho + *it;
    }
    return value;
}

double NoiseModel::variance_dn2(double signal_dn) const {
    // Below black the signal carries no shot noise; only the read noise remains.
    return std::max(signal_dn, 0.0) / gain_electrons_per_dn + read_noise_dn * read_noise_dn;
}

NoiseModel NoiseModel::at_iso(int iso) const {
    IsoNoise nearest{reference_iso, gain_electrons_per_dn, read_noise_dn};
    auto stops_from = [iso](int other) { return std::abs(std::log2(static_cast<double>(other) / iso)); };
    for (const auto& m : per_iso) {
        if (stops_from(m.iso) < stops_from(nearest.iso)) nearest = m;
    }
    NoiseModel out;
    out.reference_iso = iso;
    out.gain_electrons_per_dn = nearest.gain_electrons_per_dn * nearest.iso / static_cast<double>(iso);
    out.read_noise_dn = nearest.read_noise_dn;
    return out;
}

double Calibration::vignetting_at(double f_number, double rho) const {
    if (vignetting.empty()) {
        throw std::invalid_argument("calibration '" + id + "' has no vignetting polynomial");
    }
    if (!(f_number > 0.0) || !std::isfinite(f_number)) {
        throw std::invalid_argument("vignetting: f-number must be positive, got " + std::to_string(f_number));
    }
    const VignettingPolynomial* below = nullptr;
    const VignettingPolynomial* above = nullptr;
    for (const auto& p : vignetting) {
        if (std::abs(p.f_number - f_number) <= 1e-6 * f_number) {
            return p.evaluate(rho);
        }
        if (p.f_number < f_number && (below == nullptr || p.f_number > below->f_number)) {
            below = &p;
        }
        if (p.f_number > f_number && (above == nullptr || p.f_number < above->f_number)) {
            above = &p;
        }
    }
    if (below == nullptr) {
        return above->evaluate(rho);
    }
    if (above == nullptr) {
        return below->evaluate(rho);
    }
    // Apertures are a geometric scale (stops), so interpolate in log N.
    const double t = std::log(f_number / below->f_number) / std::log(above->f_number / below->f_number);
    return (1.0 - t) * below->evaluate(rho) + t * above->evaluate(rho);
}

std::optional<SkyDirection> Calibration::direction_of_pixel(double x_px, double y_px) const {
    const double dx = x_px + 0.5 - fisheye.center_x_px;
    const double dy = y_px + 0.5 - fisheye.center_y_px;
    const double r = std::hypot(dx, dy);
    // The tolerance keeps pixel_of_direction's horizon points (r == R up to rounding) inside.
    if (!(r <= fisheye.radius_px * (1.0 + 1e-12))) {
        return std::nullopt;
    }
    const double zenith_deg = std::min(90.0 * r / fisheye.radius_px, 90.0);
    // Image top is north; looking up, east is to the left: x = cx - r sin(a), y = cy - r cos(a).
    const double relative_az_deg = (r > 0.0) ? std::atan2(-dx, -dy) * kDegPerRad : 0.0;
    return SkyDirection{wrap_azimuth_deg(relative_az_deg + fisheye.north_azimuth_deg), 90.0 - zenith_deg};
}

std::optional<std::array<double, 2>> Calibration::pixel_of_direction(const SkyDirection& d) const {
    if (!(d.elevation_deg >= 0.0) || d.elevation_deg > 90.0) {
        return std::nullopt;
    }
    const double r = fisheye.radius_px * (90.0 - d.elevation_deg) / 90.0;
    const double a = (d.azimuth_deg - fisheye.north_azimuth_deg) * kRadPerDeg;
    return std::array<double, 2>{fisheye.center_x_px - r * std::sin(a), fisheye.center_y_px - r * std::cos(a)};
}

bool Calibration::is_sky(const SkyDirection& d) const {
    const auto pixel = pixel_of_direction(d);
    if (!pixel) {
        return false;
    }
    if (width_px > 0 && height_px > 0) {
        const auto [x, y] = *pixel;
        if (x < 0.0 || y < 0.0 || x >= width_px || y >= height_px) {
            return false;
        }
    }
    if (horizon_min_elevation_deg.size() == 360) {
        // Linear between whole degrees, wrapping from 359° back to 0°.
        const double az = wrap_azimuth_deg(d.azimuth_deg);
        const auto i0 = static_cast<std::size_t>(std::floor(az)) % 360;
        const std::size_t i1 = (i0 + 1) % 360;
        const double t = az - std::floor(az);
        const double min_el = (1.0 - t) * horizon_min_elevation_deg[i0] + t * horizon_min_elevation_deg[i1];
        if (d.elevation_deg < min_el) {
            return false;
        }
    }
    return true;
}

double Calibration::pixel_solid_angle_sr(double rho) const {
    if (!(rho >= 0.0) || rho > 2.0) {
        throw std::invalid_argument("pixel_solid_angle_sr: normalised radius must be in [0, 2], got " +
                                    std::to_string(rho));
    }
    if (!(fisheye.radius_px > 0.0)) {
        throw std::invalid_argument("pixel_solid_angle_sr: calibration '" + id + "' has no fisheye radius");
    }
    // Equidistant: zenith theta = (pi/2) r / R. A pixel of area dr * r dphi covers
    // sin(theta) dtheta dphi = sin(theta) (pi/2/R) dr dphi, i.e. (pi/2/R)^2 sin(theta)/theta per px^2.
    const double scale = std::numbers::pi / 2.0 / fisheye.radius_px;
    const double theta = rho * std::numbers::pi / 2.0;
    const double sinc = theta < 1e-8 ? 1.0 - theta * theta / 6.0 : std::sin(theta) / theta;
    return scale * scale * std::max(sinc, 0.0);
}

double Calibration::luminance_cd_m2(const Rgb& rgb) const {
    return luminance_weights[0] * rgb[0] + luminance_weights[1] * rgb[1] + luminance_weights[2] * rgb[2];
}

namespace {

[[noreturn]] void invalid(const std::string& key, const std::string& why) {
    throw std::invalid_argument("calibration key '" + key + "': " + why);
}

void require_finite(const std::string& key, double v) {
    if (!std::isfinite(v)) {
        invalid(key, "must be a finite number");
    }
}

void require_finite(const std::string& key, const Matrix3& m) {
    for (std::size_t i = 0; i < m.size(); ++i) {
        require_finite(key + "[" + std::to_string(i) + "]", m[i]);
    }
}

}  // namespace

void Calibration::validate() const {
    if (id.empty()) {
        invalid("id", "must not be empty");
    }
    if (width_px <= 0) {
        invalid("width_px", "must be positive, got " + std::to_string(width_px));
    }
    if (height_px <= 0) {
        invalid("height_px", "must be positive, got " + std::to_string(height_px));
    }
    require_finite("fisheye.center_x_px", fisheye.center_x_px);
    require_finite("fisheye.center_y_px", fisheye.center_y_px);
    require_finite("fisheye.north_azimuth_deg", fisheye.north_azimuth_deg);
    if (!(fisheye.radius_px > 0.0) || !std::isfinite(fisheye.radius_px)) {
        invalid("fisheye.radius_px", "must be a positive finite number");
    }
    if (vignetting.empty()) {
        invalid("vignetting", "needs at least one aperture");
    }
    std::set<double> seen_f_numbers;
    for (std::size_t i = 0; i < vignetting.size(); ++i) {
        const std::string key = "vignetting[" + std::to_string(i) + "]";
        const auto& p = vignetting[i];
        if (!(p.f_number > 0.0) || !std::isfinite(p.f_number)) {
            invalid(key + ".f_number", "must be a positive finite number");
        }
        if (!seen_f_numbers.insert(p.f_number).second) {
            invalid(key + ".f_number", "f/" + std::to_string(p.f_number) + " is listed twice");
        }
        if (p.coefficients.empty()) {
            invalid(key + ".coefficients", "must not be empty");
        }
        for (std::size_t k = 0; k < p.coefficients.size(); ++k) {
            require_finite(key + ".coefficients[" + std::to_string(k) + "]", p.coefficients[k]);
        }
        if (std::abs(p.coefficients[0] - 1.0) > 1e-6) {
            invalid(key + ".coefficients[0]", "must be 1 (V(0) = 1 by convention)");
        }
        // Transmission must stay positive inside the image circle or a pixel would divide by zero.
        for (int s = 0; s <= 100; ++s) {
            const double v = p.evaluate(s / 100.0);
            if (!(v > 0.0) || v > 1.5) {
                invalid(key + ".coefficients", "V(rho) must lie in (0, 1.5] for rho in [0, 1]; V(" +
                                                   std::to_string(s / 100.0) + ") = " + std::to_string(v));
            }
        }
    }
    require_finite("nd_filter.correction_matrix", nd_correction);
    try {
        (void)invert(nd_correction);
    } catch (const std::domain_error&) {
        invalid("nd_filter.correction_matrix", "is singular");
    }
    if (!(nd_transmission > 0.0) || nd_transmission > 1.0) {
        invalid("nd_filter.transmission", "must be in (0, 1]");
    }
    require_finite("camera_to_rgb_cd_m2", camera_to_rgb_cd_m2);
    for (std::size_t i = 0; i < 3; ++i) {
        require_finite("luminance_weights[" + std::to_string(i) + "]", luminance_weights[i]);
    }
    if (!(noise.gain_electrons_per_dn > 0.0) || !std::isfinite(noise.gain_electrons_per_dn)) {
        invalid("noise.gain_electrons_per_dn", "must be a positive finite number");
    }
    if (!(noise.read_noise_dn >= 0.0) || !std::isfinite(noise.read_noise_dn)) {
        invalid("noise.read_noise_dn", "must be a non-negative finite number");
    }
    if (noise.reference_iso <= 0) invalid("noise.reference_iso", "must be a positive ISO");
    for (std::size_t i = 0; i < noise.per_iso.size(); ++i) {
        const IsoNoise& m = noise.per_iso[i];
        const std::string key = "noise.per_iso[" + std::to_string(i) + "]";
        if (m.iso <= 0) invalid(key + ".iso", "must be a positive ISO");
        if (i > 0 && m.iso <= noise.per_iso[i - 1].iso) invalid(key + ".iso", "must be ascending without repeats");
        if (!(m.gain_electrons_per_dn > 0.0) || !std::isfinite(m.gain_electrons_per_dn)) {
            invalid(key + ".gain_electrons_per_dn", "must be a positive finite number");
        }
        if (!(m.read_noise_dn >= 0.0) || !std::isfinite(m.read_noise_dn)) {
            invalid(key + ".read_noise_dn", "must be a non-negative finite number");
        }
    }
    if (!horizon_min_elevation_deg.empty()) {
        if (horizon_min_elevation_deg.size() != 360) {
            invalid("horizon_min_elevation_deg", "must have 360 values (one per degree of azimuth), got " +
                                                     std::to_string(horizon_min_elevation_deg.size()));
        }
        for (std::size_t i = 0; i < 360; ++i) {
            const double v = horizon_min_elevation_deg[i];
            if (!(v >= -90.0 && v <= 90.0)) {
                invalid("horizon_min_elevation_deg[" + std::to_string(i) + "]", "must be in [-90, 90]");
            }
        }
    }
}

namespace {

// The first problem the strict reader found, as the calibration's error.
void throw_first(const std::vector<JsonProblem>& problems) {
    if (problems.empty()) return;
    const JsonProblem& p = problems.front();
    invalid(p.key_path.empty() ? "(root)" : p.key_path, p.message);
}

// Counts and sizes in a calibration are small non-negative integers.
void check_count(JsonObjectReader& in, const std::string& key, int value) {
    if (value < 0 || value > 1'000'000) in.problem(in.key_path(key), "must be between 0 and 1000000");
}

VignettingPolynomial vignetting_from_json(const nlohmann::json* j, const std::string& path,
                                          std::vector<JsonProblem>& problems) {
    JsonObjectReader in(j, path, problems);
    in.require({"f_number", "coefficients"});
    VignettingPolynomial p;
    in.number("f_number", p.f_number);
    in.numbers("coefficients", p.coefficients);
    in.finish();
    return p;
}

IsoNoise iso_noise_from_json(const nlohmann::json* j, const std::string& path, std::vector<JsonProblem>& problems) {
    JsonObjectReader m(j, path, problems);
    m.require({"iso", "gain_electrons_per_dn", "read_noise_dn"});
    IsoNoise n;
    m.integer("iso", n.iso);
    check_count(m, "iso", n.iso);
    m.number("gain_electrons_per_dn", n.gain_electrons_per_dn);
    m.number("read_noise_dn", n.read_noise_dn);
    m.finish();
    return n;
}

void read_fisheye(JsonObjectReader fe, Calibration& c) {
    fe.require({"projection", "center_x_px", "center_y_px", "radius_px", "north_azimuth_deg"});
    std::string projection = "equidistant";
    fe.string("projection", projection);
    if (projection != "equidistant") {
        fe.problem(fe.key_path("projection"), "'" + projection + "' is not supported (allowed: equidistant)");
    }
    fe.number("center_x_px", c.fisheye.center_x_px);
    fe.number("center_y_px", c.fisheye.center_y_px);
    fe.number("radius_px", c.fisheye.radius_px);
    fe.number("north_azimuth_deg", c.fisheye.north_azimuth_deg);
    fe.finish();
}

void read_noise(JsonObjectReader noise, Calibration& c) {
    noise.require({"gain_electrons_per_dn", "read_noise_dn"});
    noise.number("gain_electrons_per_dn", c.noise.gain_electrons_per_dn);
    noise.number("read_noise_dn", c.noise.read_noise_dn);
    noise.integer("reference_iso", c.noise.reference_iso);
    check_count(noise, "reference_iso", c.noise.reference_iso);
    const auto per_iso = noise.array("per_iso", "{iso, gain_electrons_per_dn, read_noise_dn}");
    for (std::size_t i = 0; i < per_iso.size(); ++i) {
        c.noise.per_iso.push_back(
            iso_noise_from_json(per_iso[i], "noise.per_iso[" + std::to_string(i) + "]", noise.problems()));
    }
    noise.finish();
}

}  // namespace

Calibration calibration_from_json(const nlohmann::json& j) {
    std::vector<JsonProblem> problems;
    JsonObjectReader in(&j, "", problems);
    throw_first(problems);
    in.require({"id", "width_px", "height_px", "fisheye", "vignetting", "nd_filter", "camera_to_rgb_cd_m2",
                "luminance_weights", "noise"});
    Calibration c;
    in.string("id", c.id);
    in.integer("width_px", c.width_px);
    check_count(in, "width_px", c.width_px);
    in.integer("height_px", c.height_px);
    check_count(in, "height_px", c.height_px);
    read_fisheye(in.child("fisheye"), c);
    const auto vignetting = in.array("vignetting", "{f_number, coefficients}");
    for (std::size_t i = 0; i < vignetting.size(); ++i) {
        c.vignetting.push_back(vignetting_from_json(vignetting[i], "vignetting[" + std::to_string(i) + "]", problems));
    }
    {
        JsonObjectReader nd = in.child("nd_filter");
        nd.require({"transmission", "correction_matrix"});
        nd.number("transmission", c.nd_transmission);
        nd.fixed_numbers("correction_matrix", c.nd_correction);
        nd.finish();
    }
    in.fixed_numbers("camera_to_rgb_cd_m2", c.camera_to_rgb_cd_m2);
    in.fixed_numbers("luminance_weights", c.luminance_weights);
    read_noise(in.child("noise"), c);
    in.numbers("horizon_min_elevation_deg", c.horizon_min_elevation_deg);
    in.finish();
    throw_first(problems);
    c.validate();
    return c;
}

nlohmann::json to_json(const Calibration& c) {
    nlohmann::json j;
    j["id"] = c.id;
    j["width_px"] = c.width_px;
    j["height_px"] = c.height_px;
    j["fisheye"] = {{"projection", "equidistant"},
                    {"center_x_px", c.fisheye.center_x_px},
                    {"center_y_px", c.fisheye.center_y_px},
                    {"radius_px", c.fisheye.radius_px},
                    {"north_azimuth_deg", c.fisheye.north_azimuth_deg}};
    j["vignetting"] = nlohmann::json::array();
    for (const auto& p : c.vignetting) {
        j["vignetting"].push_back({{"f_number", p.f_number}, {"coefficients", p.coefficients}});
    }
    j["nd_filter"] = {{"transmission", c.nd_transmission}, {"correction_matrix", c.nd_correction}};
    j["camera_to_rgb_cd_m2"] = c.camera_to_rgb_cd_m2;
    j["luminance_weights"] = c.luminance_weights;
    j["noise"] = {{"gain_electrons_per_dn", c.noise.gain_electrons_per_dn},
                  {"read_noise_dn", c.noise.read_noise_dn},
                  {"reference_iso", c.noise.reference_iso}};
    if (!c.noise.per_iso.empty()) {
        j["noise"]["per_iso"] = nlohmann::json::array();
        for (const auto& m : c.noise.per_iso) {
            j["noise"]["per_iso"].push_back({{"iso", m.iso},
                                             {"gain_electrons_per_dn", m.gain_electrons_per_dn},
                                             {"read_noise_dn", m.read_noise_dn}});
        }
    }
    if (!c.horizon_min_elevation_deg.empty()) {
        j["horizon_min_elevation_deg"] = c.horizon_min_elevation_deg;
    }
    return j;
}

Calibration load_calibration(const std::filesystem::path& path) {
    std::ifstream file(path, std::ios::binary);
    if (!file) {
        throw std::runtime_error("cannot open calibration file '" + path.string() + "'");
    }
    std::stringstream text;
    text << file.rdbuf();
    if (file.bad()) {
        throw std::runtime_error("cannot read calibration file '" + path.string() + "'");
    }
    nlohmann::json j;
    try {
        j = parse_json_text(text.str());
    } catch (const JsonSyntaxError& e) {
        throw std::invalid_argument("calibration file '" + path.string() + "' is not valid JSON: " + e.what());
    }
    try {
        throw_first(find_duplicate_keys(text.str()));
        return calibration_from_json(j);
    } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("calibration file '" + path.string() + "': " + e.what());
    }
}

void save_calibration(const Calibration& c, const std::filesystem::path& path) {
    c.validate();
    const std::string text = to_json(c).dump(2) + "\n";
    write_file_atomically(path, std::span(reinterpret_cast<const unsigned char*>(text.data()), text.size()));
}

}  // namespace skyprobe
