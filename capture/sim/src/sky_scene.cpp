// The procedural sky: Perez/Preetham clear sky scaled to an absolute zenith luminance, a sun disc
// attenuated with air mass (Kasten-Young, Lalonde et al. Table 1), a circumsolar aureole, a
// twilight/night fall-off, and an advected fBm cloud layer.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include <spdlog/spdlog.h>

#include "sky_model.hpp"
#include "skyprobe/capture/sun_extinction.hpp"

namespace skyprobe {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr double kSunZenithLuminance = sun_extinction::kZenithLuminanceCdM2;
constexpr double kSunRadiusDeg = 0.53 / 2.0;
constexpr std::array<double, 3> kSunAlpha = sun_extinction::kAlpha;
constexpr std::array<double, 3> kSunBeta = sun_extinction::kBeta;
// The database was taken under Los Angeles skies; we take its turbidity as the reference and
// scale the scattering coefficients beta by turbidity / kReferenceTurbidity.
constexpr double kReferenceTurbidity = 2.5;
constexpr double kLimbDarkeningU = 0.6;  // visible-band linear limb-darkening coefficient

struct PresetParameters {
    double turbidity;
    double coverage;
    double tau_min;
    double tau_max;
    double cloud_height_m;
    double feature_size_m;
};

PresetParameters preset_parameters(WeatherPreset p) {
    switch (p) {
        case WeatherPreset::clear: return {2.5, 0.0, 0.0, 0.0, 1500.0, 2000.0};
        case WeatherPreset::hazy: return {6.0, 0.0, 0.0, 0.0, 1500.0, 2000.0};
        case WeatherPreset::scattered: return {3.0, 0.30, 0.0, 30.0, 1500.0, 1800.0};
        case WeatherPreset::broken: return {3.0, 0.70, 0.0, 40.0, 1500.0, 2200.0};
        case WeatherPreset::overcast: return {4.0, 1.0, 40.0, 100.0, 800.0, 2500.0};
    }
    throw std::logic_error("unknown weather preset");
}

// Preetham et al. 1999 zenith luminance fit, kcd/m². Its tan(chi) diverges as the sun nears the
// zenith (and it overestimates measured zenith luminances there, Zotti et al. 2007), so the sun's
// zenith angle is limited to >= 30°; at T = 2.5 this caps the zenith at ~8 kcd/m².
double preetham_zenith_kcd_m2(double turbidity, double sun_zenith_rad) {
    const double theta = std::max(sun_zenith_rad, 30.0 * kDeg);
    const double chi = (4.0 / 9.0 - turbidity / 120.0) * (kPi - 2.0 * theta);
    return (4.0453 * turbidity - 4.9710) * std::tan(chi) - 0.2155 * turbidity + 2.4192;
}

// Absolute zenith luminance of the clear sky, cd/m², for the sun's apparent elevation. Above 10°
// Preetham's fit; below it, log-linear through twilight anchors (sunset ~300 cd/m², civil twilight
// end ~3 cd/m², nautical ~0.02, astronomical 1e-3 cd/m²: a night sky with some sky glow).
double zenith_luminance_cd_m2(double turbidity, double sun_elevation_deg) {
    if (sun_elevation_deg >= 10.0)
        return 1000.0 * preetham_zenith_kcd_m2(turbidity, (90.0 - sun_elevation_deg) * kDeg);
    const double at10 = std::log10(1000.0 * preetham_zenith_kcd_m2(turbidity, 80.0 * kDeg));
    struct Anchor {
        double elevation_deg;
        double log10_cd_m2;
    };
    const Anchor anchors[] = {{10.0, at10}, {0.0, 2.5}, {-4.0, 1.2}, {-6.0, 0.5}, {-12.0, -1.8}, {-18.0, -3.0}};
    for (std::size_t i = 0; i + 1 < std::size(anchors); ++i) {
        const Anchor& hi = anchors[i];
        const Anchor& lo = anchors[i + 1];
        if (sun_elevation_deg >= lo.elevation_deg) {
            const double f = (sun_elevation_deg - lo.elevation_deg) / (hi.elevation_deg - lo.elevation_deg);
            return std::pow(10.0, lo.log10_cd_m2 + f * (hi.log10_cd_m2 - lo.log10_cd_m2));
        }
    }
    return 1e-3;
}

sim::PerezCoefficients perez_luminance(double t) {
    return {static_cast<float>(0.1787 * t - 1.4630), static_cast<float>(-0.3554 * t + 0.4275),
            static_cast<float>(-0.0227 * t + 5.3251), static_cast<float>(0.1206 * t - 2.5771),
            static_cast<float>(-0.0670 * t + 0.3703)};
}
sim::PerezCoefficients perez_x(double t) {
    return {static_cast<float>(-0.0193 * t - 0.2592), static_cast<float>(-0.0665 * t + 0.0008),
            static_cast<float>(-0.0004 * t + 0.2125), static_cast<float>(-0.0641 * t - 0.8989),
            static_cast<float>(-0.0033 * t + 0.0452)};
}
sim::PerezCoefficients perez_y(double t) {
    return {static_cast<float>(-0.0167 * t - 0.2608), static_cast<float>(-0.0950 * t + 0.0092),
            static_cast<float>(-0.0079 * t + 0.2102), static_cast<float>(-0.0441 * t - 1.6537),
            static_cast<float>(-0.0109 * t + 0.0529)};
}

// Preetham's zenith chromaticity, sun zenith angle in radians (<= pi/2).
std::array<double, 2> zenith_chromaticity(double t, double th) {
    const double t2 = t * t, th2 = th * th, th3 = th2 * th;
    const double x = t2 * (0.00166 * th3 - 0.00375 * th2 + 0.00209 * th) +
                     t * (-0.02903 * th3 + 0.06377 * th2 - 0.03202 * th + 0.00394) +
                     (0.11693 * th3 - 0.21196 * th2 + 0.06052 * th + 0.25886);
    const double y = t2 * (0.00275 * th3 - 0.00610 * th2 + 0.00317 * th) +
                     t * (-0.04214 * th3 + 0.08970 * th2 - 0.04153 * th + 0.00516) +
                     (0.15346 * th3 - 0.26756 * th2 + 0.06670 * th + 0.26688);
    return {x, y};
}

inline sim::Rgbf xyY_to_rgb(float x, float y, float Y) {
    const float yy = std::max(y, 1e-4f);
    const float X = x / yy * Y;
    const float Z = (1.f - x - y) / yy * Y;
    sim::Rgbf c;
    c.r = std::max(0.f, 3.2404542f * X - 1.5371385f * Y - 0.4985314f * Z);
    c.g = std::max(0.f, -0.9692660f * X + 1.8760108f * Y + 0.0415560f * Z);
    c.b = std::max(0.f, 0.0556434f * X - 0.2040259f * Y + 1.0572252f * Z);
    return c;
}

inline float luminance(const sim::Rgbf& c) { return 0.2126f * c.r + 0.7152f * c.g + 0.0722f * c.b; }

inline float lattice(std::uint64_t seed, std::int64_t ix, std::int64_t iy) {
    const std::uint64_t h = sim::mix64(seed ^ (static_cast<std::uint64_t>(ix) * 0x9E3779B97F4A7C15ULL) ^
                                       (static_cast<std::uint64_t>(iy) * 0xC2B2AE3D27D4EB4FULL + 0x165667B19E3779F9ULL));
    return static_cast<float>(h >> 40) * (1.f / 16777216.f);
}

inline float value_noise(std::uint64_t seed, std::int64_t cell_x, std::int64_t cell_y, float fx, float fy) {
    const float flx = std::floor(fx);
    const float fly = std::floor(fy);
    const std::int64_t ix = cell_x + static_cast<std::int64_t>(flx);
    const std::int64_t iy = cell_y + static_cast<std::int64_t>(fly);
    const float tx = fx - flx;
    const float ty = fy - fly;
    const float sx = tx * tx * (3.f - 2.f * tx);
    const float sy = ty * ty * (3.f - 2.f * ty);
    const float v00 = lattice(seed, ix, iy);
    const float v10 = lattice(seed, ix + 1, iy);
    const float v01 = lattice(seed, ix, iy + 1);
    const float v11 = lattice(seed, ix + 1, iy + 1);
    const float a = v00 + sx * (v10 - v00);
    const float b = v01 + sx * (v11 - v01);
    return a + sy * (b - a);
}

sim::CloudLayer base_cloud_layer(const SkyScene::Impl& s) {
    sim::CloudLayer c;
    if (s.coverage <= 0.0) return c;
    c.enabled = true;
    c.height_m = static_cast<float>(s.cloud_height_m);
    c.octaves = 6;
    c.seed = sim::mix64(s.config.seed ^ 0x636c6f756473ULL);
    float amp = 1.f, sum = 0.f;
    for (int o = 0; o < c.octaves; ++o) {
        c.inv_wavelength_m[o] = static_cast<float>(std::ldexp(1.0, o) / s.feature_size_m);
        c.amplitude[o] = amp;
        sum += amp;
        amp *= 0.5f;
    }
    c.amplitude_sum = sum;
    c.threshold = s.cloud_threshold;
    c.tau_min = static_cast<float>(s.tau_min);
    c.tau_max = static_cast<float>(s.tau_max);
    return c;
}

// Per-octave lattice offsets: a seeded decorrelation plus the wind displacement since 2000-01-01.
void advect(sim::CloudLayer& c, const SceneConfig& cfg, UtcTime t) {
    using namespace std::chrono;
    const UtcTime epoch = sys_days{year{2000} / January / 1};
    const double seconds = duration_to_seconds(t - epoch);
    const double dx_m = cfg.wind_east_m_s * seconds;
    const double dy_m = cfg.wind_north_m_s * seconds;
    for (int o = 0; o < c.octaves; ++o) {
        const std::uint64_t h = sim::mix64(c.seed + static_cast<std::uint64_t>(o) * 0x51ED27ULL);
        const double ox = static_cast<double>(h & 0xFFFFF) - dx_m * c.inv_wavelength_m[o];
        const double oy = static_cast<double>((h >> 20) & 0xFFFFF) - dy_m * c.inv_wavelength_m[o];
        const double fx = std::floor(ox), fy = std::floor(oy);
        c.cell_x[o] = static_cast<std::int64_t>(fx);
        c.cell_y[o] = static_cast<std::int64_t>(fy);
        c.frac_x[o] = static_cast<float>(ox - fx);
        c.frac_y[o] = static_cast<float>(oy - fy);
    }
}

}  // namespace

