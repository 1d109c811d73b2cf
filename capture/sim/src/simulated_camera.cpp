// The simulated camera: optics (fisheye, vignetting, ND), a Canon-1Ds-like 12-bit sensor, Av
// metering and a timing model on the injected clock.
//
// Sensitivity arithmetic (SensorConfig::sensitivity_dn_per_cd_m2_s = k = 7450):
//   The high sun's disc has a mean luminance of 1.6e9 cd/m² at air mass 1; with limb darkening
//   (u = 0.6) its centre is 1.25x that, Rec.709 RGB ~ (2.03, 2.02, 1.73)e9. Through the relative
//   camera response (camera_from_rgb) that is camera RGB (1.42, 2.00, 1.40)e9, through the ND
//   matrix (~1e-3, red 1.22e-3, blue 0.82e-3) (1.79, 2.06, 1.23)e6. Green is the brightest
//   channel: at f/16, 1/8000 s, ISO 100 the exposure factor is 1/(8000 * 256) = 4.88e-7, so the
//   disc centre gives k * 2.06e6 * 4.88e-7 = 1.006 k = 7500 DN above black (7300 at 65° elevation,
//   air mass 1.10) -- below the 9000 DN saturation threshold with 20% margin, in the linear range.
//   The next frame of Table 3.1, f/16 1/1000 s, is 8x (3 stops) more: ~60000 DN, far past the
//   16380 clip, and every longer frame more still: the sun saturates in all of them.
//   At the other end f/4 1 s gives k * 1e-3 / 16 = 0.47 DN per cd/m² in green (0.29 in red for a
//   blue sky): a clear sky's darkest region (~0.45 Lz ~ 3500 cd/m² at high sun, vignetting 0.93)
//   lands at ~950 DN red, above the 500 DN underexposure threshold, so the seven frames together
//   cover the whole sky. This puts a mid-grey (Sunny-16) subject within a stop of a real 1Ds.
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <spdlog/spdlog.h>

#include "nonfinite.hpp"
#include "sky_model.hpp"
#include "skyprobe/base/parallel_rows.hpp"

