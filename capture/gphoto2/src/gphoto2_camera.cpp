#include "skyprobe/capture/gphoto2_camera.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <algorithm>
#include <cctype>
#include <cmath>

#include <cerrno>
#include <cstdlib>
#include <map>

#include <spdlog/spdlog.h>

#include "gphoto2_internal.hpp"
#include "skyprobe/capture/camera_port.hpp"
#include "skyprobe/capture/raw_io.hpp"
#include "skyprobe/capture/recovery.hpp"

namespace skyprobe {

namespace {

// LibRaw hands the raw's EXIF ExposureTime and FNumber over as float, so 1/30 s (PTP's 0.0333 s)
// comes back as 0.033300001. The camera's listed value is what it used: restore it where the two
// agree to float precision, so a frame's settings are exactly one of the camera's choices.
double listed_value(const std::vector<double>& listed, double decoded) {
    for (const double v : listed) {
        if (std::abs(v - decoded) <= 1e-6 * v) return v;
    }
    return decoded;
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// Which widget holds which control, per family. Empty names: the camera has no such control.
struct WidgetMap {
    std::string aperture;
    std::string shutter;
    std::string iso;
    std::string program;
    std::string metering;
    std::string capture_target;
    std::string image_format;
};

WidgetMap widgets_for(Gphoto2Family family) {
    switch (family) {
        case Gphoto2Family::canon_eos:
            return {"aperture", "shutterspeed", "iso", "autoexposuremode", "", "capturetarget", "imageformat"};
        case Gphoto2Family::nikon:
            return {"f-number",          "shutterspeed",  "iso",         "expprogram",
                    "exposuremetermode", "capturetarget", "imagequality"};
        case Gphoto2Family::generic_ptp:
            break;
    }
    return {"f-number", "shutterspeed", "iso", "expprogram", "exposuremetermode", "", ""};
}

template <typename T>
struct Choice {
    T value;
    std::string text;  // exactly as the camera lists it: what is written back
};

// A config tree read once at open; freed with the object.
class ConfigTree {
public:
    ConfigTree(::Camera* camera, GPContext* context) {
        check_gphoto2(gp_camera_get_config(camera, &root_, context), "gp_camera_get_config");
    }
    ~ConfigTree() {
        if (root_) gp_widget_free(root_);
    }
    ConfigTree(const ConfigTree&) = delete;
    ConfigTree& operator=(const ConfigTree&) = delete;

    CameraWidget* find(const std::string& name) const {
        CameraWidget* w = nullptr;
        if (name.empty() || gp_widget_get_child_by_name(root_, name.c_str(), &w) < GP_OK) return nullptr;
        return w;
    }
    std::string text(const std::string& name) const {
        CameraWidget* w = find(name);
        const char* value = nullptr;
        if (!w || gp_widget_get_value(w, &value) < GP_OK || !value) return "";
        return value;
    }

private:
    CameraWidget* root_ = nullptr;
};

std::vector<std::string> choices_of(CameraWidget* w) {
    std::vector<std::string> out;
    if (!w) return out;
    CameraWidgetType type;
    if (gp_widget_get_type(w, &type) < GP_OK || (type != GP_WIDGET_RADIO && type != GP_WIDGET_MENU)) return out;
    const int n = gp_widget_count_choices(w);
    for (int i = 0; i < n; ++i) {
        const char* c = nullptr;
        if (gp_widget_get_choice(w, i, &c) >= GP_OK && c) out.emplace_back(c);
    }
    return out;
}

template <typename T, typename Parse>
std::vector<Choice<T>> parse_choices(CameraWidget* w, Parse parse) {
    std::vector<Choice<T>> out;
    for (const auto& text : choices_of(w)) {
        if (const auto v = parse(text)) {
            const bool dup = std::any_of(out.begin(), out.end(), [&](const auto& c) { return c.value == *v; });
            if (!dup) out.push_back({*v, text});
        }
    }
    std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.value < b.value; });
    return out;
}

double stops_between(double a, double b) { return std::abs(std::log2(a / b)); }

template <typename T>
const Choice<T>* find_choice(const std::vector<Choice<T>>& choices, T value) {
    for (const auto& c : choices) {
        if (stops_between(static_cast<double>(c.value), static_cast<double>(value)) < 1e-6) return &c;
    }
    return nullptr;
}

template <typename T>
std::string list_values(const std::vector<Choice<T>>& choices) {
    std::string s;
    for (const auto& c : choices) s += (s.empty() ? "" : ", ") + c.text;
    return s;
}

}  // namespace