namespace sim {

float CloudLayer::density_noise(float x_m, float y_m, float footprint_m) const {
    float sum = 0.f;
    for (int o = 0; o < octaves; ++o) {
        // Octaves finer than the pixel footprint average out: fade them to their mean (0.5)
        // between a quarter and half a wavelength per pixel (no aliasing near the horizon).
        const float cells_per_px = footprint_m * inv_wavelength_m[o];
        const float w = std::clamp(2.f - 4.f * cells_per_px, 0.f, 1.f);
        float n = 0.5f;
        if (w > 0.f)
            n = 0.5f + w * (value_noise(seed + static_cast<std::uint64_t>(o), cell_x[o], cell_y[o],
                                        x_m * inv_wavelength_m[o] + frac_x[o], y_m * inv_wavelength_m[o] + frac_y[o]) -
                            0.5f);
        sum += amplitude[o] * n;
    }
    return sum / amplitude_sum;
}

float CloudLayer::optical_depth(const Vec3f& d, float footprint_rad) const {
    if (!enabled) return 0.f;
    // Flat layer; below ~2° elevation the intersection is clamped (the layer's far edge).
    const float z = std::max(d.z, 0.035f);
    const float s = height_m / z;
    const float footprint_m = height_m * footprint_rad / (z * std::sqrt(z));
    const float n = density_noise(d.x * s, d.y * s, footprint_m);
    if (n <= threshold) return 0.f;
    const float density = (n - threshold) / std::max(1e-6f, 1.f - threshold);
    return tau_min + (tau_max - tau_min) * std::min(density, 1.f);
}

Rgbf EnvMapData::lookup(const Vec3f& d) const {
    float az = std::atan2(d.x, d.y) * 57.2957795f - rotate_deg;
    az = az - 360.f * std::floor(az / 360.f);
    const float el = std::asin(std::clamp(d.z, -1.f, 1.f)) * 57.2957795f;
    float u = az / 360.f * static_cast<float>(width) - 0.5f;
    float v = (90.f - el) / 180.f * static_cast<float>(height) - 0.5f;
    v = std::clamp(v, 0.f, static_cast<float>(height - 1));
    const float fu = std::floor(u), fv = std::floor(v);
    const float tu = u - fu, tv = v - fv;
    int u0 = static_cast<int>(fu);
    u0 = ((u0 % width) + width) % width;
    const int u1 = (u0 + 1) % width;
    const int v0 = static_cast<int>(fv);
    const int v1 = std::min(v0 + 1, height - 1);
    auto px = [&](int uu, int vv, int c) {
        return rgb[(static_cast<std::size_t>(vv) * static_cast<std::size_t>(width) + static_cast<std::size_t>(uu)) * 3 +
                   static_cast<std::size_t>(c)];
    };
    Rgbf out;
    float* dst[3] = {&out.r, &out.g, &out.b};
    for (int c = 0; c < 3; ++c) {
        const float a = px(u0, v0, c) + tu * (px(u1, v0, c) - px(u0, v0, c));
        const float b = px(u0, v1, c) + tu * (px(u1, v1, c) - px(u0, v1, c));
        *dst[c] = a + tv * (b - a);
    }
    return out;
}

Rgbf SkyKernel::sky(const Vec3f& d, float footprint_rad, float* tau_out) const {
    const float cos_t = std::max(d.z, 1e-3f);
    const float cx = d.y * sun_dir.z - d.z * sun_dir.y;
    const float cy = d.z * sun_dir.x - d.x * sun_dir.z;
    const float cz = d.x * sun_dir.y - d.y * sun_dir.x;
    const float sin_g = std::sqrt(cx * cx + cy * cy + cz * cz);
    const float cos_g = d.x * sun_dir.x + d.y * sun_dir.y + d.z * sun_dir.z;
    const float gamma = std::atan2(sin_g, cos_g);

    const float rY = perez_theta_term(perez_Y, cos_t) * perez_gamma_term(perez_Y, gamma, cos_g) * inv_f0_Y;
    const float rx = perez_theta_term(perez_x, cos_t) * perez_gamma_term(perez_x, gamma, cos_g) * inv_f0_x;
    const float ry = perez_theta_term(perez_y, cos_t) * perez_gamma_term(perez_y, gamma, cos_g) * inv_f0_y;
    const float keep = 1.f - shape_weight;
    const float Y = zenith_Y * (shape_weight * rY + keep);
    const float x = zenith_x * (shape_weight * rx + keep);
    const float y = zenith_y * (shape_weight * ry + keep);
    Rgbf c = xyY_to_rgb(x, y, Y);

    if (aureole_scale > 0.f) {
        // Circumsolar aureole: ~1/gamma² forward-scattering peak, cut off over a few degrees.
        const float g = std::max(gamma, sun_radius_rad);
        const float q = 0.00872665f / g;  // 0.5° / gamma
        const float a = aureole_scale * q * q * std::exp(-gamma / aureole_falloff_rad);
        c.r += a * sun_rgb.r;
        c.g += a * sun_rgb.g;
        c.b += a * sun_rgb.b;
    }

    float tau = 0.f;
    if (clouds.enabled) tau = clouds.optical_depth(d, footprint_rad);
    if (tau_out) *tau_out = tau;
    if (tau > 0.f) {
        const float transmit = std::exp(-tau);
        const float opacity = 1.f - transmit;
        // Diffuse light through the cloud (two-stream, asymmetry 0.85: 1 / (1 + 0.75 (1-g) tau)),
        // brighter toward the zenith like the CIE overcast sky (zenith = 3x horizon).
        const float diffuse = opacity / (1.f + 0.1125f * tau) * (1.f + 2.f * cos_t) * (1.f / 3.f);
        // Single forward scattering of the sun by thin cloud (Henyey-Greenstein): silver linings.
        const float g = hg_g;
        const float denom = 1.f + g * g - 2.f * g * cos_g;
        const float hg = (1.f - g * g) / (12.5663706f * denom * std::sqrt(denom));
        const float forward = hg * tau * transmit;
        c.r = c.r * transmit + cloud_diffuse_rgb.r * diffuse + sun_normal_rgb.r * forward;
        c.g = c.g * transmit + cloud_diffuse_rgb.g * diffuse + sun_normal_rgb.g * forward;
        c.b = c.b * transmit + cloud_diffuse_rgb.b * diffuse + sun_normal_rgb.b * forward;
    }
    return c;
}

float SkyKernel::disc_weight(const Vec3f& d) const {
    if (!sun_visible || d.z <= 0.f) return 0.f;
    const float cos_g = d.x * sun_dir.x + d.y * sun_dir.y + d.z * sun_dir.z;
    if (cos_g < cos_sun_radius) return 0.f;
    const float cx = d.y * sun_dir.z - d.z * sun_dir.y;
    const float cy = d.z * sun_dir.x - d.x * sun_dir.z;
    const float cz = d.x * sun_dir.y - d.y * sun_dir.x;
    const float sin2 = cx * cx + cy * cy + cz * cz;
    const float sr = std::sin(sun_radius_rad);
    const float ratio2 = sin2 / (sr * sr);
    if (ratio2 >= 1.f) return 0.f;
    const float mu = std::sqrt(1.f - ratio2);
    return (1.f - limb_u * (1.f - mu)) * limb_norm;
}

Rgbf SkyKernel::point(const Vec3f& d) const {
    if (d.z <= 0.f) return {};
    if (!procedural) return env->lookup(d);
    float tau = 0.f;
    Rgbf c = sky(d, 0.f, &tau);
    const float w = disc_weight(d) * std::exp(-tau);
    c.r += sun_rgb.r * w;
    c.g += sun_rgb.g * w;
    c.b += sun_rgb.b * w;
    return c;
}

SkyKernel make_kernel(const SkyScene::Impl& s, UtcTime t) {
    SkyKernel k;
    k.sun = sun_position(s.config.site, t);
    const double h = k.sun.apparent_elevation_deg;
    const double az = k.sun.azimuth_deg * kDeg;
    const double el = h * kDeg;
    k.sun_dir = {static_cast<float>(std::cos(el) * std::sin(az)), static_cast<float>(std::cos(el) * std::cos(az)),
                 static_cast<float>(std::sin(el))};
    if (s.env) {
        k.procedural = false;
        k.env = s.env.get();
        return k;
    }
    const double T = s.turbidity;
    const double theta_s = (90.0 - h) * kDeg;
    k.perez_Y = perez_luminance(T);
    k.perez_x = perez_x(T);
    k.perez_y = perez_y(T);
    auto f0 = [&](const PerezCoefficients& p) {
        return static_cast<double>(perez_theta_term(p, 1.f)) *
               static_cast<double>(perez_gamma_term(p, static_cast<float>(theta_s), static_cast<float>(std::cos(theta_s))));
    };
    k.inv_f0_Y = static_cast<float>(1.0 / f0(k.perez_Y));
    k.inv_f0_x = static_cast<float>(1.0 / f0(k.perez_x));
    k.inv_f0_y = static_cast<float>(1.0 / f0(k.perez_y));
    // Night: the sky loses the sun's imprint between -10° and -18° and turns neutral.
    const double shape = std::clamp((h + 18.0) / 8.0, 0.0, 1.0);
    k.shape_weight = static_cast<float>(shape);
    const auto xy = zenith_chromaticity(T, std::min(theta_s, kPi / 2));
    k.zenith_x = static_cast<float>(0.3127 + shape * (xy[0] - 0.3127));
    k.zenith_y = static_cast<float>(0.3290 + shape * (xy[1] - 0.3290));
    k.zenith_Y = static_cast<float>(zenith_luminance_cd_m2(T, h));

    // Sun disc (Lalonde et al. eqs. 4-5): per channel s_max * exp(-beta (m - 1)), with s_max the
    // Table 1 colour at air mass 1 scaled to kSunZenithLuminance.
    k.sun_radius_rad = static_cast<float>(kSunRadiusDeg * kDeg);
    k.cos_sun_radius = static_cast<float>(std::cos(kSunRadiusDeg * kDeg));
    const double zenith_deg = 90.0 - h;
    if (zenith_deg < 90.0 + kSunRadiusDeg) {
        const double m = kasten_young_air_mass(std::min(zenith_deg, 95.0));
        std::array<double, 3> at1{}, rgb{};
        for (int c = 0; c < 3; ++c) {
            at1[static_cast<std::size_t>(c)] = kSunAlpha[static_cast<std::size_t>(c)] * std::exp(-kSunBeta[static_cast<std::size_t>(c)]);
        }
        const double y1 = 0.2126 * at1[0] + 0.7152 * at1[1] + 0.0722 * at1[2];
        for (std::size_t c = 0; c < 3; ++c) {
            const double beta = kSunBeta[c] * T / kReferenceTurbidity;
            rgb[c] = kSunZenithLuminance * at1[c] / y1 * std::exp(-beta * (m - 1.0));
        }
        double lum = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
        if (s.config.sun_luminance_cd_m2) {
            const double f = *s.config.sun_luminance_cd_m2 / lum;
            for (auto& v : rgb) v *= f;
            lum = *s.config.sun_luminance_cd_m2;
        }
        k.sun_rgb = {static_cast<float>(rgb[0]), static_cast<float>(rgb[1]), static_cast<float>(rgb[2])};
        k.sun_luminance = static_cast<float>(lum);
        k.sun_visible = lum > 0.0;
    }
    k.limb_u = s.config.limb_darkening ? static_cast<float>(kLimbDarkeningU) : 0.f;
    k.limb_norm = 1.f / (1.f - k.limb_u / 3.f);  // the disc's mean stays the stated luminance
    // Aureole strength grows with haze; at T = 2.5 it is 1.25e-3 of the disc at 0.5° from centre.
    k.aureole_scale = k.sun_visible ? static_cast<float>(1.25e-3 * std::max(0.2, (T - 1.0) / 1.5)) : 0.f;
    k.aureole_falloff_rad = static_cast<float>(3.0 * kDeg);

    // Illumination of the cloud layer: direct sun on a horizontal plane plus sky light
    // (E_sky ~ 0.8 pi Lz), spread like a CIE overcast sky (Lz = 9 E / 7 pi).
    const double sun_solid_angle_sr = 2.0 * kPi * (1.0 - std::cos(kSunRadiusDeg * kDeg));
    k.sun_normal_rgb = {static_cast<float>(k.sun_rgb.r * sun_solid_angle_sr),
                        static_cast<float>(k.sun_rgb.g * sun_solid_angle_sr),
                        static_cast<float>(k.sun_rgb.b * sun_solid_angle_sr)};
    const Rgbf sky_unit = xyY_to_rgb(k.zenith_x, k.zenith_y, 1.f);
    const double e_sky = 0.8 * kPi * k.zenith_Y;
    const double sin_h = std::max(0.0, std::sin(el));
    const double to_lz = 9.0 / (7.0 * kPi);
    k.cloud_diffuse_rgb = {static_cast<float>((k.sun_normal_rgb.r * sin_h + e_sky * sky_unit.r) * to_lz),
                           static_cast<float>((k.sun_normal_rgb.g * sin_h + e_sky * sky_unit.g) * to_lz),
                           static_cast<float>((k.sun_normal_rgb.b * sin_h + e_sky * sky_unit.b) * to_lz)};
    // Obstructions: a grey (albedo 0.1) Lambertian surface under the same illumination.
    const double to_ground = 0.1 / kPi;
    k.obstruction_rgb = {static_cast<float>((k.sun_normal_rgb.r * sin_h + e_sky * sky_unit.r) * to_ground),
                         static_cast<float>((k.sun_normal_rgb.g * sin_h + e_sky * sky_unit.g) * to_ground),
                         static_cast<float>((k.sun_normal_rgb.b * sin_h + e_sky * sky_unit.b) * to_ground)};

    k.clouds = base_cloud_layer(s);
    if (k.clouds.enabled) advect(k.clouds, s.config, t);
    return k;
}

FisheyeMapper::FisheyeMapper(const FisheyeGeometry& g)
    : cx(static_cast<float>(g.center_x_px)),
      cy(static_cast<float>(g.center_y_px)),
      radius(static_cast<float>(g.radius_px)),
      inv_radius(static_cast<float>(1.0 / g.radius_px)),
      cos_north(static_cast<float>(std::cos(g.north_azimuth_deg * kDeg))),
      sin_north(static_cast<float>(std::sin(g.north_azimuth_deg * kDeg))),
      footprint_rad(static_cast<float>(kPi / 2.0 / g.radius_px)) {}

bool FisheyeMapper::pixel_of(const Vec3f& d, float& px, float& py) const {
    if (d.z < 0.f) return false;
    const float theta = std::acos(std::clamp(d.z, -1.f, 1.f));
    const float r = theta / 1.57079632679f * radius;
    const float st = std::sqrt(d.x * d.x + d.y * d.y);
    float saz = 0.f, caz = 1.f;
    if (st > 0.f) {
        saz = d.x / st;
        caz = d.y / st;
    }
    // phi = az - north
    const float sphi = saz * cos_north - caz * sin_north;
    const float cphi = caz * cos_north + saz * sin_north;
    px = cx - r * sphi;
    py = cy - r * cphi;
    return true;
}

HorizonMask::HorizonMask(const std::vector<double>& mask) {
    if (mask.empty()) return;
    if (mask.size() != 360) throw std::invalid_argument("horizon_min_elevation_deg must have 360 values");
    min_elevation_deg.reserve(360);
    for (double v : mask) {
        min_elevation_deg.push_back(static_cast<float>(v));
        max_deg = std::max(max_deg, static_cast<float>(v));
    }
}

SunFootprint sun_footprint(const SkyKernel& k, const FisheyeMapper& m) {
    SunFootprint f;
    if (!k.procedural || !k.sun_visible) return f;
    Vec3f d = k.sun_dir;
    if (d.z < -k.sun_radius_rad) return f;
    if (d.z < 0.f) d.z = 0.f;
    if (!m.pixel_of(d, f.px, f.py)) return f;
    // Tangential scale of the equidistant projection reaches pi/2 times the radial at the horizon.
    f.half_size_px = k.sun_radius_rad / m.footprint_rad * 1.6f + 1.5f;
    f.active = true;
    return f;
}

}  // namespace sim