namespace skyprobe {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kSunRadiusRad = 0.53 / 2.0 * kPi / 180.0;

bool matches(double value, double allowed) { return std::fabs(value / allowed - 1.0) < 1e-4; }

std::string list_f_numbers(const std::vector<double>& v) {
    std::ostringstream s;
    for (std::size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << "f/" << v[i];
    return s.str();
}
std::string list_shutters(const std::vector<double>& v) {
    std::ostringstream s;
    for (std::size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << format_shutter(v[i]);
    return s.str();
}
std::string list_isos(const std::vector<int>& v) {
    std::ostringstream s;
    for (std::size_t i = 0; i < v.size(); ++i) s << (i ? ", " : "") << v[i];
    return s.str();
}

// Approximately standard normal from a counter: Irwin-Hall sum of four 16-bit uniforms (tails cut
// at 3.46 sigma). Counter-based, so every pixel's noise is independent of thread scheduling.
inline float normal_from_counter(std::uint64_t key, std::uint64_t index) {
    const std::uint64_t h = sim::mix64(key + index * 0x9E3779B97F4A7C15ULL);
    const float s = static_cast<float>(h & 0xFFFF) + static_cast<float>((h >> 16) & 0xFFFF) +
                    static_cast<float>((h >> 32) & 0xFFFF) + static_cast<float>(h >> 48);
    return (s * (1.f / 65536.f) - 2.f) * 1.7320508f;
}

struct SensorRows {
    float row[3][3];  // DN per (cd/m²) of Rec.709 RGB for this exposure, per CFA colour, no vignetting
};

SensorRows sensor_rows(const SimRigConfig& rig, double exposure) {
    Matrix3 k = rig.sensor.camera_from_rgb;
    for (auto& v : k) v *= rig.sensor.sensitivity_dn_per_cd_m2_s;
    const Matrix3 m = multiply(rig.nd_matrix, k);
    SensorRows r{};
    for (int c = 0; c < 3; ++c)
        for (int j = 0; j < 3; ++j) r.row[c][j] = static_cast<float>(m[static_cast<std::size_t>(c * 3 + j)] * exposure);
    return r;
}

std::vector<float> vignetting_lut(const Calibration& cal, double f_number, int n) {
    std::vector<float> lut(static_cast<std::size_t>(n) + 2);
    for (int i = 0; i <= n; ++i)
        lut[static_cast<std::size_t>(i)] = static_cast<float>(cal.vignetting_at(f_number, static_cast<double>(i) / n));
    lut[static_cast<std::size_t>(n) + 1] = lut[static_cast<std::size_t>(n)];
    return lut;
}

inline float lut_at(const std::vector<float>& lut, int n, float rho) {
    const float p = std::clamp(rho, 0.f, 1.f) * static_cast<float>(n);
    const int i = static_cast<int>(p);
    const float f = p - static_cast<float>(i);
    return lut[static_cast<std::size_t>(i)] +
           f * (lut[static_cast<std::size_t>(i) + 1] - lut[static_cast<std::size_t>(i)]);
}

}  // namespace

TimingProfile TimingProfile::paper() { return {"paper", 0.35, 6.6}; }  // 7 x 6.95 s + 1.35 s ~ 50 s
TimingProfile TimingProfile::modern() { return {"modern", 0.06, 0.6}; }

SimRigConfig SimRigConfig::with_size(int width_px, int height_px) {
    SimRigConfig c;
    c.width_px = width_px;
    c.height_px = height_px;
    return c;
}

FisheyeGeometry SimRigConfig::effective_fisheye() const {
    if (fisheye) return *fisheye;
    FisheyeGeometry g;
    g.center_x_px = width_px / 2.0;
    g.center_y_px = height_px / 2.0;
    g.radius_px = 0.49 * std::min(width_px, height_px);
    g.north_azimuth_deg = 0.0;
    return g;
}

double SensorConfig::read_noise_dn_at(int iso) const {
    const double preamp_dn_at_100 = read_noise_preamp_electrons / gain_electrons_per_dn;
    const double gain_ratio = static_cast<double>(iso) / 100.0;
    const double var_dn2 =
        read_noise_dn * read_noise_dn + preamp_dn_at_100 * preamp_dn_at_100 * (gain_ratio * gain_ratio - 1.0);
    return std::sqrt(std::max(0.0, var_dn2));
}

SimulatedCamera::SimulatedCamera(SceneConfig scene, SimRigConfig rig, Clock& clock)
    : scene_(std::move(scene)), rig_(std::move(rig)), clock_(clock) {
    if (rig_.width_px < 16 || rig_.height_px < 16 || rig_.width_px > 20000 || rig_.height_px > 20000)
        throw std::invalid_argument("simulated sensor size " + std::to_string(rig_.width_px) + "x" +
                                    std::to_string(rig_.height_px) + " is outside 16..20000 px");
    if (rig_.width_px % 2 || rig_.height_px % 2)
        throw std::invalid_argument("simulated sensor size must be even (whole Bayer tiles)");
    const SensorConfig& s = rig_.sensor;
    if (s.quantisation_step_dn < 1 || s.white_level_dn <= s.linear_limit_dn || s.linear_limit_dn <= s.black_level_dn ||
        s.white_level_dn > 65535 || s.black_level_dn < 0)
        throw std::invalid_argument("simulated sensor levels must satisfy 0 <= black < linear limit < white <= 65535");
    if (!(s.gain_electrons_per_dn > 0.0) || !(s.read_noise_dn >= 0.0) || !(s.sensitivity_dn_per_cd_m2_s > 0.0))
        throw std::invalid_argument("simulated sensor gain and sensitivity must be positive");

    caps_.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000.0, 30.0);
    caps_.f_numbers = standard_f_numbers(4.0, 22.0);
    caps_.isos = {100, 125, 160, 200, 250, 320, 400, 500, 640, 800, 1000, 1250, 1600, 2000, 2500, 3200};
    caps_.aperture_priority = true;
    caps_.width_px = rig_.width_px;
    caps_.height_px = rig_.height_px;

    Calibration& c = calibration_;
    c.id = "sim-" + rig_.serial;
    c.width_px = rig_.width_px;
    c.height_px = rig_.height_px;
    c.fisheye = rig_.effective_fisheye();
    c.vignetting = rig_.vignetting;
    c.nd_correction = invert(rig_.nd_matrix);
    c.nd_transmission = rig_.nd_transmission;
    Matrix3 k = s.camera_from_rgb;
    for (auto& v : k) v *= s.sensitivity_dn_per_cd_m2_s;
    c.camera_to_rgb_cd_m2 = invert(k);
    c.luminance_weights = {0.2126, 0.7152, 0.0722};
    c.noise.gain_electrons_per_dn = s.gain_electrons_per_dn;
    // Quantisation to steps of q adds q²/12 of variance; the calibration folds it into read noise.
    const double q = s.quantisation_step_dn;
    c.noise.read_noise_dn = std::sqrt(s.read_noise_dn * s.read_noise_dn + q * q / 12.0);
    c.noise.reference_iso = 100;
    for (int iso : caps_.isos) {
        const double read_dn = s.read_noise_dn_at(iso);
        c.noise.per_iso.push_back(
            {iso, s.gain_electrons_per_dn * 100.0 / iso, std::sqrt(read_dn * read_dn + q * q / 12.0)});
    }
    c.horizon_min_elevation_deg = rig_.horizon_min_elevation_deg;
    c.validate();
}

SimulatedCamera::~SimulatedCamera() = default;

CameraIdentity SimulatedCamera::identity() const { return {"sim", "skyprobe", "SimSky 1Ds-class", rig_.serial, true}; }

CameraCapabilities SimulatedCamera::capabilities() const { return caps_; }

Calibration SimulatedCamera::true_calibration() const { return calibration_; }

void SimulatedCamera::validate(const CaptureRequest& r) const {
    if (std::none_of(caps_.f_numbers.begin(), caps_.f_numbers.end(),
                     [&](double v) { return matches(r.f_number, v); })) {
        std::ostringstream s;
        s << "aperture f/" << r.f_number << " is not available (valid: " << list_f_numbers(caps_.f_numbers) << ")";
        throw CameraError(CameraError::Kind::unsupported, s.str());
    }
    if (r.shutter_s && std::none_of(caps_.shutter_speeds_s.begin(), caps_.shutter_speeds_s.end(),
                                    [&](double v) { return matches(*r.shutter_s, v); })) {
        throw CameraError(CameraError::Kind::unsupported,
                          "shutter " + format_shutter(*r.shutter_s) +
                              " s is not available (valid: " + list_shutters(caps_.shutter_speeds_s) + ")");
    }
    if (std::find(caps_.isos.begin(), caps_.isos.end(), r.iso) == caps_.isos.end()) {
        throw CameraError(CameraError::Kind::unsupported,
                          "ISO " + std::to_string(r.iso) + " is not available (valid: " + list_isos(caps_.isos) + ")");
    }
}

UtcTime SimulatedCamera::scene_time(const RawFrame& frame) {
    return frame.exposure_start + (frame.exposure_end - frame.exposure_start) / 2;
}

TruthImage SimulatedCamera::render_truth(UtcTime t) const {
    return render_fisheye(scene_.at(t), calibration_, rig_.render_threads);
}

TruthCloudMask SimulatedCamera::render_truth_cloud_mask(UtcTime t) const {
    return render_cloud_mask(scene_.at(t), calibration_, rig_.render_threads);
}

RawFrame SimulatedCamera::capture(const CaptureRequest& request) {
    validate(request);
    const TimingProfile& timing = rig_.timing;
    const UtcTime start = clock_.now() + seconds_to_duration(timing.shutter_lag_s);
    if (!clock_.sleep_until(start))
        throw CameraError(CameraError::Kind::timeout, "capture interrupted during shutter lag (clock interrupted)");
    double shutter = 0.0;
    double f_number = request.f_number;
    for (double v : caps_.f_numbers)
        if (matches(f_number, v)) f_number = v;
    if (request.shutter_s) {
        for (double v : caps_.shutter_speeds_s)
            if (matches(*request.shutter_s, v)) shutter = v;
    } else {
        shutter = meter_shutter_s(f_number, request.iso, start);
        if (request.av_longest_shutter_s && shutter > *request.av_longest_shutter_s) {
            shutter = snap_shutter(caps_, *request.av_longest_shutter_s).value;
        }
    }
    const ExposureSettings settings{f_number, shutter, request.iso};
    const UtcTime end = start + seconds_to_duration(shutter);
    RawFrame frame = render_frame(settings, start, end);
    if (!clock_.sleep_until(end + seconds_to_duration(timing.transfer_s)))
        throw CameraError(CameraError::Kind::timeout,
                          "capture interrupted during exposure/transfer (clock interrupted)");
    spdlog::debug("event=sim_capture f_number={} shutter={} iso={} av={} start={}", f_number, format_shutter(shutter),
                  request.iso, !request.shutter_s, format_iso8601_utc(start));
    return frame;
}

double SimulatedCamera::meter_shutter_s(double f_number, int iso, UtcTime t) const {
    const SkySnapshot snap = scene_.at(t);
    const sim::SkyKernel& k = snap.impl().kernel;
    const sim::FisheyeMapper mapper(calibration_.fisheye);
    const sim::HorizonMask mask(calibration_.horizon_min_elevation_deg);
    const SensorRows rows = sensor_rows(rig_, 1.0);
    const float* g = rows.row[1];  // the meter reads green-weighted brightness
    const int n_lut = 1024;
    const std::vector<float> vig = vignetting_lut(calibration_, f_number, n_lut);
    const int w = rig_.width_px, h = rig_.height_px;
    const int step = std::max(1, std::min(w, h) / 200);
    const double half_diag = 0.5 * std::hypot(w, h);
    const double cell = static_cast<double>(step) * step;
    double sum_w = 0.0, sum_wm = 0.0;
    // Centre-weighted average: the whole frame counts, the central ~25% four times as much.
    auto weight = [&](double x, double y) {
        const double r = std::hypot(x - w / 2.0, y - h / 2.0) / (0.25 * half_diag);
        return 1.0 + 3.0 * std::exp(-r * r);
    };
    for (int y = step / 2; y < h; y += step) {
        for (int x = step / 2; x < w; x += step) {
            const double wt = weight(x + 0.5, y + 0.5) * cell;
            sum_w += wt;
            sim::Vec3f d;
            float rho;
            if (!mapper.direction(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, d, rho)) continue;
            sim::Rgbf c;
            if (mask.obstructed(d))
                c = k.obstruction_rgb;
            else if (!k.procedural)
                c = k.env->lookup(d);
            else
                c = k.sky(d, mapper.footprint_rad, nullptr);
            sum_wm += wt * static_cast<double>((g[0] * c.r + g[1] * c.g + g[2] * c.b) * lut_at(vig, n_lut, rho));
        }
    }
    // The sun's disc is far smaller than a metering cell but can dominate the average.
    const sim::SunFootprint sun = sim::sun_footprint(k, mapper);
    if (sun.active && k.sun_dir.z > 0.f && !mask.obstructed(k.sun_dir)) {
        const double theta = std::acos(std::clamp(static_cast<double>(k.sun_dir.z), -1.0, 1.0));
        const double rho = theta / (kPi / 2.0);
        const double fp = mapper.footprint_rad;
        const double pixel_sr = fp * fp * (theta > 1e-6 ? std::sin(theta) / theta : 1.0);
        const double disc_sr = 2.0 * kPi * (1.0 - std::cos(kSunRadiusRad));
        const double disc_dn = (g[0] * k.sun_rgb.r + g[1] * k.sun_rgb.g + g[2] * k.sun_rgb.b) *
                               snap.sun_transmission() * lut_at(vig, n_lut, static_cast<float>(rho));
        sum_wm += weight(sun.px, sun.py) * disc_dn * disc_sr / pixel_sr;
    }
    const double mean_dn_per_exposure = sum_wm / sum_w;
    const double target_dn = 0.18 * (rig_.sensor.linear_limit_dn - rig_.sensor.black_level_dn);
    double shutter = caps_.shutter_speeds_s.back();
    if (std::isfinite(mean_dn_per_exposure) && mean_dn_per_exposure > 0.0) {
        const double exposure = target_dn / mean_dn_per_exposure;
        shutter = exposure * f_number * f_number * 100.0 / static_cast<double>(iso);
    }
    shutter = std::clamp(shutter, caps_.shutter_speeds_s.front(), caps_.shutter_speeds_s.back());
    return snap_shutter(caps_, shutter).value;
}

std::vector<float> SimulatedCamera::render_raw_radiance(UtcTime t) const {
    const SkySnapshot snap = scene_.at(t);
    const sim::SkyKernel& k = snap.impl().kernel;
    const sim::FisheyeMapper mapper(calibration_.fisheye);
    const sim::HorizonMask mask(calibration_.horizon_min_elevation_deg);
    const sim::SunFootprint sun = sim::sun_footprint(k, mapper);
    const SensorRows rows = sensor_rows(rig_, 1.0);
    const int w = rig_.width_px;
    std::vector<float> out(static_cast<std::size_t>(w) * static_cast<std::size_t>(rig_.height_px), 0.f);
    std::vector<std::uint64_t> bad_rows(static_cast<std::size_t>(rig_.height_px), 0);
    parallel_rows(rig_.height_px, rig_.render_threads, [&](int y) {
        float* row = out.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
        std::uint64_t bad = 0;
        for (int x = 0; x < w; ++x) {
            sim::Vec3f d;
            float rho;
            if (!mapper.direction(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, d, rho)) continue;
            const sim::Rgbf c = sim::pixel_radiance(k, mapper, mask, sun, x, y, d);
            const float* r = rows.row[static_cast<int>(rig_.sensor.cfa.color(x, y))];
            const float v = r[0] * c.r + r[1] * c.g + r[2] * c.b;
            if (!std::isfinite(v)) {
                ++bad;
                continue;
            }
            row[x] = v;
        }
        bad_rows[static_cast<std::size_t>(y)] = bad;
    });
    sim::throw_if_nonfinite(bad_rows, "sim_nonfinite_signal", "raw radiance");
    return out;
}

RawFrame SimulatedCamera::render_frame(const ExposureSettings& settings, UtcTime exposure_start,
                                       UtcTime exposure_end) const {
    const SkySnapshot snap = scene_.at(exposure_start + (exposure_end - exposure_start) / 2);
    const sim::SkyKernel& k = snap.impl().kernel;
    const sim::FisheyeMapper mapper(calibration_.fisheye);
    const sim::HorizonMask mask(calibration_.horizon_min_elevation_deg);
    const sim::SunFootprint sun = sim::sun_footprint(k, mapper);
    const SensorConfig& sc = rig_.sensor;
    const SensorRows rows = sensor_rows(rig_, exposure_factor(settings));
    const int n_lut = 2048;
    const std::vector<float> vig = vignetting_lut(calibration_, settings.f_number, n_lut);

    const float gain = static_cast<float>(sc.gain_electrons_per_dn * 100.0 / settings.iso);
    const double read_dn = sc.read_noise_dn_at(settings.iso);
    const float read2 = static_cast<float>(read_dn * read_dn);
    // Dark current adds its shot noise but not its mean: the camera clamps each frame's black level
    // to its optical-black (masked) pixels, which collect the same dark charge, so the reported
    // black_level_dn already includes the mean dark signal -- as on a real 1Ds. (Adding the mean here
    // left a 3.6 DN bias at 30 s that no black subtraction could remove: 0.1-0.2% on a dark sky.)
    const float dark_var_dn2 = static_cast<float>(sc.dark_current_electrons_per_s * settings.shutter_s) / (gain * gain);
    const float black = static_cast<float>(sc.black_level_dn);
    const float linear = static_cast<float>(sc.linear_limit_dn);
    const float white = static_cast<float>(sc.white_level_dn);
    const float knee = white - linear;
    const float step = static_cast<float>(sc.quantisation_step_dn);
    const std::uint64_t key = sim::mix64(scene_.config().seed ^ 0x73656e736f72ULL ^
                                         static_cast<std::uint64_t>(exposure_start.time_since_epoch().count()));

    RawFrame f;
    f.width_px = rig_.width_px;
    f.height_px = rig_.height_px;
    f.cfa = sc.cfa;
    f.black_level_dn = sc.black_level_dn;
    f.white_level_dn = sc.white_level_dn;
    f.settings = settings;
    f.exposure_start = exposure_start;
    f.exposure_end = exposure_end;
    f.camera = identity();
    f.cfa_dn.resize(static_cast<std::size_t>(f.width_px) * static_cast<std::size_t>(f.height_px));
    std::vector<std::uint64_t> bad_rows(static_cast<std::size_t>(f.height_px), 0);
    const int w = f.width_px;

    parallel_rows(f.height_px, rig_.render_threads, [&](int y) {
        std::uint16_t* out = f.cfa_dn.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
        const std::size_t base = static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
        std::uint64_t bad = 0;
        for (int x = 0; x < w; ++x) {
            float signal = 0.f;
            sim::Vec3f d;
            float rho;
            if (mapper.direction(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f, d, rho)) {
                const sim::Rgbf c = sim::pixel_radiance(k, mapper, mask, sun, x, y, d);
                const float* r = rows.row[static_cast<int>(sc.cfa.color(x, y))];
                signal = (r[0] * c.r + r[1] * c.g + r[2] * c.b) * lut_at(vig, n_lut, rho);
            }
            float v = signal;
            if (sc.noise)
                v += std::sqrt(std::max(0.f, v) / gain + dark_var_dn2 + read2) *
                     normal_from_counter(key, base + static_cast<std::size_t>(x));
            v += black;
            if (!(v == v) || std::isinf(signal)) {  // NaN or infinite radiance: flag, never cast
                ++bad;
                v = 0.f;
            }
            // Linear to the limit, then a soft shoulder (tanh, slope 1 at the knee) into the clip.
            if (v > linear) v = linear + knee * std::tanh((v - linear) / knee);
            v = std::round(v / step) * step;
            v = std::clamp(v, 0.f, white);
            out[x] = static_cast<std::uint16_t>(v);
        }
        bad_rows[static_cast<std::size_t>(y)] = bad;
    });
    sim::throw_if_nonfinite(bad_rows, "sim_nonfinite_signal", "raw");
    return f;
}

}  // namespace skyprobe
