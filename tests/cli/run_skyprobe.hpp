// Runs the built `skyprobe` binary as a subprocess: its exit code, stdout and stderr.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace skyprobe {

struct Result {
    int exit_code = -1;
    std::string out;
    std::string err;
};

inline std::string quote(const std::string& s) { return "'" + s + "'"; }

// `env` is prepended to the command line as VAR=value assignments.
inline Result skyprobe(const std::string& args, const std::filesystem::path& scratch, const std::string& env = "") {
    const std::filesystem::path binary = std::filesystem::path(SKYPROBE_BINARY_DIR) / "bin" / "skyprobe";
    const std::filesystem::path err_file = scratch / "stderr.txt";
    const std::string cmd = env + " " + quote(binary.string()) + " " + args + " 2>" + quote(err_file.string());
    Result r;
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) return r;
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, pipe)) r.out.append(buf, n);
    const int status = pclose(pipe);
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::ifstream e(err_file);
    std::stringstream ss;
    ss << e.rdbuf();
    r.err = ss.str();
    return r;
}

}  // namespace skyprobe