struct Gphoto2Camera::Impl {
    Gphoto2Context& context;
    Gphoto2Options options;
    Clock& clock;
    ::Camera* camera = nullptr;
    std::string port;
    std::string model;
    Gphoto2Family family = Gphoto2Family::generic_ptp;
    WidgetMap widgets;
    std::vector<Choice<double>> shutters;
    std::vector<Choice<double>> apertures;
    std::vector<Choice<int>> isos;
    std::string program_manual;  // choice texts; empty when the camera has none (or it is read-only)
    std::string program_av;
    CameraIdentity ident;
    CameraCapabilities caps;
    bool metered_in_software = false;
    bool capped = false;
    // The last Av frame went past the caller's longest shutter: the sky is that dim, so capped
    // Av requests take the manual frame at the cap directly until it shows the sky brighter.
    bool av_beyond_cap = false;
    // Widget values the camera holds because we wrote them: rewriting one is two PTP round trips
    // per widget per frame for nothing. Cleared on any failure; the raw's EXIF check catches a
    // camera whose dial was turned behind our back (then every widget is rewritten once).
    std::map<std::string, std::string> held;
    Gphoto2FrameTiming timing;
    std::mutex mutex;  // one capture at a time

    Impl(Gphoto2Context& c, Gphoto2Options o, Clock& k) : context(c), options(std::move(o)), clock(k) {}

    GPContext* gp() { return context.impl().context; }

    ~Impl() { close(); }

    void close() {
        if (!camera) return;
        gp_camera_exit(camera, gp());
        gp_camera_unref(camera);
        camera = nullptr;
        keep_stdin_occupied();
    }

    // libgphoto2 2.5.30's PTP/IP disconnect also closes its unused `jpgfd`, which is 0: it closes
    // standard input. The next socket anyone opens then gets fd 0, and the next disconnect closes
    // that live socket. Parking /dev/null on fd 0 again keeps those stray closes harmless.
    static void keep_stdin_occupied() {
        if (::fcntl(0, F_GETFD) == -1 && errno == EBADF) {
            const int fd = ::open("/dev/null", O_RDONLY);
            if (fd > 0) ::close(fd);  // someone else took 0 meanwhile; nothing more to do
        }
    }

    // --- opening ----------------------------------------------------------------------------

    void resolve_port_and_model() {
        port = options.port;
        model = options.model;
        const bool is_auto = port.empty() || port == "auto";
        CameraPort parsed;
        try {
            if (!is_auto) parsed = parse_camera_port(port);
        } catch (const std::invalid_argument& e) {
            throw CameraError(CameraError::Kind::unsupported, e.what());
        }
        if (parsed.kind == CameraPort::Kind::ptpip) {
            if (model.empty()) model = "PTP/IP Camera";
            return;
        }
        if (!is_auto && !model.empty()) return;
        const auto detected = context.autodetect();
        for (const auto& d : detected) {
            const bool port_ok = is_auto || d.port == port;
            const bool model_ok = model.empty() || d.model == model;
            if (port_ok && model_ok) {
                port = d.port;
                model = d.model;
                return;
            }
        }
        throw CameraError(CameraError::Kind::disconnected,
                          "no camera found at " + (is_auto ? std::string("any port") : port) +
                              (model.empty() ? "" : " with model '" + model + "'") + " (" +
                              std::to_string(detected.size()) +
                              " detected); is it on and connected? `gphoto2 --auto-detect` lists what libgphoto2 sees");
    }

