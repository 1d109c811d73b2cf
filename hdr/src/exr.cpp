// Probe files: OpenEXR, float32 (or checked half) RGB in cd/m² plus a float `validity` channel, ZIP
// compressed, with the capture's metadata in the header. Every OpenEXR/Iex exception is caught here
// and rethrown as ProbeFileError naming the file.

#include <Imath/half.h>
#include <OpenEXR/IexErrnoExc.h>
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfChromaticitiesAttribute.h>
#include <OpenEXR/ImfDoubleAttribute.h>
#include <OpenEXR/ImfFloatAttribute.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfIntAttribute.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStandardAttributes.h>
#include <OpenEXR/ImfStringAttribute.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/hdr/probe_json.hpp"

namespace skyprobe {

namespace {

constexpr double kHalfMax = 65504.0;
constexpr double kHalfMinNormal = 6.103515625e-05;
constexpr int kZipCompressionLevel = 1;

std::string ns_string(UtcTime t) { return std::to_string(t.time_since_epoch().count()); }
UtcTime from_ns_string(const std::string& s) { return UtcTime{Duration{std::stoll(s)}}; }

// OpenEXR's capDate: "YYYY:MM:DD HH:MM:SS", local time; we write UTC with utcOffset 0.
std::string cap_date(UtcTime t) {
    const auto day = std::chrono::floor<std::chrono::days>(t);
    const std::chrono::year_month_day ymd{day};
    const std::chrono::hh_mm_ss hms{std::chrono::floor<std::chrono::seconds>(t - day)};
    char buf[32];
    std::snprintf(buf, sizeof buf, "%04d:%02u:%02u %02d:%02d:%02d", static_cast<int>(ymd.year()),
                  static_cast<unsigned>(ymd.month()), static_cast<unsigned>(ymd.day()),
                  static_cast<int>(hms.hours().count()), static_cast<int>(hms.minutes().count()),
                  static_cast<int>(hms.seconds().count()));
    return buf;
}

void put_string(Imf::Header& h, const std::string& name, const std::string& value) {
    h.insert(name, Imf::StringAttribute(value));
}
void put_double(Imf::Header& h, const std::string& name, double value) { h.insert(name, Imf::DoubleAttribute(value)); }

nlohmann::json frames_json(const std::vector<FrameRecord>& frames) {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& f : frames) {
        nlohmann::json j = frame_json(f);
        // Exactly, for reading back: the ISO-8601 forms round to milliseconds.
        j["exposure_start_ns"] = ns_string(f.exposure_start);
        j["exposure_end_ns"] = ns_string(f.exposure_end);
        list.push_back(std::move(j));
    }
    return list;
}

Imf::Header make_header(const Probe& p) {
    Imf::Header h(p.width_px, p.height_px);
    h.compression() = Imf::ZIP_COMPRESSION;
    // zlib's fastest level: on float32 sky probes nearly the default level's size for less of the
    // write's CPU (bench/micro/merge_bench.cpp measures the write).
    h.zipCompressionLevel() = kZipCompressionLevel;
    const ProbeMetadata& m = p.metadata;
    Imf::addChromaticities(h, Imf::Chromaticities());  // Rec.709 primaries, D65
    Imf::addWhiteLuminance(h, 1.0f);                   // RGB (1,1,1) is 1 cd/m²: the pixels are absolute
    Imf::addCapDate(h, cap_date(m.capture_start));
    Imf::addUtcOffset(h, 0.0f);
    Imf::addLatitude(h, static_cast<float>(m.site.latitude_deg));
    Imf::addLongitude(h, static_cast<float>(m.site.longitude_deg));
    Imf::addAltitude(h, static_cast<float>(m.site.elevation_m));

    put_string(h, "skyprobe:units", "cd/m^2");
    put_string(h, "skyprobe:captureStart", format_iso8601_utc(m.capture_start));
    put_string(h, "skyprobe:captureEnd", format_iso8601_utc(m.capture_end));
    put_string(h, "skyprobe:captureStartNs", ns_string(m.capture_start));
    put_string(h, "skyprobe:captureEndNs", ns_string(m.capture_end));
    // The merge's motion references (probe.hpp): the sky as at the first, the sun as at the shortest frame.
    put_string(h, "skyprobe:skyReferenceTime", format_iso8601_utc(m.sky_reference_time));
    put_string(h, "skyprobe:sunReferenceTime", format_iso8601_utc(m.sun_reference_time));
    put_string(h, "skyprobe:skyReferenceTimeNs", ns_string(m.sky_reference_time));
    put_string(h, "skyprobe:sunReferenceTimeNs", ns_string(m.sun_reference_time));
    put_double(h, "skyprobe:site.latitude_deg", m.site.latitude_deg);
    put_double(h, "skyprobe:site.longitude_deg", m.site.longitude_deg);
    put_double(h, "skyprobe:site.elevation_m", m.site.elevation_m);
    put_string(h, "skyprobe:strategy", m.strategy);
    put_string(h, "skyprobe:calibrationId", m.calibration_id);
    put_string(h, "skyprobe:camera.backend", m.camera.backend);
    put_string(h, "skyprobe:camera.make", m.camera.make);
    put_string(h, "skyprobe:camera.model", m.camera.model);
    put_string(h, "skyprobe:camera.serial", m.camera.serial);
    put_string(h, "skyprobe:simulated", m.camera.simulated ? "true" : "false");
    put_double(h, "skyprobe:sun.azimuth_deg", m.sun.azimuth_deg);
    put_double(h, "skyprobe:sun.elevation_deg", m.sun.elevation_deg);
    put_double(h, "skyprobe:sun.apparent_elevation_deg", m.sun.apparent_elevation_deg);
    put_double(h, "skyprobe:sun.distance_au", m.sun.distance_au);
    put_string(h, "skyprobe:flags", nlohmann::json(m.flags).dump());
    put_string(h, "skyprobe:motionDroppedSamples", std::to_string(m.motion_dropped_samples));
    put_string(h, "skyprobe:softwareVersion", m.software_version);
    put_string(h, "skyprobe:frames", frames_json(m.frames).dump());
    if (m.planning) {
        put_string(h, "skyprobe:planning", planning_json(*m.planning).dump());
    }
    if (!m.products_json.empty()) put_string(h, "skyprobe:products", m.products_json);
    h.insert("skyprobe:frameCount", Imf::IntAttribute(static_cast<int>(m.frames.size())));
    for (std::size_t k = 0; k < m.frames.size(); ++k) {
        const std::string prefix = "skyprobe:frame." + std::to_string(k) + ".";
        put_double(h, prefix + "f_number", m.frames[k].settings.f_number);
        put_double(h, prefix + "shutter_s", m.frames[k].settings.shutter_s);
        h.insert(prefix + "iso", Imf::IntAttribute(m.frames[k].settings.iso));
    }
    put_double(h, "skyprobe:fisheye.center_x_px", p.fisheye.center_x_px);
    put_double(h, "skyprobe:fisheye.center_y_px", p.fisheye.center_y_px);
    put_double(h, "skyprobe:fisheye.radius_px", p.fisheye.radius_px);
    put_double(h, "skyprobe:fisheye.north_azimuth_deg", p.fisheye.north_azimuth_deg);
    put_double(h, "skyprobe:luminanceWeights.r", p.luminance_weights[0]);
    put_double(h, "skyprobe:luminanceWeights.g", p.luminance_weights[1]);
    put_double(h, "skyprobe:luminanceWeights.b", p.luminance_weights[2]);
    return h;
}

template <class A>
const A* find_attr(const Imf::Header& h, const std::string& name) {
    return h.findTypedAttribute<A>(name);
}

std::string get_string(const Imf::Header& h, const std::string& name, bool required = false) {
    if (const auto* a = find_attr<Imf::StringAttribute>(h, name)) {
        return a->value();
    }
    if (required) {
        throw std::runtime_error("missing header attribute " + name + " (not a skyprobe probe?)");
    }
    return {};
}
double get_double(const Imf::Header& h, const std::string& name, double fallback = 0.0) {
    if (const auto* a = find_attr<Imf::DoubleAttribute>(h, name)) {
        return a->value();
    }
    return fallback;
}

ProbeMetadata metadata_from_header(const Imf::Header& h) {
    ProbeMetadata m;
    const std::string units = get_string(h, "skyprobe:units", true);
    if (units != "cd/m^2") {
        throw std::runtime_error("skyprobe:units is '" + units + "', expected 'cd/m^2'");
    }
    m.capture_start = from_ns_string(get_string(h, "skyprobe:captureStartNs", true));
    m.capture_end = from_ns_string(get_string(h, "skyprobe:captureEndNs", true));
    // Exact from the nanosecond form, else the ISO form; probes written before these existed carry
    // neither and were scored at one instant: the capture's mid-point.
    auto reference_time = [&](const std::string& name) {
        if (const std::string ns = get_string(h, name + "Ns"); !ns.empty()) return from_ns_string(ns);
        if (const std::string iso = get_string(h, name); !iso.empty()) return parse_iso8601(iso);
        return m.capture_start + (m.capture_end - m.capture_start) / 2;
    };
    m.sky_reference_time = reference_time("skyprobe:skyReferenceTime");
    m.sun_reference_time = reference_time("skyprobe:sunReferenceTime");
    m.site.latitude_deg = get_double(h, "skyprobe:site.latitude_deg");
    m.site.longitude_deg = get_double(h, "skyprobe:site.longitude_deg");
    m.site.elevation_m = get_double(h, "skyprobe:site.elevation_m");
    m.strategy = get_string(h, "skyprobe:strategy");
    m.calibration_id = get_string(h, "skyprobe:calibrationId");
    m.camera.backend = get_string(h, "skyprobe:camera.backend");
    m.camera.make = get_string(h, "skyprobe:camera.make");
    m.camera.model = get_string(h, "skyprobe:camera.model");
    m.camera.serial = get_string(h, "skyprobe:camera.serial");
    m.camera.simulated = get_string(h, "skyprobe:simulated") == "true";
    m.sun.azimuth_deg = get_double(h, "skyprobe:sun.azimuth_deg");
    m.sun.elevation_deg = get_double(h, "skyprobe:sun.elevation_deg");
    m.sun.apparent_elevation_deg = get_double(h, "skyprobe:sun.apparent_elevation_deg");
    m.sun.distance_au = get_double(h, "skyprobe:sun.distance_au", 1.0);
    const std::string flags = get_string(h, "skyprobe:flags");
    if (!flags.empty()) {
        m.flags = nlohmann::json::parse(flags).get<std::vector<std::string>>();
    }
    const std::string dropped = get_string(h, "skyprobe:motionDroppedSamples");
    m.motion_dropped_samples = dropped.empty() ? 0 : std::stoull(dropped);
    m.software_version = get_string(h, "skyprobe:softwareVersion");
    if (const std::string planning = get_string(h, "skyprobe:planning"); !planning.empty()) {
        m.planning = planning_from_json(nlohmann::json::parse(planning));
    }
    m.products_json = get_string(h, "skyprobe:products");
    const std::string frames = get_string(h, "skyprobe:frames");
    if (!frames.empty()) {
        for (const auto& f : nlohmann::json::parse(frames)) {
            FrameRecord r;
            r.settings.f_number = f.at("f_number").get<double>();
            r.settings.shutter_s = f.at("shutter_s").get<double>();
            r.settings.iso = f.at("iso").get<int>();
            // Files written before the frame times took the API's names say start_ns and end_ns.
            const auto ns = [&f](const char* key, const char* earlier_key) {
                return from_ns_string((f.contains(key) ? f.at(key) : f.at(earlier_key)).get<std::string>());
            };
            r.exposure_start = ns("exposure_start_ns", "start_ns");
            r.exposure_end = ns("exposure_end_ns", "end_ns");
            r.saturated_sky_fraction = f.at("saturated_sky_fraction").get<double>();
            r.underexposed_sky_fraction = f.at("underexposed_sky_fraction").get<double>();
            r.reason = f.at("reason").get<std::string>();
            m.frames.push_back(std::move(r));
        }
    }
    return m;
}

// Chooses the power-of-two factor readers multiply the stored half values by, or explains why none fits.
double half_scale_for(const Probe& p, const std::filesystem::path& path, bool allow_scaled) {
    double max_v = 0.0;
    double min_nonzero = std::numeric_limits<double>::infinity();
    for (const float v : p.rgb_cd_m2) {
        const double a = std::abs(static_cast<double>(v));
        if (!std::isfinite(a)) {
            throw ProbeFileError("write_probe_exr: " + path.string() + ": the probe holds a non-finite value");
        }
        if (a > 0.0) {
            max_v = std::max(max_v, a);
            min_nonzero = std::min(min_nonzero, a);
        }
    }
    if (max_v == 0.0) {
        return 1.0;
    }
    const bool fits = max_v <= kHalfMax && min_nonzero >= kHalfMinNormal;
    if (fits) {
        return 1.0;
    }
    std::ostringstream range;
    range << "values span " << min_nonzero << " .. " << max_v << " cd/m^2";
    if (!allow_scaled) {
        throw ProbeFileError("write_probe_exr: " + path.string() + ": half output refused (half_range_exceeded): " +
                             range.str() + ", half holds " + std::to_string(kHalfMinNormal) + " .. 65504 without " +
                             "flushing to zero or overflowing; write float32 or allow a scale");
    }
    // stored = value / scale must lie in [kHalfMinNormal, kHalfMax].
    const double scale_lo = max_v / kHalfMax;
    const double scale_hi = min_nonzero / kHalfMinNormal;
    if (scale_lo > scale_hi) {
        throw ProbeFileError("write_probe_exr: " + path.string() + ": half output refused (half_range_exceeded): " +
                             range.str() + ", more than half's 30 stops even with a scale; write float32");
    }
    double scale = std::exp2(std::ceil(std::log2(scale_lo)));
    if (scale > scale_hi) {
        scale = scale_lo;  // no power of two fits: an exact-enough float factor
    }
    return scale;
}

}  // namespace

