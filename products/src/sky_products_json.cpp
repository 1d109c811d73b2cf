// The one JSON form of the products (sky_products.hpp): each figure an object with its value and what
// limits it, grouped under the names the catalog and the CSV use (illuminance.ghi_lx, sun.visible, ...).
#include <cmath>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "skyprobe/products/sky_products.hpp"

namespace skyprobe {

namespace {

const nlohmann::json& member(const nlohmann::json& j, const char* key) {
    if (!j.is_object()) throw std::invalid_argument(std::string("products JSON: expected an object holding '") + key + "'");
    const auto it = j.find(key);
    if (it == j.end()) throw std::invalid_argument(std::string("products JSON: missing key '") + key + "'");
    return *it;
}

double number(const nlohmann::json& j, const char* key) {
    if (!j.is_number()) throw std::invalid_argument(std::string("products JSON: '") + key + "' must be a number");
    const double v = j.get<double>();
    if (!std::isfinite(v)) throw std::invalid_argument(std::string("products JSON: '") + key + "' is not finite");
    return v;
}

template <class T>
void limits_to_json(nlohmann::json& j, const Measured<T>& m) {
    if (m.value) {
        j["lower_bound"] = m.lower_bound;
    } else {
        j["value"] = nullptr;
        j["na"] = m.na_reason;
    }
}

template <class T, class Read>
void measured_from_json(const nlohmann::json& j, Measured<T>& m, Read read) {
    const nlohmann::json& value = member(j, "value");
    if (value.is_null()) {
        const nlohmann::json& na = member(j, "na");
        if (!na.is_string()) throw std::invalid_argument("products JSON: 'na' must be a string");
        m = Measured<T>::not_available(na.get<std::string>());
        return;
    }
    const nlohmann::json& lower = member(j, "lower_bound");
    if (!lower.is_boolean()) throw std::invalid_argument("products JSON: 'lower_bound' must be true or false");
    m = Measured<T>::of(read(value), lower.get<bool>());
}

template <class T>
T read_member(const nlohmann::json& j, const char* key) {
    try {
        return member(j, key).get<T>();
    } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(std::string(e.what()) + " (in '" + key + "')");
    }
}

}  // namespace

void to_json(nlohmann::json& j, const MeasuredValue& m) {
    j = nlohmann::json::object();
    if (m.value && !std::isfinite(*m.value)) {
        to_json(j, MeasuredValue::not_available("not finite"));
        return;
    }
    if (m.value) j["value"] = *m.value;
    limits_to_json(j, m);
}
void from_json(const nlohmann::json& j, MeasuredValue& m) {
    measured_from_json(j, m, [](const nlohmann::json& v) { return number(v, "value"); });
}

void to_json(nlohmann::json& j, const MeasuredRgb& m) {
    j = nlohmann::json::object();
    if (m.value) {
        for (double c : *m.value) {
            if (!std::isfinite(c)) {
                to_json(j, MeasuredRgb::not_available("not finite"));
                return;
            }
        }
        j["value"] = *m.value;
    }
    limits_to_json(j, m);
}
void from_json(const nlohmann::json& j, MeasuredRgb& m) {
    measured_from_json(j, m, [](const nlohmann::json& v) {
        if (!v.is_array() || v.size() != 3) throw std::invalid_argument("products JSON: 'value' must be [r, g, b]");
        return Rgb{number(v[0], "value"), number(v[1], "value"), number(v[2], "value")};
    });
}

void to_json(nlohmann::json& j, const MeasuredFlag& m) {
    j = nlohmann::json::object();
    if (m.value) j["value"] = *m.value;
    limits_to_json(j, m);
}
void from_json(const nlohmann::json& j, MeasuredFlag& m) {
    measured_from_json(j, m, [](const nlohmann::json& v) {
        if (!v.is_boolean()) throw std::invalid_argument("products JSON: 'value' must be true or false");
        return v.get<bool>();
    });
}