    void open() {
        resolve_port_and_model();
        auto& lists = context.impl();
        std::lock_guard lock(lists.mutex);
        check_gphoto2(gp_camera_new(&camera), "gp_camera_new");
        const int model_index = gp_abilities_list_lookup_model(lists.abilities, model.c_str());
        if (model_index < GP_OK) {
            throw CameraError(CameraError::Kind::unsupported, "libgphoto2 knows no camera model '" + model + "'");
        }
        CameraAbilities abilities;
        check_gphoto2(gp_abilities_list_get_abilities(lists.abilities, model_index, &abilities), "get abilities");
        check_gphoto2(gp_camera_set_abilities(camera, abilities), "gp_camera_set_abilities");
        const int port_index = gp_port_info_list_lookup_path(lists.ports, port.c_str());
        if (port_index < GP_OK) throw_gphoto2_error(port_index, "no libgphoto2 port '" + port + "'");
        GPPortInfo info;
        check_gphoto2(gp_port_info_list_get_info(lists.ports, port_index, &info), "gp_port_info_list_get_info");
        check_gphoto2(gp_camera_set_port_info(camera, info), "gp_camera_set_port_info");
        check_gphoto2(gp_camera_init(camera, gp()), "opening camera '" + model + "' at " + port);
    }

    void inspect() {
        const ConfigTree tree(camera, gp());
        const std::string manufacturer = tree.text("manufacturer");
        if (tree.find("eosremoterelease") || lower(manufacturer).find("canon") != std::string::npos) {
            family = Gphoto2Family::canon_eos;
        } else if (lower(manufacturer).find("nikon") != std::string::npos) {
            family = Gphoto2Family::nikon;
        } else {
            family = Gphoto2Family::generic_ptp;
        }
        widgets = widgets_for(family);
        // Some Nikons list exposure programs only under the generic name and vice versa.
        if (!tree.find(widgets.program)) widgets.program = tree.find("expprogram") ? "expprogram" : "";
        if (!tree.find(widgets.metering)) widgets.metering.clear();

        shutters = parse_choices<double>(tree.find(widgets.shutter), parse_shutter_choice);
        apertures = parse_choices<double>(tree.find(widgets.aperture), parse_aperture_choice);
        isos = parse_choices<int>(tree.find(widgets.iso), parse_iso_choice);
        if (shutters.empty() || apertures.empty() || isos.empty()) {
            throw CameraError(CameraError::Kind::unsupported,
                              "camera '" + model + "' at " + port + " lists no usable " +
                                  (shutters.empty()    ? "shutter speeds (widget " + widgets.shutter + ")"
                                   : apertures.empty() ? "apertures (widget " + widgets.aperture + ")"
                                                       : "ISO values (widget " + widgets.iso + ")") +
                                  "; is a lens attached and the camera in manual mode?");
        }
        find_program_choices(tree.find(widgets.program));

        ident.backend = "gphoto2";
        ident.make = manufacturer;
        ident.model = tree.text("cameramodel").empty() ? model : tree.text("cameramodel");
        ident.serial = tree.text("serialnumber");
        ident.simulated = false;
        caps.shutter_speeds_s.clear();
        caps.f_numbers.clear();
        caps.isos.clear();
        for (const auto& c : shutters) caps.shutter_speeds_s.push_back(c.value);
        for (const auto& c : apertures) caps.f_numbers.push_back(c.value);
        for (const auto& c : isos) caps.isos.push_back(c.value);
        caps.aperture_priority = !program_av.empty();
        spdlog::info(
            "event=camera_opened backend=gphoto2 port={} model=\"{}\" family={} shutters={} apertures={} isos={} "
            "aperture_priority={}",
            port, ident.model, to_string(family), shutters.size(), apertures.size(), isos.size(),
            caps.aperture_priority);
    }

    void find_program_choices(CameraWidget* w) {
        program_manual.clear();
        program_av.clear();
        int readonly = 0;
        if (!w || gp_widget_get_readonly(w, &readonly) < GP_OK || readonly) return;
        for (const auto& c : choices_of(w)) {
            const std::string l = lower(c);
            if (l == "m" || l == "manual") program_manual = c;
            if (l == "a" || l == "av" || l == "aperture priority") program_av = c;
        }
    }

