// What the tests running skyprobed on the gphoto2 backend against the emulator share: a scene at a
// site where the sun is up now (a real camera runs in real time), its simulator and calibration
// file, and the daemon's config for the emulator's port.
#pragma once

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "daemon/daemon_test_support.hpp"
#include "emulator_fixture.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/simulator.hpp"
#include "skyprobe/config/config.hpp"

namespace skyprobe::test {

struct EmulatedSky {
    SceneConfig scene;
    std::unique_ptr<SimulatedCamera> simulator;
    std::filesystem::path calibration_file;  // the simulator's true calibration
};

// A scattered sky at `local_solar_hours` now, frames of width x height px, rendered on `clock`.
inline EmulatedSky emulated_sky(const std::filesystem::path& dir, Clock& clock, double local_solar_hours,
                                int width_px, int height_px) {
    EmulatedSky sky;
    sky.scene.site = site_at_local_solar_time(clock.now(), local_solar_hours);
    sky.scene.weather = WeatherPreset::scattered;
    sky.simulator = std::make_unique<SimulatedCamera>(sky.scene, SimRigConfig::with_size(width_px, height_px), clock);
    sky.calibration_file = dir / "calibration.json";
    save_calibration(sky.simulator->true_calibration(), sky.calibration_file);
    return sky;
}

// skyprobed on the gphoto2 backend at `port`: 2 s slots, exposures up to 0.25 s, API on a free
// loopback port; written to DIR/skyprobed.json, whose path is returned.
inline std::filesystem::path write_gphoto2_daemon_config(const std::filesystem::path& dir, const EmulatedSky& sky,
                                                         const std::string& port, DaemonConfig* out = nullptr) {
    DaemonConfig c;
    c.site.site = sky.scene.site;
    c.camera.backend = "gphoto2";
    c.camera.port = port;
    c.camera.strategy = "predictive";
    c.camera.max_exposure_s = 0.25;
    c.calibration_file = sky.calibration_file;
    c.schedule.interval_s = 2.0;
    c.storage.data_dir = dir / "data";
    c.storage.min_free_bytes = 1;
    c.http.listen = "127.0.0.1:0";
    c.logging.level = "info";
    if (const auto problems = validate_config(c); !problems.empty()) {
        throw std::invalid_argument("gphoto2 daemon config: " + problems.front().key_path + ": " +
                                    problems.front().message);
    }
    const auto path = dir / "skyprobed.json";
    daemon::testing_support::write_text(path, to_json(c).dump(2));
    if (out) *out = c;
    return path;
}

}  // namespace skyprobe::test