void write_probe_exr(const Probe& probe, const std::filesystem::path& path, ExrPixelType type, bool allow_scaled_half) {
    const std::size_t n = static_cast<std::size_t>(probe.width_px) * static_cast<std::size_t>(probe.height_px);
    if (probe.width_px <= 0 || probe.height_px <= 0 || probe.rgb_cd_m2.size() != 3 * n || probe.validity.size() != n) {
        throw ProbeFileError("write_probe_exr: " + path.string() + ": the probe is empty or its buffers disagree");
    }
    const bool use_half = type == ExrPixelType::half;
    const double scale = use_half ? half_scale_for(probe, path, allow_scaled_half) : 1.0;

    try {
        Imf::Header header = make_header(probe);
        header.insert("skyprobe:pixelType", Imf::StringAttribute(use_half ? "half" : "float32"));
        if (scale != 1.0) {
            header.insert("skyprobe:halfScale", Imf::DoubleAttribute(scale));
        }
        const Imf::PixelType pt = use_half ? Imf::HALF : Imf::FLOAT;
        header.channels().insert("R", Imf::Channel(pt));
        header.channels().insert("G", Imf::Channel(pt));
        header.channels().insert("B", Imf::Channel(pt));
        // The codes are small integers, exact in half, which writes faster than a float channel.
        header.channels().insert("validity", Imf::Channel(Imf::HALF));

        std::vector<Imath::half> validity(n);
        for (std::size_t i = 0; i < n; ++i) {
            validity[i] = Imath::half(static_cast<float>(probe.validity[i]));
        }
        std::vector<Imath::half> half_rgb;
        Imf::FrameBuffer fb;
        const std::size_t xs = use_half ? 3 * sizeof(Imath::half) : 3 * sizeof(float);
        const std::size_t ys = xs * static_cast<std::size_t>(probe.width_px);
        const char* base = nullptr;
        if (use_half) {
            half_rgb.resize(3 * n);
            for (std::size_t i = 0; i < 3 * n; ++i) {
                half_rgb[i] = Imath::half(static_cast<float>(probe.rgb_cd_m2[i] / scale));
            }
            base = reinterpret_cast<const char*>(half_rgb.data());
        } else {
            base = reinterpret_cast<const char*>(probe.rgb_cd_m2.data());
        }
        const std::size_t component = use_half ? sizeof(Imath::half) : sizeof(float);
        fb.insert("R", Imf::Slice(pt, const_cast<char*>(base), xs, ys));
        fb.insert("G", Imf::Slice(pt, const_cast<char*>(base + component), xs, ys));
        fb.insert("B", Imf::Slice(pt, const_cast<char*>(base + 2 * component), xs, ys));
        fb.insert("validity", Imf::Slice(Imf::HALF, reinterpret_cast<char*>(validity.data()), sizeof(Imath::half),
                                         sizeof(Imath::half) * static_cast<std::size_t>(probe.width_px)));
        replace_file_atomically(path, [&](const std::filesystem::path& temporary) {
            Imf::OutputFile out(temporary.c_str(), header);
            out.setFrameBuffer(fb);
            out.writePixels(probe.height_px);
        });
    } catch (const ProbeFileError&) {
        throw;
    } catch (const std::system_error& e) {
        // A full disk keeps its errno: the archive tells it from other failures by it.
        const int error = e.code().value();
        if (error == ENOSPC || error == EDQUOT || error == EFBIG)
            throw std::system_error(e.code(), "write_probe_exr: " + path.string() + ": " + e.what());
        throw ProbeFileError("write_probe_exr: " + path.string() + ": " + e.what());
    } catch (const Iex::EnospcExc& e) {
        throw std::system_error(ENOSPC, std::generic_category(), "write_probe_exr: " + path.string() + ": " + e.what());
    } catch (const Iex::EdquotExc& e) {
        throw std::system_error(EDQUOT, std::generic_category(), "write_probe_exr: " + path.string() + ": " + e.what());
    } catch (const std::exception& e) {
        throw ProbeFileError("write_probe_exr: " + path.string() + ": " + e.what());
    }
    spdlog::debug("event=probe_written path={} type={} half_scale={}", path.string(), use_half ? "half" : "float32",
                  scale);
}