    // Raw files, kept in the camera's RAM rather than on the card, where the camera allows it.
    void prefer_raw_to_ram() {
        const auto pick = [&](const std::string& name, auto accept) {
            if (name.empty()) return;
            CameraWidget* w = nullptr;
            if (gp_camera_get_single_config(camera, name.c_str(), &w, gp()) < GP_OK) return;
            for (const auto& c : choices_of(w)) {
                if (accept(lower(c))) {
                    try {
                        set_widget(name, c);
                        spdlog::info("event=camera_setup widget={} value=\"{}\"", name, c);
                    } catch (const CameraError& e) {
                        spdlog::warn("event=camera_setup_failed widget={} value=\"{}\" error=\"{}\"", name, c,
                                     e.what());
                    }
                    break;
                }
            }
            gp_widget_free(w);
        };
        pick(widgets.capture_target, [](const std::string& c) { return c.find("ram") != std::string::npos; });
        pick(widgets.image_format, [](const std::string& c) {
            return c == "raw" || c == "nef (raw)" ||
                   (c.find("raw") != std::string::npos && c.find('+') == std::string::npos);
        });
    }

    // --- controls -----------------------------------------------------------------------------

    void set_widget(const std::string& name, const std::string& value) {
        CameraWidget* w = nullptr;
        check_gphoto2(gp_camera_get_single_config(camera, name.c_str(), &w, gp()), "reading widget " + name);
        int rc = gp_widget_set_value(w, value.c_str());
        if (rc >= GP_OK) rc = gp_camera_set_single_config(camera, name.c_str(), w, gp());
        gp_widget_free(w);
        if (rc >= GP_OK) return;
        const auto kind = gphoto2_error_kind(rc);
        if (kind == CameraError::Kind::disconnected || kind == CameraError::Kind::timeout ||
            kind == CameraError::Kind::busy) {
            throw_gphoto2_error(rc, "setting " + name + "=" + value);
        }
        throw CameraError(CameraError::Kind::setting_rejected,
                          "camera at " + port + " refused " + name + "=\"" + value + "\": " + gp_result_as_string(rc));
    }

    template <typename T>
    const Choice<T>& require_choice(const std::vector<Choice<T>>& choices, T value, const char* what) {
        if (const auto* c = find_choice(choices, value)) return *c;
        throw CameraError(CameraError::Kind::unsupported, std::string("the camera at ") + port + " has no " + what +
                                                              " " + std::to_string(value) +
                                                              "; it offers: " + list_values(choices));
    }

    // --- capture ------------------------------------------------------------------------------

    double clock_s(double real_s) const { return real_s / clock.real_seconds_per_clock_second(); }
    double real_seconds_since(UtcTime t0) const {
        return duration_to_seconds(clock.now() - t0) * clock.real_seconds_per_clock_second();
    }

    // Writes a widget unless the camera already holds that value from our last write.
    void apply_widget(const std::string& name, const std::string& value) {
        const auto it = held.find(name);
        if (it != held.end() && it->second == value) {
            ++timing.widgets_unchanged;
            return;
        }
        held.erase(name);
        set_widget(name, value);
        held[name] = value;
        ++timing.widgets_written;
    }

    struct Captured {
        RawFrame frame;
        std::string file;
    };

    // Trigger, wait for ObjectAdded and CaptureComplete with our own deadline, download, delete.
    Captured trigger_and_download(double expected_exposure_s) {
        const double deadline_real_s = 2.0 * expected_exposure_s + options.transfer_budget_s;
        const UtcTime start = clock.now();
        const UtcTime deadline = start + seconds_to_duration(clock_s(deadline_real_s));
        check_gphoto2(gp_camera_trigger_capture(camera, gp()), "triggering a capture at " + port);
        timing.trigger_s = real_seconds_since(start);
        const UtcTime wait_start = clock.now();

        std::optional<CameraFilePath> added;
        bool complete = false;
        while (!(added && complete)) {
            CameraEventType type = GP_EVENT_UNKNOWN;
            void* data = nullptr;
            const int rc = gp_camera_wait_for_event(camera, 10, &type, &data, gp());
            if (rc < GP_OK) {
                std::free(data);
                throw_gphoto2_error(rc, "waiting for the capture at " + port);
            }
            if (type == GP_EVENT_FILE_ADDED && data) {
                added = *static_cast<CameraFilePath*>(data);
            } else if (type == GP_EVENT_CAPTURE_COMPLETE) {
                complete = true;
            }
            std::free(data);
            if (added && complete) break;
            if (clock.now() >= deadline) {
                if (added) delete_file(*added);
                throw CameraError(CameraError::Kind::timeout,
                                  "camera at " + port + " did not " +
                                      (added ? std::string("report the capture complete") : "deliver the frame") +
                                      " within " + std::to_string(deadline_real_s) + " s");
            }
            if (type == GP_EVENT_TIMEOUT) clock.sleep_for(seconds_to_duration(clock_s(options.event_poll_s)));
        }
        timing.wait_s = real_seconds_since(wait_start);
        Captured out;
        out.file = std::string(added->folder) + (std::string(added->folder).ends_with("/") ? "" : "/") + added->name;
        UtcTime step = clock.now();
        const std::vector<unsigned char>& bytes = download(*added);
        timing.download_s = real_seconds_since(step);
        step = clock.now();
        delete_file(*added);
        timing.delete_s = real_seconds_since(step);
        step = clock.now();
        try {
            out.frame = decode_raw(bytes, port + out.file);
        } catch (const std::exception& e) {
            throw CameraError(CameraError::Kind::decode,
                              std::string("cannot decode ") + out.file + " from " + port + ": " + e.what());
        }
        timing.decode_s = real_seconds_since(step);
        out.frame.exposure_start = start;
        out.frame.exposure_end = start + seconds_to_duration(out.frame.settings.shutter_s);
        out.frame.camera = ident;
        return out;
    }

