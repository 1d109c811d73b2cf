#include <cstdarg>
#include <csignal>
#include <cstdio>

#include <spdlog/spdlog.h>

#include "gphoto2_internal.hpp"

namespace skyprobe {

namespace {

// libgphoto2 reports problems through context callbacks; they go to the log, never to stdout.
void log_context_error(GPContext*, const char* text, void*) {
    spdlog::warn("event=gphoto2_context_error message=\"{}\"", text ? text : "");
}
void log_context_status(GPContext*, const char* text, void*) {
    spdlog::debug("event=gphoto2_context_status message=\"{}\"", text ? text : "");
}

}  // namespace

// libgphoto2_port 2.5.30's gp_log_data formats a hexdump of every buffer it is given (up to 1 MB
// each) before it looks at whether anyone listens: gp_log then drops it, as this process registers
// no libgphoto2 log function. The PTP/IP and USB drivers hand it every packet they read, so a
// 5 MB raw costs several times its size in page-faulted hexdump memory and tens of milliseconds per
// frame (bench/micro/gphoto2_bench.cpp measures it). This definition, linked into the executable, takes
// precedence over the library's (ELF symbol interposition): the message still goes to gp_log
// (which checks for listeners first), only the hexdump is left out. libgphoto2's current source
// checks the log level before formatting, so with a fixed library nothing is lost either.
extern "C" void gp_log_data(const char* domain, const char* data, unsigned int size, const char* format, ...) {
    char message[256] = "";
    if (format) {
        va_list args;
        va_start(args, format);
        std::vsnprintf(message, sizeof message, format, args);
        va_end(args);
    }
    gp_log(GP_LOG_DATA, domain, "%s (%u bytes at %p; hexdump left out)", message, size,
           static_cast<const void*>(data));
}

void Gphoto2Context::Impl::reload_ports() {
    GPPortInfoList* fresh = nullptr;
    check_gphoto2(gp_port_info_list_new(&fresh), "gp_port_info_list_new");
    const int loaded = gp_port_info_list_load(fresh);
    if (loaded < GP_OK) {
        gp_port_info_list_free(fresh);
        throw_gphoto2_error(loaded, "gp_port_info_list_load (libgphoto2's I/O drivers: check IOLIBS)");
    }
    if (ports) gp_port_info_list_free(ports);
    ports = fresh;
}

Gphoto2Context::Gphoto2Context() : impl_(std::make_unique<Impl>()) {
    // libgphoto2's PTP/IP driver writes to its sockets with write(): a camera that drops the
    // connection would kill the whole process with SIGPIPE. The process must survive a camera,
    // so SIGPIPE is ignored (unless the program installed a handler of its own); the write then
    // fails with EPIPE, which libgphoto2 reports as an I/O error.
    struct sigaction current {};
    if (sigaction(SIGPIPE, nullptr, &current) == 0 && current.sa_handler == SIG_DFL) std::signal(SIGPIPE, SIG_IGN);
    impl_->context = gp_context_new();
    if (!impl_->context) throw CameraError(CameraError::Kind::protocol, "gp_context_new failed");
    gp_context_set_error_func(impl_->context, log_context_error, nullptr);
    gp_context_set_status_func(impl_->context, log_context_status, nullptr);
    try {
        check_gphoto2(gp_abilities_list_new(&impl_->abilities), "gp_abilities_list_new");
        check_gphoto2(gp_abilities_list_load(impl_->abilities, impl_->context),
                      "gp_abilities_list_load (libgphoto2's camera drivers: check CAMLIBS)");
        impl_->reload_ports();
    } catch (...) {
        if (impl_->abilities) gp_abilities_list_free(impl_->abilities);
        gp_context_unref(impl_->context);
        throw;
    }
    spdlog::info("event=gphoto2_loaded camera_models={} ports={}", gp_abilities_list_count(impl_->abilities),
                 gp_port_info_list_count(impl_->ports));
}

Gphoto2Context::~Gphoto2Context() {
    if (impl_->ports) gp_port_info_list_free(impl_->ports);
    if (impl_->abilities) gp_abilities_list_free(impl_->abilities);
    if (impl_->context) gp_context_unref(impl_->context);
}

std::vector<Gphoto2Context::Detected> Gphoto2Context::autodetect() {
    std::lock_guard lock(impl_->mutex);
    impl_->reload_ports();
    CameraList* list = nullptr;
    check_gphoto2(gp_list_new(&list), "gp_list_new");
    std::vector<Detected> found;
    const int detected = gp_abilities_list_detect(impl_->abilities, impl_->ports, list, impl_->context);
    if (detected >= GP_OK) {
        for (int i = 0; i < gp_list_count(list); ++i) {
            const char* name = nullptr;
            const char* value = nullptr;
            gp_list_get_name(list, i, &name);
            gp_list_get_value(list, i, &value);
            found.push_back({name ? name : "", value ? value : ""});
        }
    }
    gp_list_free(list);
    if (detected < GP_OK) throw_gphoto2_error(detected, "gp_abilities_list_detect");
    spdlog::info("event=gphoto2_autodetect cameras={}", found.size());
    return found;
}

}  // namespace skyprobe
