// The rig's calibration: fisheye geometry, vignetting per aperture, the ND filter's colour matrix,
// the sensor's noise model and the absolute scale to cd/m². The simulator writes the true one;
// a real rig's is measured (README: "Calibrating a rig"). Stored as JSON.
#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace skyprobe {

using Matrix3 = std::array<double, 9>;  // row-major
using Rgb = std::array<double, 3>;

Rgb multiply(const Matrix3& m, const Rgb& v);
Matrix3 multiply(const Matrix3& a, const Matrix3& b);
Matrix3 invert(const Matrix3& m);  // throws std::domain_error when singular

// A direction in the sky: azimuth from north through east, elevation above the horizon.
struct SkyDirection {
    double azimuth_deg = 0.0;
    double elevation_deg = 90.0;
};
// Unit vector, x = east, y = north, z = up.
std::array<double, 3> to_unit_vector(const SkyDirection& d);
SkyDirection from_unit_vector(const std::array<double, 3>& v);
// Great-circle angle between two directions.
double angular_distance_deg(const SkyDirection& a, const SkyDirection& b);

struct FisheyeGeometry {
    // Equidistant projection: the distance from the centre is proportional to the zenith angle,
    // r = radius_px * zenith / 90°. Image top is azimuth `north_azimuth_deg`; looking up at the
    // sky, east is to the left of north (the camera points at the zenith).
    double center_x_px = 0.0;
    double center_y_px = 0.0;
    double radius_px = 0.0;  // the 90° (horizon) circle
    double north_azimuth_deg = 0.0;
};

// Relative transmission as a polynomial in normalised radius rho = r / radius_px:
// V(rho) = sum c_i rho^i, with V(0) = 1 by convention.
struct VignettingPolynomial {
    double f_number = 4.0;
    std::vector<double> coefficients{1.0};
    double evaluate(double rho) const;
};

// A sensor's noise at one ISO, measured from two flats and a dark at that ISO (docs/real-rig.md).
struct IsoNoise {
    int iso = 100;
    double gain_electrons_per_dn = 1.0;
    double read_noise_dn = 2.0;
};

// Variance of a raw sample (in DN², above black) is signal_dn / gain + read_noise_dn², with gain
// and read noise those of the frame's ISO (at_iso).
struct NoiseModel {
    double gain_electrons_per_dn = 1.0;  // at reference_iso
    double read_noise_dn = 2.0;          // at reference_iso
    int reference_iso = 100;
    std::vector<IsoNoise> per_iso{};  // measured ISOs (optional), ascending
    double variance_dn2(double signal_dn) const;
    // The model at `iso`: the measured entry, else the nearest measured ISO (reference_iso or a
    // per_iso entry, nearest in stops) with its gain scaled by that ISO / iso (the analogue gain
    // multiplies DN per electron) and its read noise in DN kept (a lower bound where the
    // pre-amplifier's read noise dominates: measure the ISOs the loop uses).
    NoiseModel at_iso(int iso) const;
};

struct Calibration {
    std::string id;
    int width_px = 0;
    int height_px = 0;
    FisheyeGeometry fisheye;
    std::vector<VignettingPolynomial> vignetting;  // one per calibrated aperture
    // Maps camera RGB seen through the ND filter back to camera RGB without it; includes the
    // filter's 1/transmission (so entries are ~1000 for a 3.0 ND).
    Matrix3 nd_correction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    double nd_transmission = 1.0;  // informational: the filter's nominal transmission
    // Camera raw RGB (DN per second at f/1, ISO 100, no vignetting, no ND) to linear Rec.709 RGB
    // whose luminance (luminance_weights · rgb) is in cd/m².
    Matrix3 camera_to_rgb_cd_m2{1, 0, 0, 0, 1, 0, 0, 0, 1};
    Rgb luminance_weights{0.2126, 0.7152, 0.0722};
    NoiseModel noise;
    // Optional horizon obstruction: minimum sky elevation per whole degree of azimuth (360 values).
    std::vector<double> horizon_min_elevation_deg;

    // Vignetting for an aperture: the calibrated one at that f-number, or interpolated in log(N)
    // between the two nearest (clamped at the ends). Throws when there is none.
    // (Named vignetting_at: a member function cannot share the name of the `vignetting` member.)
    double vignetting_at(double f_number, double rho) const;
    // Pixel (x, y), taken at its centre (x+0.5, y+0.5), to sky direction; empty outside the image
    // circle. Continuous coordinates put pixel (x, y) on [x, x+1) x [y, y+1), so
    // pixel_of_direction(*direction_of_pixel(x, y)) == {x + 0.5, y + 0.5}.
    std::optional<SkyDirection> direction_of_pixel(double x_px, double y_px) const;
    // Sky direction to image position (continuous pixel coordinates); empty below the horizon.
    std::optional<std::array<double, 2>> pixel_of_direction(const SkyDirection& d) const;
    // Inside the image circle and above the horizon mask.
    bool is_sky(const SkyDirection& d) const;
    // Solid angle of one pixel at normalised radius rho, steradians (equidistant projection).
    double pixel_solid_angle_sr(double rho) const;
    // Luminance in cd/m² of a calibrated linear RGB value.
    double luminance_cd_m2(const Rgb& rgb) const;

    // Throws std::invalid_argument naming the offending key.
    void validate() const;
};

Calibration calibration_from_json(const nlohmann::json& j);  // throws std::invalid_argument naming the key
nlohmann::json to_json(const Calibration& c);
Calibration load_calibration(const std::filesystem::path& path);  // errors name the file
void save_calibration(const Calibration& c, const std::filesystem::path& path);

}  // namespace skyprobe