Probe read_probe_exr(const std::filesystem::path& path) {
    try {
        Imf::InputFile in(path.c_str());
        const Imf::Header& h = in.header();
        Probe p;
        p.metadata = metadata_from_header(h);
        const Imath::Box2i dw = h.dataWindow();
        p.width_px = dw.max.x - dw.min.x + 1;
        p.height_px = dw.max.y - dw.min.y + 1;
        if (p.width_px <= 0 || p.height_px <= 0) {
            throw std::runtime_error("empty data window");
        }
        for (const char* name : {"R", "G", "B", "validity"}) {
            if (h.channels().findChannel(name) == nullptr) {
                throw std::runtime_error(std::string("missing channel ") + name);
            }
        }
        const std::size_t n = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
        p.rgb_cd_m2.assign(3 * n, 0.0f);
        std::vector<float> validity(n, static_cast<float>(Validity::outside_image));
        const std::ptrdiff_t xs = 3 * sizeof(float);
        const std::ptrdiff_t ys = xs * p.width_px;
        // OpenEXR addresses the buffer with absolute data-window coordinates.
        char* origin = reinterpret_cast<char*>(p.rgb_cd_m2.data()) - dw.min.x * xs - dw.min.y * ys;
        char* vorigin = reinterpret_cast<char*>(validity.data()) -
                        dw.min.x * static_cast<std::ptrdiff_t>(sizeof(float)) -
                        dw.min.y * static_cast<std::ptrdiff_t>(sizeof(float)) * p.width_px;
        Imf::FrameBuffer fb;
        fb.insert("R", Imf::Slice(Imf::FLOAT, origin, xs, ys));
        fb.insert("G", Imf::Slice(Imf::FLOAT, origin + sizeof(float), xs, ys));
        fb.insert("B", Imf::Slice(Imf::FLOAT, origin + 2 * sizeof(float), xs, ys));
        fb.insert("validity", Imf::Slice(Imf::FLOAT, vorigin, sizeof(float), sizeof(float) * p.width_px));
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
        if (const auto* s = find_attr<Imf::DoubleAttribute>(h, "skyprobe:halfScale")) {
            const double scale = s->value();
            if (!(scale > 0.0) || !std::isfinite(scale)) {
                throw std::runtime_error("skyprobe:halfScale is not a positive number");
            }
            for (auto& v : p.rgb_cd_m2) {
                v = static_cast<float>(v * scale);
            }
        }
        p.validity.resize(n);
        for (std::size_t i = 0; i < n; ++i) {
            const float v = validity[i];
            if (!(v >= 0.0f && v <= 3.0f) || v != std::floor(v)) {
                throw std::runtime_error("validity channel holds " + std::to_string(v) + ", not a Validity code");
            }
            p.validity[i] = static_cast<std::uint8_t>(v);
        }
        p.fisheye.center_x_px = get_double(h, "skyprobe:fisheye.center_x_px");
        p.fisheye.center_y_px = get_double(h, "skyprobe:fisheye.center_y_px");
        p.fisheye.radius_px = get_double(h, "skyprobe:fisheye.radius_px");
        p.fisheye.north_azimuth_deg = get_double(h, "skyprobe:fisheye.north_azimuth_deg");
        p.luminance_weights = {get_double(h, "skyprobe:luminanceWeights.r", 0.2126),
                               get_double(h, "skyprobe:luminanceWeights.g", 0.7152),
                               get_double(h, "skyprobe:luminanceWeights.b", 0.0722)};
        return p;
    } catch (const std::exception& e) {
        throw ProbeFileError("read_probe_exr: " + path.string() + ": " + e.what());
    }
}

ProbeMetadata read_probe_metadata(const std::filesystem::path& path) {
    try {
        Imf::InputFile in(path.c_str());
        return metadata_from_header(in.header());
    } catch (const std::exception& e) {
        throw ProbeFileError("read_probe_metadata: " + path.string() + ": " + e.what());
    }
}

}  // namespace skyprobe
