// The simulated sky camera: a physically based procedural (or environment-map) sky seen through
// the rig's optics (equidistant fisheye, vignetting, chromatic 3.0 ND) by a Canon-1Ds-like sensor.
// Everything downstream is judged against its ground truth (render_truth, true_calibration).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/ephemeris.hpp"

namespace skyprobe {

enum class WeatherPreset { clear, hazy, scattered, broken, overcast };
const char* to_string(WeatherPreset preset);
// Throws std::invalid_argument naming the text and listing the presets.
WeatherPreset weather_preset_from_name(const std::string& name);

// An equirectangular (lat-long, 2:1) OpenEXR map of the sky: column 0 is azimuth 0 (north),
// azimuth grows to the right, row 0 is the zenith, the middle row the horizon. A map column of
// azimuth a appears at sky azimuth a + rotate_deg; pixel values times scale are cd/m² (linear RGB).
struct EnvironmentMapSource {
    std::filesystem::path path;
    double rotate_deg = 0.0;
    double scale = 1.0;
};

struct SceneConfig {
    Site site;
    WeatherPreset weather = WeatherPreset::clear;
    std::uint64_t seed = 1;
    std::optional<double> turbidity;  // empty: the preset's (clear 2.5, hazy 6, clouds 3, overcast 4)
    // Cloud-layer motion at cloud height, m/s (east, north). At 1500 m, 10 m/s is 0.38°/s at zenith.
    double wind_east_m_s = 7.0;
    double wind_north_m_s = 3.0;
    std::optional<EnvironmentMapSource> env_map;  // replaces the procedural sky entirely
    // Mean luminance of the sun's disc regardless of air mass and turbidity, e.g. to make a sun
    // too bright for the ND filter. Clouds still attenuate it.
    std::optional<double> sun_luminance_cd_m2;
    bool limb_darkening = true;
    // Accuracy tests only: evaluate the scene at this one instant whatever time is asked for, so the
    // sun and the clouds stand still across a bracket and every frame sees the same radiance as the
    // truth image. Empty (the default): the sky moves in real time, as it does on a roof (the sun
    // drifts about 0.5° during a 2-minute bracket). The camera's clock and timestamps are unaffected.
    std::optional<UtcTime> frozen_at;
};

struct SensorConfig {
    CfaPattern cfa = CfaPattern::rggb();
    int black_level_dn = 128;
    int white_level_dn = 16380;     // hard clip, reported in steps of quantisation_step_dn
    int linear_limit_dn = 12000;    // absolute value; above it the response compresses softly
    int quantisation_step_dn = 4;   // 12-bit data on a 0..16380 scale
    double gain_electrons_per_dn = 2.5;  // at ISO 100; scales as 100/ISO
    double read_noise_dn = 6.0;  // at ISO 100
    // The part of the read noise before the analogue gain, in electrons: in DN it grows with ISO
    // (read_noise_dn_at), while the part after the gain (the rest of read_noise_dn) stays.
    double read_noise_preamp_electrons = 3.0;
    // Read noise in DN at `iso`: sqrt(read_noise_dn² + (r_pre/g)²·((iso/100)² − 1)), g at ISO 100.
    double read_noise_dn_at(int iso) const;
    // Its shot noise only: the mean dark signal is in each frame's optical-black-clamped black level.
    double dark_current_electrons_per_s = 0.3;
    bool noise = true;  // off: the expected value, only quantised (noise-free accuracy tests)
    // Camera raw RGB from linear Rec.709 RGB (relative spectral response; white -> (0.70, 1, 0.78)).
    Matrix3 camera_from_rgb{0.70 * 0.80, 0.70 * 0.18, 0.70 * 0.02,  //
                            0.10,        0.85,        0.05,         //
                            0.78 * 0.02, 0.78 * 0.20, 0.78 * 0.78};
    // DN per (cd/m² · s) at f/1, ISO 100, no ND, per unit of camera_from_rgb (see simulated_camera.cpp
    // for the arithmetic that puts the high sun at ~7500 DN at f/16 1/8000 s behind the ND).
    double sensitivity_dn_per_cd_m2_s = 7450.0;
};

// Per frame: shutter lag before the exposure and transfer (download) after it.
struct TimingProfile {
    std::string name;
    double shutter_lag_s = 0.0;
    double transfer_s = 0.0;
    // Stumpfel et al.'s 1Ds on a 2004 laptop: Table 3.1's seven frames (1.35 s of exposure) in ~50 s.
    static TimingProfile paper();
    // A current body over USB 3 / Ethernet.
    static TimingProfile modern();
};

struct SimRigConfig {
    int width_px = 5616;
    int height_px = 3744;
    // Empty: centred, radius 0.49 * min(width, height) (a circular fisheye fully inside the frame).
    std::optional<FisheyeGeometry> fisheye;
    // V(rho) per aperture, stronger at f/4 than at f/16 as in the paper's Figure 3; other apertures
    // are interpolated by Calibration::vignetting_at.
    std::vector<VignettingPolynomial> vignetting{{4.0, {1.0, 0.0, -0.28, 0.0, -0.12}},
                                                 {16.0, {1.0, 0.0, -0.10, 0.0, -0.05}}};
    // The 3.0 ND filter: camera RGB through the filter from camera RGB without it. Red passes more
    // than blue (Kodak Wratten 3.0, the paper's Figure 5).
    Matrix3 nd_matrix{1.22e-3, 0.03e-3, 0.0, 0.02e-3, 1.00e-3, 0.02e-3, 0.0, 0.04e-3, 0.82e-3};
    double nd_transmission = 1e-3;
    std::vector<double> horizon_min_elevation_deg;  // empty or 360 values (per degree of azimuth)
    SensorConfig sensor;
    TimingProfile timing = TimingProfile::paper();
    int render_threads = 2;  // results are bit-identical for any thread count
    std::string serial = "SIM0001";

