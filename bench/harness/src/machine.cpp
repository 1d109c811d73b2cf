#include "skyprobe/bench/machine.hpp"

#include <sys/resource.h>
#include <sys/utsname.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "skyprobe/version.hpp"

#ifndef SKYPROBE_BUILD_TYPE
#define SKYPROBE_BUILD_TYPE "unknown"
#endif
#ifndef SKYPROBE_CXX_FLAGS
#define SKYPROBE_CXX_FLAGS "unknown"
#endif

namespace skyprobe::bench {
namespace {

std::string trim(const std::string& s) {
    const auto b = s.find_first_not_of(" \t");
    const auto e = s.find_last_not_of(" \t\r\n");
    return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

// The value of the first "key: value" line of a /proc file whose key is `key`.
std::string proc_field(const char* file, const std::string& key) {
    std::ifstream in(file);
    std::string line;
    while (std::getline(in, line)) {
        const auto colon = line.find(':');
        if (colon != std::string::npos && trim(line.substr(0, colon)) == key) return trim(line.substr(colon + 1));
    }
    return {};
}

std::int64_t kib_field(const char* file, const std::string& key) {
    const std::string v = proc_field(file, key);  // "1904 kB"
    try {
        return v.empty() ? 0 : std::stoll(v);
    } catch (const std::exception&) {
        return 0;
    }
}

std::int64_t maxrss_kib() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return usage.ru_maxrss;  // KiB on Linux
}

}  // namespace

MachineInfo probe_machine() {
    MachineInfo m;
    m.cpu_model = proc_field("/proc/cpuinfo", "model name");
    if (m.cpu_model.empty()) m.cpu_model = "unknown";
    m.logical_cores = static_cast<int>(std::thread::hardware_concurrency());
    m.memory_gib = static_cast<double>(kib_field("/proc/meminfo", "MemTotal")) / (1024.0 * 1024.0);
    utsname u{};
    if (uname(&u) == 0) m.kernel = std::string(u.sysname) + " " + u.release;
    return m;
}

BuildInfo this_build() {
    BuildInfo b;
#if defined(__clang__)
    b.compiler = "clang " __clang_version__;
#elif defined(__GNUC__)
    b.compiler = "gcc " __VERSION__;
#else
    b.compiler = "unknown";
#endif
    b.build_type = SKYPROBE_BUILD_TYPE;
    b.cxx_flags = SKYPROBE_CXX_FLAGS;
    b.git_describe = kGitRevision;
    return b;
}

nlohmann::json to_json(const MachineInfo& m) {
    return {{"cpu_model", m.cpu_model}, {"logical_cores", m.logical_cores}, {"memory_gib", m.memory_gib},
            {"kernel", m.kernel}};
}

nlohmann::json to_json(const BuildInfo& b) {
    return {{"compiler", b.compiler}, {"build_type", b.build_type}, {"cxx_flags", b.cxx_flags},
            {"git_describe", b.git_describe}};
}

std::string describe(const MachineInfo& m, const BuildInfo& b) {
    std::ostringstream out;
    out.setf(std::ios::fixed);
    out.precision(1);
    out << "Machine: " << m.cpu_model << ", " << m.logical_cores << " logical cores, " << m.memory_gib
        << " GiB RAM, " << m.kernel << ".  \nBuild: " << b.compiler << ", " << b.build_type << ", flags `"
        << b.cxx_flags << "`" << (b.git_describe.empty() ? std::string() : ", git " + b.git_describe) << ".";
    return out.str();
}

PeakMemory::PeakMemory() {
    std::ofstream clear("/proc/self/clear_refs");
    clear << "5";
    clear.flush();
    reset_ok_ = static_cast<bool>(clear);
    start_kib_ = reset_ok_ ? kib_field("/proc/self/status", "VmRSS") : maxrss_kib();
}

double PeakMemory::peak_mib() const {
    const std::int64_t kib = (reset_ok_ ? kib_field("/proc/self/status", "VmHWM") : maxrss_kib()) - start_kib_;
    return static_cast<double>(kib) / 1024.0;
}

}  // namespace skyprobe::bench
