// What one probe answers: the sun as a directional light, daylight on the horizontal, the façades and
// the cone a pyrheliometer sees, and the share of the sky under cloud. Every figure carries what limits
// it: a lower bound when a pixel it integrates was saturated in every frame, or no value and the reason.
// The JSON form (to_json/from_json below) is the one serialisation of these types.
#pragma once

#include <array>
#include <optional>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/capture/calibration.hpp"

namespace skyprobe {

// One measured figure. JSON: {"value": number, "lower_bound": bool} or {"value": null, "na": "reason"}.
template <class T>
struct Measured {
    std::optional<T> value;
    bool lower_bound = false;  // a pixel it integrates was saturated in every frame: the truth is larger
    std::string na_reason;     // set exactly when value is empty: why there is none

    static Measured of(T v, bool is_lower_bound = false) { return {v, is_lower_bound, {}}; }
    static Measured not_available(std::string reason) { return {std::nullopt, false, std::move(reason)}; }
    bool operator==(const Measured&) const = default;
};
using MeasuredValue = Measured<double>;
using MeasuredRgb = Measured<Rgb>;
using MeasuredFlag = Measured<bool>;

// Vertical illuminance on the four façades: a vertical plane facing north, east, south, west (lux).
struct FacadeIlluminance {
    MeasuredValue N, E, S, W;
    bool operator==(const FacadeIlluminance&) const = default;
};

struct IlluminanceProducts {
    MeasuredValue ghi_lx;  // global horizontal: ∫ L cosθ dΩ over the sky
    MeasuredValue dhi_lx;  // diffuse horizontal: the same with the cone of kDirectConeHalfAngleDeg removed
    MeasuredValue dni_lx;  // direct normal as a pyrheliometer sees it: ∫ L dΩ over that cone
    MeasuredValue dni_from_difference_lx;     // (GH − DH) / sin(sun elevation)
    MeasuredValue dni_disagreement_fraction;  // (dni_from_difference_lx − dni_lx) / dni_lx
    FacadeIlluminance vertical_lx;            // sky part only (no ground reflection)
    bool operator==(const IlluminanceProducts&) const = default;
};

struct SunProducts {
    // The measured directional light (the paper's section 5): the energy-weighted centroid of the
    // disc-plus-circumsolar pixels and their energy at normal incidence.
    MeasuredValue azimuth_deg;
    MeasuredValue elevation_deg;
    MeasuredValue illuminance_lx;
    MeasuredValue solid_angle_sr;
    MeasuredRgb rgb;  // ∫ RGB dΩ of the same pixels (linear Rec.709, luminance in lux)
    // Angle between the measured light and the ephemeris: a calibration health figure.
    MeasuredValue ephemeris_offset_deg;
    MeasuredFlag visible;       // the disc shows: direct_share at least kSunVisibleShare, or saturated
    MeasuredValue direct_share;  // measured DNI over the clear-sky model's DNI at this air mass
    // The ephemeris at the probe's sun reference time (always known, also below the horizon).
    double ephemeris_azimuth_deg = 0.0;
    double ephemeris_elevation_deg = 0.0;
    bool operator==(const SunProducts&) const = default;
};

struct CloudProducts {
    // Solid-angle-weighted share of the sky (above the horizon mask) that the cloud mask calls cloud.
    MeasuredValue fraction;
    bool operator==(const CloudProducts&) const = default;
};

struct SkyProducts {
    IlluminanceProducts illuminance;
    SunProducts sun;
    CloudProducts clouds;
    bool operator==(const SkyProducts&) const = default;
};

// The pyrheliometer's cone: WMO's 5° full opening, the seed's 5° disc masked over the sun.
inline constexpr double kDirectConeHalfAngleDeg = 2.5;
// The sun counts as visible when at least this share of the clear-sky direct light reaches the camera
// (WMO's sunshine threshold, 120 W/m², is about this share of a clear sun high in the sky).
inline constexpr double kSunVisibleShare = 0.15;

void to_json(nlohmann::json& j, const MeasuredValue& m);
void from_json(const nlohmann::json& j, MeasuredValue& m);
void to_json(nlohmann::json& j, const MeasuredRgb& m);
void from_json(const nlohmann::json& j, MeasuredRgb& m);
void to_json(nlohmann::json& j, const MeasuredFlag& m);
void from_json(const nlohmann::json& j, MeasuredFlag& m);
void to_json(nlohmann::json& j, const FacadeIlluminance& v);
void from_json(const nlohmann::json& j, FacadeIlluminance& v);
void to_json(nlohmann::json& j, const IlluminanceProducts& v);
void from_json(const nlohmann::json& j, IlluminanceProducts& v);
void to_json(nlohmann::json& j, const SunProducts& v);
void from_json(const nlohmann::json& j, SunProducts& v);
void to_json(nlohmann::json& j, const CloudProducts& v);
void from_json(const nlohmann::json& j, CloudProducts& v);
// from_json throws std::invalid_argument naming the missing or mistyped key.
void to_json(nlohmann::json& j, const SkyProducts& v);
void from_json(const nlohmann::json& j, SkyProducts& v);

}  // namespace skyprobe