const char* to_string(WeatherPreset p) {
    switch (p) {
        case WeatherPreset::clear: return "clear";
        case WeatherPreset::hazy: return "hazy";
        case WeatherPreset::scattered: return "scattered";
        case WeatherPreset::broken: return "broken";
        case WeatherPreset::overcast: return "overcast";
    }
    return "unknown";
}

WeatherPreset weather_preset_from_name(const std::string& name) {
    for (auto p : {WeatherPreset::clear, WeatherPreset::hazy, WeatherPreset::scattered, WeatherPreset::broken,
                   WeatherPreset::overcast})
        if (name == to_string(p)) return p;
    throw std::invalid_argument("unknown scene '" + name + "' (valid: clear, hazy, scattered, broken, overcast)");
}

std::shared_ptr<const sim::EnvMapData> load_environment_map(const EnvironmentMapSource& source);  // env_map.cpp

SkyScene::SkyScene(SceneConfig config) : impl_(std::make_unique<Impl>()) {
    const Site& site = config.site;
    if (!(site.latitude_deg >= -90.0 && site.latitude_deg <= 90.0))
        throw std::invalid_argument("latitude " + std::to_string(site.latitude_deg) + " is out of range [-90, 90]");
    if (!(site.longitude_deg >= -180.0 && site.longitude_deg <= 180.0))
        throw std::invalid_argument("longitude " + std::to_string(site.longitude_deg) + " is out of range [-180, 180]");
    const PresetParameters p = preset_parameters(config.weather);
    impl_->turbidity = config.turbidity.value_or(p.turbidity);
    if (!(impl_->turbidity >= 1.7 && impl_->turbidity <= 10.0))
        throw std::invalid_argument("turbidity " + std::to_string(impl_->turbidity) +
                                    " is outside the Preetham model's range [1.7, 10]");
    if (config.sun_luminance_cd_m2 && !(*config.sun_luminance_cd_m2 > 0.0 && std::isfinite(*config.sun_luminance_cd_m2)))
        throw std::invalid_argument("sun luminance override must be a positive finite cd/m² value");
    if (!std::isfinite(config.wind_east_m_s) || !std::isfinite(config.wind_north_m_s))
        throw std::invalid_argument("wind must be finite (m/s)");
    impl_->coverage = p.coverage;
    impl_->tau_min = p.tau_min;
    impl_->tau_max = p.tau_max;
    impl_->cloud_height_m = p.cloud_height_m;
    impl_->feature_size_m = p.feature_size_m;
    impl_->config = std::move(config);
    if (impl_->config.env_map) {
        impl_->env = load_environment_map(*impl_->config.env_map);
        impl_->coverage = 0.0;
    }
    if (impl_->coverage > 0.0) {
        // Threshold = the (1 - coverage) quantile of the noise, so the preset's coverage holds.
        impl_->cloud_threshold = 0.f;
        sim::CloudLayer layer = base_cloud_layer(*impl_);
        std::vector<float> samples;
        samples.reserve(8192);
        std::uint64_t state = layer.seed ^ 0x71756e74696c65ULL;
        for (int i = 0; i < 8192; ++i) {
            state = sim::mix64(state + 0x9E3779B97F4A7C15ULL);
            const float x = static_cast<float>(state & 0xFFFFFF) * (200000.f / 16777216.f);
            const float y = static_cast<float>((state >> 24) & 0xFFFFFF) * (200000.f / 16777216.f);
            samples.push_back(layer.density_noise(x, y, 0.f));
        }
        std::sort(samples.begin(), samples.end());
        if (impl_->coverage >= 1.0) {
            impl_->cloud_threshold = 0.f;
        } else {
            const auto idx = static_cast<std::size_t>((1.0 - impl_->coverage) * static_cast<double>(samples.size() - 1));
            impl_->cloud_threshold = samples[idx];
        }
    }
    spdlog::debug("event=sim_scene_created weather={} seed={} turbidity={} coverage={} env_map={}",
                  to_string(impl_->config.weather), impl_->config.seed, impl_->turbidity, impl_->coverage,
                  impl_->config.env_map ? impl_->config.env_map->path.string() : "none");
}

