// Shared between the libgphoto2 backend's translation units; not a public header.
#pragma once

#include <gphoto2/gphoto2.h>

#include <mutex>
#include <string>

#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/gphoto2_camera.hpp"

namespace skyprobe {

struct Gphoto2Context::Impl {
    GPContext* context = nullptr;
    CameraAbilitiesList* abilities = nullptr;
    GPPortInfoList* ports = nullptr;
    // The lists are shared by every camera of the process; libgphoto2 appends to the port list
    // on lookups, so every use of them is serialised.
    std::mutex mutex;

    void reload_ports();  // throws CameraError(protocol)
};

// "gp_camera_init on ptpip:...: I/O problem (-7)" with the kind libgphoto2's code maps to.
[[noreturn]] void throw_gphoto2_error(int gp_result, const std::string& what);
// Throws when gp_result < GP_OK.
inline int check_gphoto2(int gp_result, const std::string& what) {
    if (gp_result < GP_OK) throw_gphoto2_error(gp_result, what);
    return gp_result;
}


}  // namespace skyprobe
