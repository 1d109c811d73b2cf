// `skyprobe emulate-camera`: runs the PTP/IP camera emulator on 127.0.0.1 until SIGINT/SIGTERM,
// so the libgphoto2 path can be tried without a camera:
//   skyprobe emulate-camera --port 15740 &
//   gphoto2 --port ptpip:127.0.0.1:15740:15740 --camera "PTP/IP Camera" --capture-image-and-download
#include <csignal>
#include <iostream>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>

#include "commands.hpp"
#include "skyprobe/base/options.hpp"

#include "skyprobe/capture/ptpip_emulator.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/simulator.hpp"

namespace skyprobe::cli {

namespace {

constexpr const char* kUsage =
    "usage: skyprobe emulate-camera [--port N] [--fault NAME[:COUNT][,NAME[:COUNT]...]]\n"
    "                               [--exposure-scale X] [--transfer-seconds S] [--stall-seconds S]\n"
    "                               [--width PX] [--height PX] [--weather PRESET] [--latitude DEG]\n"
    "                               [--longitude DEG] [--test-pattern] [--no-aperture-priority]\n"
    "  Serves a PTP/IP camera on 127.0.0.1:N (default 15740; 0 picks a free port) until SIGINT/SIGTERM.\n"
    "  Address it as ptpip:127.0.0.1:N:N with camera model \"PTP/IP Camera\".\n"
    "  --fault: inject faults, COUNT times each (default 1, -1 = always): drop_mid_transfer,\n"
    "           no_capture_complete, device_busy, stall_transfer, refuse_property, ignore_property\n"
    "  --exposure-scale: real seconds waited per second of exposure (default 1)\n"
    "  frames: the simulator's sky now at the site (default 600x400 px, clear), or with --test-pattern\n"
    "          a linear ramp whose DN is proportional to exposure\n";

// "drop_mid_transfer:2,device_busy" -> faults with counts.
void inject_faults(emulator::PtpIpEmulator& emu, const std::string& spec) {
    std::size_t begin = 0;
    while (begin <= spec.size()) {
        const std::size_t comma = spec.find(',', begin);
        const std::string item = spec.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin);
        const std::size_t colon = item.find(':');
        const std::string name = item.substr(0, colon);
        const int count = colon == std::string::npos
                              ? 1
                              : static_cast<int>(parse_number(item.substr(colon + 1), "--fault count for " + name));
        emu.inject(emulator::parse_fault(name), count);
        spdlog::info("event=emulator_fault_armed fault={} count={}", name, count);
        if (comma == std::string::npos) break;
        begin = comma + 1;
    }
}

}  // namespace

int cmd_emulate_camera(const Args& args) {
    const auto parsed =
        parse_command_line(args,
                           {"--port", "--fault", "--exposure-scale", "--transfer-seconds", "--stall-seconds", "--width",
                            "--height", "--weather", "--latitude", "--longitude"},
                           {"--no-aperture-priority", "--test-pattern"}, kUsage);
    if (!parsed) return 0;
    const Options& options = *parsed;
    const long long port = options.integer("--port", 15740);
    if (port < 0 || port > 65535) throw UsageError("--port must be 0..65535, got " + std::to_string(port));
    emulator::EmulatorOptions emu_options;
    emu_options.port = static_cast<std::uint16_t>(port);
    emu_options.real_seconds_per_exposure_second = options.number("--exposure-scale", 1.0);
    emu_options.transfer_s = options.number("--transfer-seconds", 0.0);
    emu_options.stall_s = options.number("--stall-seconds", 4.0);
    emu_options.aperture_priority = !options.flag("--no-aperture-priority");
    if (emu_options.real_seconds_per_exposure_second < 0 || emu_options.transfer_s < 0 ||
        emu_options.stall_s < 0) {
        throw UsageError("--exposure-scale, --transfer-seconds and --stall-seconds must be >= 0");
    }
    const int width_px = static_cast<int>(options.integer("--width", 600));
    const int height_px = static_cast<int>(options.integer("--height", 400));
    if (width_px < 16 || height_px < 16 || width_px > 20000 || height_px > 20000) {
        throw UsageError("--width and --height must be 16..20000 pixels");
    }
    SceneConfig scene;
    scene.weather = weather_preset_from_name(options.get_or("--weather", "clear"));
    scene.site.latitude_deg = options.number("--latitude", 34.02);
    scene.site.longitude_deg = options.number("--longitude", -118.29);
    const auto clock = make_system_clock();
    std::unique_ptr<SimulatedCamera> simulator;
    emulator::FrameSource source;
    if (options.flag("--test-pattern")) {
        emulator::TestPattern pattern;
        pattern.width_px = width_px;
        pattern.height_px = height_px;
        source = emulator::test_pattern_source(pattern);
    } else {
        simulator = std::make_unique<SimulatedCamera>(scene, SimRigConfig::with_size(width_px, height_px), *clock);
        source = emulator::simulator_source(*simulator, *clock);
    }

    // Block the signals before any thread starts so every thread inherits the mask and the
    // main thread alone receives them through sigwait.
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);

    emulator::PtpIpEmulator emu(emu_options, source);
    if (auto faults = options.get("--fault")) inject_faults(emu, *faults);
    emu.start();
    spdlog::info("event=emulator_ready port={} address={} camera=\"PTP/IP Camera\"", emu.port(), emu.gphoto2_port());
    std::cerr << "emulating a PTP/IP camera: gphoto2 --port " << emu.gphoto2_port()
              << " --camera \"PTP/IP Camera\" --summary\n";
    int received = 0;
    sigwait(&signals, &received);
    spdlog::info("event=emulator_stopping signal={}", received);
    emu.stop();
    return 0;
}

}  // namespace skyprobe::cli