void to_json(nlohmann::json& j, const FacadeIlluminance& v) { j = {{"N", v.N}, {"E", v.E}, {"S", v.S}, {"W", v.W}}; }
void from_json(const nlohmann::json& j, FacadeIlluminance& v) {
    v.N = read_member<MeasuredValue>(j, "N");
    v.E = read_member<MeasuredValue>(j, "E");
    v.S = read_member<MeasuredValue>(j, "S");
    v.W = read_member<MeasuredValue>(j, "W");
}

void to_json(nlohmann::json& j, const IlluminanceProducts& v) {
    j = {{"ghi_lx", v.ghi_lx},
         {"dhi_lx", v.dhi_lx},
         {"dni_lx", v.dni_lx},
         {"dni_from_difference_lx", v.dni_from_difference_lx},
         {"dni_disagreement_fraction", v.dni_disagreement_fraction},
         {"vertical_lx", v.vertical_lx}};
}
void from_json(const nlohmann::json& j, IlluminanceProducts& v) {
    v.ghi_lx = read_member<MeasuredValue>(j, "ghi_lx");
    v.dhi_lx = read_member<MeasuredValue>(j, "dhi_lx");
    v.dni_lx = read_member<MeasuredValue>(j, "dni_lx");
    v.dni_from_difference_lx = read_member<MeasuredValue>(j, "dni_from_difference_lx");
    v.dni_disagreement_fraction = read_member<MeasuredValue>(j, "dni_disagreement_fraction");
    v.vertical_lx = read_member<FacadeIlluminance>(j, "vertical_lx");
}

void to_json(nlohmann::json& j, const SunProducts& v) {
    j = {{"azimuth_deg", v.azimuth_deg},
         {"elevation_deg", v.elevation_deg},
         {"illuminance_lx", v.illuminance_lx},
         {"solid_angle_sr", v.solid_angle_sr},
         {"rgb", v.rgb},
         {"ephemeris_offset_deg", v.ephemeris_offset_deg},
         {"visible", v.visible},
         {"direct_share", v.direct_share},
         {"ephemeris_azimuth_deg", v.ephemeris_azimuth_deg},
         {"ephemeris_elevation_deg", v.ephemeris_elevation_deg}};
}
void from_json(const nlohmann::json& j, SunProducts& v) {
    v.azimuth_deg = read_member<MeasuredValue>(j, "azimuth_deg");
    v.elevation_deg = read_member<MeasuredValue>(j, "elevation_deg");
    v.illuminance_lx = read_member<MeasuredValue>(j, "illuminance_lx");
    v.solid_angle_sr = read_member<MeasuredValue>(j, "solid_angle_sr");
    v.rgb = read_member<MeasuredRgb>(j, "rgb");
    v.ephemeris_offset_deg = read_member<MeasuredValue>(j, "ephemeris_offset_deg");
    v.visible = read_member<MeasuredFlag>(j, "visible");
    v.direct_share = read_member<MeasuredValue>(j, "direct_share");
    v.ephemeris_azimuth_deg = number(member(j, "ephemeris_azimuth_deg"), "ephemeris_azimuth_deg");
    v.ephemeris_elevation_deg = number(member(j, "ephemeris_elevation_deg"), "ephemeris_elevation_deg");
}

void to_json(nlohmann::json& j, const CloudProducts& v) { j = {{"fraction", v.fraction}}; }
void from_json(const nlohmann::json& j, CloudProducts& v) { v.fraction = read_member<MeasuredValue>(j, "fraction"); }

void to_json(nlohmann::json& j, const SkyProducts& v) {
    j = {{"illuminance", v.illuminance}, {"sun", v.sun}, {"clouds", v.clouds}};
}
void from_json(const nlohmann::json& j, SkyProducts& v) {
    v.illuminance = read_member<IlluminanceProducts>(j, "illuminance");
    v.sun = read_member<SunProducts>(j, "sun");
    v.clouds = read_member<CloudProducts>(j, "clouds");
}

}  // namespace skyprobe
