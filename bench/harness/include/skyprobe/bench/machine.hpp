// Where a benchmark ran: the machine (CPU model, cores, memory) and the build (compiler, flags,
// build type, git revision), so figures in RESULTS.md can be compared across runs.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace skyprobe::bench {

struct MachineInfo {
    std::string cpu_model;  // /proc/cpuinfo "model name"
    int logical_cores = 0;
    double memory_gib = 0.0;  // /proc/meminfo MemTotal
    std::string kernel;       // uname -r
};

struct BuildInfo {
    std::string compiler;
    std::string build_type;
    std::string cxx_flags;
    std::string git_describe;  // empty when the build had no git
};

MachineInfo probe_machine();
BuildInfo this_build();
nlohmann::json to_json(const MachineInfo& m);
nlohmann::json to_json(const BuildInfo& b);
std::string describe(const MachineInfo& m, const BuildInfo& b);  // one Markdown paragraph

// Peak resident memory a run added: the kernel's high-water mark (VmHWM) is reset by writing "5"
// to /proc/self/clear_refs, so the figure is the run's peak minus the resident set at its start
// (per run, not the process's lifetime peak). Where the reset is not allowed, it is the growth
// of getrusage's ru_maxrss, which only sees runs that exceed every earlier peak.
class PeakMemory {
public:
    PeakMemory();  // starts a measurement
    double peak_mib() const;
    const char* method() const { return reset_ok_ ? "vmhwm_reset" : "maxrss_delta"; }

private:
    bool reset_ok_ = false;
    std::int64_t start_kib_ = 0;
};

}  // namespace skyprobe::bench