SkyScene::~SkyScene() = default;
SkyScene::SkyScene(SkyScene&&) noexcept = default;
SkyScene& SkyScene::operator=(SkyScene&&) noexcept = default;

const SceneConfig& SkyScene::config() const { return impl_->config; }
double SkyScene::turbidity() const { return impl_->turbidity; }
double SkyScene::cloud_coverage() const { return impl_->coverage; }
Rgb SkyScene::sun_extinction_per_air_mass() const {
    const double scale = impl_->turbidity / kReferenceTurbidity;
    return {kSunBeta[0] * scale, kSunBeta[1] * scale, kSunBeta[2] * scale};
}

SkySnapshot SkyScene::at(UtcTime t) const {
    auto s = std::make_shared<SkySnapshot::Impl>();
    const UtcTime scene_time = impl_->config.frozen_at.value_or(t);
    s->time = scene_time;
    s->env = impl_->env;
    s->kernel = sim::make_kernel(*impl_, scene_time);
    return SkySnapshot(std::move(s));
}

namespace {
sim::Vec3f to_vec(const SkyDirection& d) {
    const auto v = to_unit_vector(d);
    return {static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2])};
}
}  // namespace

UtcTime SkySnapshot::time() const { return impl_->time; }
const SunPosition& SkySnapshot::sun() const { return impl_->kernel.sun; }

Rgb SkySnapshot::radiance_rgb_cd_m2(const SkyDirection& direction) const {
    const sim::Rgbf c = impl_->kernel.point(to_vec(direction));
    return {c.r, c.g, c.b};
}
Rgb SkySnapshot::radiance_rgb_toward_cd_m2(const std::array<double, 3>& unit) const {
    const sim::Rgbf c = impl_->kernel.point(
        {static_cast<float>(unit[0]), static_cast<float>(unit[1]), static_cast<float>(unit[2])});
    return {c.r, c.g, c.b};
}
double SkySnapshot::luminance_cd_m2(const SkyDirection& direction) const {
    const Rgb c = radiance_rgb_cd_m2(direction);
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
}
double SkySnapshot::zenith_luminance_cd_m2() const { return impl_->kernel.zenith_Y; }
double SkySnapshot::sun_transmission() const {
    const auto& k = impl_->kernel;
    if (!k.procedural || k.sun_dir.z <= 0.f) return k.procedural ? 0.0 : 1.0;
    return std::exp(-static_cast<double>(k.clouds.optical_depth(k.sun_dir, 0.f)));
}
double SkySnapshot::sun_disc_luminance_cd_m2() const { return impl_->kernel.sun_luminance; }

}  // namespace skyprobe
