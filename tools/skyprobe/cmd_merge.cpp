// `skyprobe merge FRAME.dng… --calibration FILE --out probe.exr`: merges raw files from disk (the
// simulator's DNGs or a real camera's raws) into a probe, reading each frame's exposure from its
// tags. Frames are read and merged one at a time. Every input is checked before anything is
// written, and the probe is written atomically, so a bad input never leaves a file behind.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/raw_io.hpp"
#include "skyprobe/commands.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/options.hpp"
#include "skyprobe/probe_json.hpp"
#include "skyprobe/site_options.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe merge FRAME.dng... --calibration FILE --out probe.exr\n"
    "         [--lat DEG --lon DEG [--elevation M]] [--demosaic half|full]\n"
    "  merges raw frames (exposure read from their tags) into one calibrated HDR probe\n"
    "  and prints one JSON object; without --lat/--lon the sun's position is not computed\n";

// Bad input is the caller's: report it as such (exit 2), naming the file.
[[noreturn]] void bad_input(const std::filesystem::path& file, const std::string& what) {
    throw std::invalid_argument(file.string() + ": " + what);
}

RawFrame read_checked(const std::filesystem::path& path) {
    RawFrame f;
    try {
        f = read_raw(path);
    } catch (const RawFileError& e) {
        throw std::invalid_argument(e.what());  // names the file already
    }
    const auto& s = f.settings;
    if (!(s.shutter_s > 0.0) || !std::isfinite(s.shutter_s)) bad_input(path, "no usable exposure time in its tags");
    if (!(s.f_number > 0.0) || !std::isfinite(s.f_number)) bad_input(path, "no usable f-number in its tags");
    if (s.iso <= 0) bad_input(path, "no usable ISO in its tags");
    return f;
}

void check_matches(const std::filesystem::path& path, const RawFrame& f, const RawFrame& first,
                   const std::filesystem::path& first_path, const Calibration& calibration,
                   const std::filesystem::path& calibration_path) {
    if (f.width_px != first.width_px || f.height_px != first.height_px) {
        bad_input(path, "is " + std::to_string(f.width_px) + "x" + std::to_string(f.height_px) + " but " +
                            first_path.string() + " is " + std::to_string(first.width_px) + "x" +
                            std::to_string(first.height_px) + " (mixed-size raws)");
    }
    if (f.cfa != first.cfa) bad_input(path, "has CFA " + f.cfa.name() + ", " + first_path.string() + " " + first.cfa.name());
    if (f.width_px != calibration.width_px || f.height_px != calibration.height_px) {
        bad_input(path, "is " + std::to_string(f.width_px) + "x" + std::to_string(f.height_px) + " but calibration " +
                            calibration_path.string() + " ('" + calibration.id + "') is for " +
                            std::to_string(calibration.width_px) + "x" + std::to_string(calibration.height_px));
    }
}

}  // namespace

int cmd_merge(const Args& args) {
    // stdout carries exactly one JSON object: logs go to stderr.
    spdlog::set_default_logger(spdlog::stderr_color_mt("skyprobe-merge"));
    const Options o(args, {"--calibration", "--out", "--lat", "--lon", "--elevation", "--demosaic"}, {"--help"});
    if (o.flag("--help")) {
        std::cout << kUsage;
        return 0;
    }
    std::vector<std::filesystem::path> files(o.positional().begin(), o.positional().end());
    if (files.empty()) throw UsageError("no raw files given");
    const std::filesystem::path calibration_path = o.require("--calibration");
    const std::filesystem::path out = o.require("--out");
    if (std::filesystem::is_directory(out)) throw UsageError("--out " + out.string() + " is a directory; name the .exr");
    if (out.has_parent_path() && !std::filesystem::is_directory(out.parent_path())) {
        throw UsageError("--out: directory " + out.parent_path().string() + " does not exist");
    }
    std::set<std::filesystem::path> seen;
    for (const auto& f : files) {
        if (!seen.insert(std::filesystem::weakly_canonical(f)).second) bad_input(f, "given twice");
    }

    PipelineOptions options;
    const std::string demosaic = o.get_or("--demosaic", "half");
    if (demosaic != "half" && demosaic != "full") throw UsageError("--demosaic '" + demosaic + "' is not one of: half, full");
    options.demosaic = demosaic == "half" ? DemosaicMode::half_size : DemosaicMode::full_size;
    const std::optional<Site> site = site_options(o);
    const bool site_known = site.has_value();
    if (site) options.site = *site;

    Calibration calibration;
    try {
        calibration = load_calibration(calibration_path);
    } catch (const std::exception& e) {
        throw std::invalid_argument(e.what());  // load_calibration names the file
    }

    // Every file is checked before the merge starts: a bad one late in the list must not cost a
    // whole merge, and nothing is written unless all are good. The check reads each file once;
    // the merge reads it again, so memory never holds more than one frame.
    RawFrame first = read_checked(files.front());
    check_matches(files.front(), first, first, files.front(), calibration, calibration_path);
    for (std::size_t i = 1; i < files.size(); ++i) {
        const RawFrame f = read_checked(files[i]);
        check_matches(files[i], f, first, files.front(), calibration, calibration_path);
    }

    std::size_t next = 0;
    std::optional<RawFrame> pending = std::move(first);
    const FrameSource source = [&]() -> std::optional<RawFrame> {
        if (next >= files.size()) return std::nullopt;
        const auto& path = files[next++];
        if (pending) {
            auto f = std::move(pending);
            pending.reset();
            return f;
        }
        return read_checked(path);
    };
    PipelineResult result;
    try {
        result = merge_probe(source, calibration, options, site_known);
    } catch (const std::invalid_argument& e) {
        const std::size_t failed = next == 0 ? 0 : next - 1;
        bad_input(files[failed], e.what());
    }
    const auto t0 = std::chrono::steady_clock::now();
    write_probe_exr(result.probe, out);
    result.cpu.write_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

    nlohmann::json j = probe_result_json(result);
    nlohmann::json inputs = nlohmann::json::array();
    for (const auto& f : files) inputs.push_back(f.string());
    j["inputs"] = inputs;
    j["files"] = {{"probe", out.string()}};
    std::cout << j.dump() << "\n";
    return 0;
}

}  // namespace skyprobe::cli