    // The default rig at another frame size, image circle scaled with it.
    static SimRigConfig with_size(int width_px, int height_px);
    FisheyeGeometry effective_fisheye() const;
};

// Linear Rec.709 RGB whose luminance is in cd/m², float32, interleaved, row-major; zero outside
// the image circle.
struct TruthImage {
    int width_px = 0;
    int height_px = 0;
    std::vector<float> rgb;
    Rgb at(int x, int y) const;
};
// Writes OpenEXR float32 RGB atomically; throws std::runtime_error naming the path.
void write_truth_exr(const TruthImage& image, const std::filesystem::path& path);

class SkyScene;

// The scene frozen at one instant (sun position, cloud advection); cheap to evaluate many times.
class SkySnapshot {
public:
    UtcTime time() const;
    const SunPosition& sun() const;
    // Point radiance arriving from a direction, linear Rec.709 RGB in cd/m² (sun disc included);
    // zero below the horizon.
    Rgb radiance_rgb_cd_m2(const SkyDirection& direction) const;
    // The same toward a unit vector (x east, y north, z up), without the angles' round trip.
    Rgb radiance_rgb_toward_cd_m2(const std::array<double, 3>& unit) const;
    double luminance_cd_m2(const SkyDirection& direction) const;
    double zenith_luminance_cd_m2() const;  // clear-sky model's zenith, before clouds
    // Cloud transmittance toward the centre of the sun (1 clear, ~0 behind a thick cloud).
    double sun_transmission() const;
    // Mean luminance of the unobstructed disc (after air mass).
    double sun_disc_luminance_cd_m2() const;

    struct Impl;
    explicit SkySnapshot(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
    const Impl& impl() const { return *impl_; }

private:
    std::shared_ptr<const Impl> impl_;
};

// The one scene implementation, used by the simulated camera, the PTP/IP emulator and the bench.
class SkyScene {
public:
    // Throws std::invalid_argument naming the cause (bad site, env map missing / not an EXR /
    // not 2:1 / non-finite or negative pixels).
    explicit SkyScene(SceneConfig config);
    ~SkyScene();
    SkyScene(SkyScene&&) noexcept;
    SkyScene& operator=(SkyScene&&) noexcept;

    const SceneConfig& config() const;
    double turbidity() const;
    double cloud_coverage() const;  // fraction of the cloud plane covered (0 clear/hazy)
    // The sun disc's extinction beta per RGB channel: its radiance is alpha * exp(-beta * m) in
    // the Kasten-Young air mass m of the apparent zenith angle (Lalonde et al. eqs. 4-5).
    Rgb sun_extinction_per_air_mass() const;
    SkySnapshot at(UtcTime t) const;

    struct Impl;
    const Impl& impl() const { return *impl_; }

private:
    std::unique_ptr<Impl> impl_;
};

// Renders `snapshot` in a calibration's fisheye geometry: each pixel is the radiance averaged over
// its footprint (the sun's disc is supersampled), zero outside the image circle.
TruthImage render_fisheye(const SkySnapshot& snapshot, const Calibration& calibration, int threads = 2);

// The scene's cloud mask in a calibration's fisheye geometry, one value per pixel: 1 where the line of
// sight's cloud optical depth at the pixel's centre reaches kTruthCloudMinOpticalDepth, 0 for clear sky
// (and for a scene without clouds), kTruthCloudNotSky outside the image circle and below the horizon
// mask. The truth cloud products are scored against.
inline constexpr double kTruthCloudMinOpticalDepth = 1.0;
inline constexpr std::uint8_t kTruthCloudNotSky = 255;
struct TruthCloudMask {
    int width_px = 0;
    int height_px = 0;
    std::vector<std::uint8_t> cloud;
};
TruthCloudMask render_cloud_mask(const SkySnapshot& snapshot, const Calibration& calibration, int threads = 2);
// Writes the mask as a grey float OpenEXR (R = G = B: 1 cloud, 0 clear, -1 not sky) atomically;
// throws std::runtime_error naming the path.
void write_cloud_mask_exr(const TruthCloudMask& mask, const std::filesystem::path& path);

class SimulatedCamera final : public Camera {
public:
    SimulatedCamera(SceneConfig scene, SimRigConfig rig, Clock& clock);
    ~SimulatedCamera() override;

    CameraIdentity identity() const override;
    CameraCapabilities capabilities() const override;
    // Waits shutter lag, meters when shutter_s is empty (Av, centre-weighted average), exposes,
    // waits the transfer time, all on the injected clock. Unsupported settings throw
    // CameraError(unsupported) listing the valid values.
    RawFrame capture(const CaptureRequest& request) override;

    // The pure parts, without waiting: the shutter the Av meter would pick at `t`, and the frame a
    // given exposure produces (deterministic in seed, settings and times).
    double meter_shutter_s(double f_number, int iso, UtcTime t) const;
    RawFrame render_frame(const ExposureSettings& settings, UtcTime exposure_start, UtcTime exposure_end) const;

    Calibration true_calibration() const;
    // The truth of a frame is render_truth(scene_time(frame)).
    TruthImage render_truth(UtcTime t) const;
    TruthCloudMask render_truth_cloud_mask(UtcTime t) const;
    static UtcTime scene_time(const RawFrame& frame);

    const SkyScene& scene() const { return scene_; }
    const SimRigConfig& rig() const { return rig_; }

private:
    void validate(const CaptureRequest& request) const;

    SkyScene scene_;
    SimRigConfig rig_;
    Clock& clock_;
    Calibration calibration_;
    CameraCapabilities caps_;
};

}  // namespace skyprobe