    // Reused from frame to frame: a fresh multi-megabyte buffer per frame is page faults.
    std::vector<unsigned char> download_buffer;

    const std::vector<unsigned char>& download(const CameraFilePath& path) {
        CameraFile* file = nullptr;
        check_gphoto2(gp_file_new(&file), "gp_file_new");
        const int rc = gp_camera_file_get(camera, path.folder, path.name, GP_FILE_TYPE_NORMAL, file, gp());
        if (rc < GP_OK) {
            gp_file_unref(file);
            throw_gphoto2_error(rc, std::string("downloading ") + path.folder + "/" + path.name + " from " + port);
        }
        const char* data = nullptr;
        unsigned long size = 0;
        gp_file_get_data_and_size(file, &data, &size);
        download_buffer.assign(reinterpret_cast<const unsigned char*>(data),
                               reinterpret_cast<const unsigned char*>(data) + size);
        gp_file_unref(file);
        return download_buffer;
    }

    void delete_file(const CameraFilePath& path) {
        const int rc = gp_camera_file_delete(camera, path.folder, path.name, gp());
        if (rc < GP_OK) {
            spdlog::warn("event=camera_delete_failed port={} file={}/{} error=\"{}\"", port, path.folder, path.name,
                         gp_result_as_string(rc));
        }
    }

    // A camera that ignored a setting is an error, not a silently wrong exposure.
    void verify(const RawFrame& frame, const std::string& file, double f_number, std::optional<double> shutter_s,
                int iso) const {
        const auto check = [&](const char* what, double used, double asked, double stops_per_ratio) {
            if (!(used > 0.0) || stops_per_ratio * stops_between(used, asked) > options.setting_tolerance_stops) {
                throw CameraError(CameraError::Kind::setting_rejected,
                                  std::string("camera at ") + port + " took " + file + " at " + what + " " +
                                      std::to_string(used) + " but " + std::to_string(asked) +
                                      " was requested (from the raw's EXIF)");
            }
        };
        check("f-number", frame.settings.f_number, f_number, 2.0);  // stops go with N^2
        check("ISO", static_cast<double>(frame.settings.iso), static_cast<double>(iso), 1.0);
        if (shutter_s) check("shutter (s)", frame.settings.shutter_s, *shutter_s, 1.0);
    }

    Captured trigger_at(double f_number, std::optional<double> shutter_s, int iso) {
        const auto& f = require_choice(apertures, f_number, "aperture");
        const auto& i = require_choice(isos, iso, "ISO");
        timing = {};
        const UtcTime start = clock.now();
        if (shutter_s) {
            const auto& s = require_choice(shutters, *shutter_s, "shutter speed");
            if (!program_manual.empty()) apply_widget(widgets.program, program_manual);
            apply_widget(widgets.shutter, s.text);
        } else {
            apply_widget(widgets.program, program_av);
            held.erase(widgets.shutter);  // in Av the camera sets the shutter itself
        }
        apply_widget(widgets.aperture, f.text);
        apply_widget(widgets.iso, i.text);
        timing.settings_s = real_seconds_since(start);
        return trigger_and_download(shutter_s.value_or(caps.shutter_speeds_s.back()));
    }

