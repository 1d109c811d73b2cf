// A Service built from a config and started, for tests that only need the daemon running.
#pragma once

#include <memory>

#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon::testing_support {

inline std::unique_ptr<Service> started_service(const DaemonConfig& config) {
    ServiceOptions options;
    options.config = config;
    auto service = std::make_unique<Service>(std::move(options));
    service->start();
    return service;
}

}  // namespace skyprobe::daemon::testing_support