    RawFrame capture_at(double f_number, std::optional<double> shutter_s, int iso) {
        try {
            return capture_verified(f_number, shutter_s, iso);
        } catch (...) {
            held.clear();  // after any failure nothing is known about what the camera holds
            throw;
        }
    }

    RawFrame capture_verified(double f_number, std::optional<double> shutter_s, int iso) {
        Captured c = trigger_at(f_number, shutter_s, iso);
        try {
            verify(c.frame, c.file, f_number, shutter_s, iso);
        } catch (const CameraError& e) {
            if (timing.widgets_unchanged == 0) throw;
            // Some widgets were not rewritten: the camera may have been changed behind our back.
            spdlog::warn("event=camera_settings_drifted port={} error=\"{}\" action=rewrite_all", port, e.what());
            held.clear();
            c = trigger_at(f_number, shutter_s, iso);
            verify(c.frame, c.file, f_number, shutter_s, iso);
        }
        c.frame.settings.shutter_s = listed_value(caps.shutter_speeds_s, c.frame.settings.shutter_s);
        c.frame.settings.f_number = listed_value(caps.f_numbers, c.frame.settings.f_number);
        if (caps.width_px > 0 && (c.frame.width_px != caps.width_px || c.frame.height_px != caps.height_px)) {
            throw CameraError(CameraError::Kind::protocol,
                              "camera at " + port + " delivered a " + std::to_string(c.frame.width_px) + "x" +
                                  std::to_string(c.frame.height_px) + " frame, " + std::to_string(caps.width_px) + "x" +
                                  std::to_string(caps.height_px) +
                                  " expected (check the raw quality setting against the calibration)");
        }
        caps.width_px = c.frame.width_px;
        caps.height_px = c.frame.height_px;
        spdlog::debug(
            "event=camera_frame port={} file={} f_number={} shutter_s={} iso={} settings_ms={:.2f} trigger_ms={:.2f} "
            "wait_ms={:.2f} download_ms={:.2f} delete_ms={:.2f} decode_ms={:.2f} widgets_written={} "
            "widgets_unchanged={}",
            port, c.file, c.frame.settings.f_number, c.frame.settings.shutter_s, c.frame.settings.iso,
            1e3 * timing.settings_s, 1e3 * timing.trigger_s, 1e3 * timing.wait_s, 1e3 * timing.download_s,
            1e3 * timing.delete_s, 1e3 * timing.decode_s, timing.widgets_written, timing.widgets_unchanged);
        return std::move(c.frame);
    }

    // The longest listed shutter not beyond `cap_s` (the shortest one when all are beyond it).
    double longest_shutter_within(std::optional<double> cap_s) const {
        if (!cap_s) return caps.shutter_speeds_s.back();
        double best = caps.shutter_speeds_s.front();
        for (const double s : caps.shutter_speeds_s) {
            if (s <= *cap_s * (1.0 + 1e-9)) best = s;
        }
        return best;
    }

    bool at_least_metering_target(const RawFrame& frame) const {
        const double range = frame.white_level_dn - frame.black_level_dn;
        return frame.mean_dn_above_black() >= options.metering_target_fraction * range;
    }

    // Aperture priority with a longest shutter; see the header for the policy.
    RawFrame capture_av_capped(double f_number, int iso, double cap_s) {
        const double within = longest_shutter_within(cap_s);
        if (av_beyond_cap) {
            RawFrame at_cap = capture_at(f_number, within, iso);
            if (!at_least_metering_target(at_cap)) {
                capped = true;
                return at_cap;
            }
            av_beyond_cap = false;  // bright enough now: the camera's meter picks a shorter shutter
            spdlog::info("event=av_metering_resumed port={} cap_s={} shutter_s={}", port, cap_s, within);
        }
        RawFrame av = capture_at(f_number, std::nullopt, iso);
        if (av.settings.shutter_s <= cap_s * (1.0 + 1e-3)) return av;
        spdlog::info("event=av_shutter_capped port={} metered_shutter_s={} cap_s={} shutter_s={}", port,
                     av.settings.shutter_s, cap_s, within);
        av_beyond_cap = true;
        capped = true;
        return capture_at(f_number, within, iso);
    }

    // No Av mode: test frames at the camera's own speeds, scaled towards a mid-grey mean, never
    // beyond the caller's longest shutter.
    RawFrame meter_in_software(double f_number, int iso, std::optional<double> cap_s) {
        const double longest = longest_shutter_within(cap_s);
        double shutter = std::min(caps.shutter_speeds_s[caps.shutter_speeds_s.size() / 2], longest);
        RawFrame frame;
        for (int n = 0; n < std::max(1, options.metering_max_test_frames); ++n) {
            frame = capture_at(f_number, shutter, iso);
            const double range = frame.white_level_dn - frame.black_level_dn;
            const double mean = frame.mean_dn_above_black();
            // A black frame says nothing about how much longer to go: try 16x (4 stops).
            const double ratio = mean > 0.0 ? options.metering_target_fraction * range / mean : 16.0;
            const double next = std::min(snap_shutter(caps, shutter * ratio).value, longest);
            spdlog::debug("event=software_metering test_frame={} shutter_s={} mean_dn={} next_shutter_s={}", n + 1,
                          shutter, mean, next);
            if (stops_between(next, shutter) < 1e-6) return frame;
            shutter = next;
        }
        return capture_at(f_number, shutter, iso);
    }
};

Gphoto2Camera::Gphoto2Camera(Gphoto2Context& context, Gphoto2Options options, Clock& clock)
    : impl_(std::make_unique<Impl>(context, std::move(options), clock)) {
    if (!(clock.real_seconds_per_clock_second() > 0.0)) {
        throw std::invalid_argument(
            "the gphoto2 backend drives a real camera in real time: it needs a running clock (system or "
            "accelerated), not a manual one");
    }
    impl_->open();
    impl_->inspect();
    impl_->prefer_raw_to_ram();
    if (impl_->options.frame_width_px > 0 && impl_->options.frame_height_px > 0) {
        impl_->caps.width_px = impl_->options.frame_width_px;
        impl_->caps.height_px = impl_->options.frame_height_px;
    } else {
        const RawFrame dark = impl_->capture_at(impl_->caps.f_numbers.back(), impl_->caps.shutter_speeds_s.front(),
                                                impl_->caps.isos.front());
        spdlog::info("event=camera_frame_size port={} width_px={} height_px={}", impl_->port, dark.width_px,
                     dark.height_px);
    }
}

Gphoto2Camera::~Gphoto2Camera() = default;

CameraIdentity Gphoto2Camera::identity() const { return impl_->ident; }

CameraCapabilities Gphoto2Camera::capabilities() const {
    std::lock_guard lock(impl_->mutex);
    return impl_->caps;
}

RawFrame Gphoto2Camera::capture(const CaptureRequest& request) {
    std::lock_guard lock(impl_->mutex);
    if (!impl_->camera) throw CameraError(CameraError::Kind::disconnected, "camera at " + impl_->port + " is closed");
    impl_->metered_in_software = false;
    impl_->capped = false;
    if (request.shutter_s) return impl_->capture_at(request.f_number, request.shutter_s, request.iso);
    if (!impl_->program_av.empty()) {
        if (request.av_longest_shutter_s) {
            return impl_->capture_av_capped(request.f_number, request.iso, *request.av_longest_shutter_s);
        }
        return impl_->capture_at(request.f_number, std::nullopt, request.iso);
    }
    impl_->metered_in_software = true;
    return impl_->meter_in_software(request.f_number, request.iso, request.av_longest_shutter_s);
}

const std::string& Gphoto2Camera::port() const { return impl_->port; }
Gphoto2Family Gphoto2Camera::family() const { return impl_->family; }
bool Gphoto2Camera::last_capture_metered_in_software() const { return impl_->metered_in_software; }
bool Gphoto2Camera::last_capture_capped() const { return impl_->capped; }
Gphoto2FrameTiming Gphoto2Camera::last_frame_timing() const {
    std::lock_guard lock(impl_->mutex);
    return impl_->timing;
}

}  // namespace skyprobe
