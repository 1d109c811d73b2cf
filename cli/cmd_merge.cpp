// `skyprobe merge FRAME.dng… --calibration FILE --out probe.exr`: merges raw files from disk (the
// simulator's DNGs or a real camera's raws) into a probe, reading each frame's exposure from its
// tags. Every input's tags are checked first; then each frame is decoded once and merged, one at
// a time. The probe is written atomically, so a bad input never leaves a file behind.
#include <malloc.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/raw_io.hpp"
#include "commands.hpp"
#include "log_to_stderr.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/base/options.hpp"
#include "probe_json.hpp"
#include "site_options.hpp"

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

// An input's own fault, already naming the file: passed on as is (exit 2).
class InputError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

// Each input's frame-sized buffers (LibRaw's decode and our copy of it) are freed just before the
// next file asks for the same sizes again. By default glibc gives such blocks back to the kernel
// (mmap above 128 kB, trimming the heap top) and the next frame gets fresh pages, one page fault per
// 4 kB: at 1200x800, 9,000 faults, more CPU than the merge itself (the faults are expensive under
// virtualisation). Keeping freed blocks up to 64 MiB (a 21 MP raw is 42 MB) in the heap lets every
// frame reuse the last one's pages. A hint only: a glibc that refuses 64 MiB gets its maximum, 32 MiB.
void keep_frame_buffers_for_reuse() {
    constexpr int kMiB = 1 << 20;
    if (mallopt(M_MMAP_THRESHOLD, 64 * kMiB) == 0) mallopt(M_MMAP_THRESHOLD, 32 * kMiB);
    mallopt(M_TRIM_THRESHOLD, 512 * kMiB);
}

void check_exposure(const std::filesystem::path& path, const ExposureSettings& s) {
    if (!(s.shutter_s > 0.0) || !std::isfinite(s.shutter_s)) bad_input(path, "no usable exposure time in its tags");
    if (!(s.f_number > 0.0) || !std::isfinite(s.f_number)) bad_input(path, "no usable f-number in its tags");
    if (s.iso <= 0) bad_input(path, "no usable ISO in its tags");
}

// From the tags alone: no pixel is decoded until every input has passed.
RawFileInfo check_tags(const std::filesystem::path& path) {
    RawFileInfo info;
    try {
        info = read_raw_info(path);
    } catch (const RawFileError& e) {
        throw std::invalid_argument(e.what());  // names the file already
    }
    check_exposure(path, info.settings);
    return info;
}

// The merge's one decode of each file.
RawFrame decode_checked(const std::filesystem::path& path) {
    try {
        RawFrame f = read_raw(path);
        check_exposure(path, f.settings);
        return f;
    } catch (const RawFileError& e) {
        throw InputError(e.what());  // names the file already
    } catch (const std::invalid_argument& e) {
        throw InputError(e.what());
    }
}

void check_matches(const std::filesystem::path& path, const RawFileInfo& f, const RawFileInfo& first,
                   const std::filesystem::path& first_path, const Calibration& calibration,
                   const std::filesystem::path& calibration_path) {
    if (f.width_px != first.width_px || f.height_px != first.height_px) {
        bad_input(path, "is " + std::to_string(f.width_px) + "x" + std::to_string(f.height_px) + " but " +
                            first_path.string() + " is " + std::to_string(first.width_px) + "x" +
                            std::to_string(first.height_px) + " (mixed-size raws)");
    }
    if (f.cfa != first.cfa)
        bad_input(path, "has CFA " + f.cfa.name() + ", " + first_path.string() + " " + first.cfa.name());
    if (f.width_px != calibration.width_px || f.height_px != calibration.height_px) {
        bad_input(path, "is " + std::to_string(f.width_px) + "x" + std::to_string(f.height_px) + " but calibration " +
                            calibration_path.string() + " ('" + calibration.id + "') is for " +
                            std::to_string(calibration.width_px) + "x" + std::to_string(calibration.height_px));
    }
}

}  // namespace

int cmd_merge(const Args& args) {
    // stdout carries exactly one JSON object: logs go to stderr.
    log_to_stderr("skyprobe-merge");
    const auto parsed =
        parse_command_line(args, {"--calibration", "--out", "--lat", "--lon", "--elevation", "--demosaic"}, {}, kUsage,
                           PositionalArguments::allowed);
    if (!parsed) return 0;
    const Options& o = *parsed;
    std::vector<std::filesystem::path> files(o.positional().begin(), o.positional().end());
    if (files.empty()) throw UsageError("no raw files given");
    const std::filesystem::path calibration_path = o.require("--calibration");
    const std::filesystem::path out = o.require("--out");
    if (std::filesystem::is_directory(out))
        throw UsageError("--out " + out.string() + " is a directory; name the .exr");
    if (out.has_parent_path() && !std::filesystem::is_directory(out.parent_path())) {
        throw UsageError("--out: directory " + out.parent_path().string() + " does not exist");
    }
    std::set<std::filesystem::path> seen;
    for (const auto& f : files) {
        if (!seen.insert(std::filesystem::weakly_canonical(f)).second) bad_input(f, "given twice");
    }

    PipelineOptions options;
    const std::string demosaic = o.get_or("--demosaic", "half");
    if (demosaic != "half" && demosaic != "full")
        throw UsageError("--demosaic '" + demosaic + "' is not one of: half, full");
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

    // Every file is checked from its tags before the merge starts: a bad one late in the list must
    // not cost a whole merge, and nothing is written unless all are good. Then each file is
    // decoded once, as the merge takes it, so memory never holds more than one frame.
    const RawFileInfo first = check_tags(files.front());
    check_matches(files.front(), first, first, files.front(), calibration, calibration_path);
    for (std::size_t i = 1; i < files.size(); ++i) {
        check_matches(files[i], check_tags(files[i]), first, files.front(), calibration, calibration_path);
    }

    std::size_t next = 0;
    const FrameSource source = [&]() -> std::optional<RawFrame> {
        if (next >= files.size()) return std::nullopt;
        return decode_checked(files[next++]);
    };
    keep_frame_buffers_for_reuse();
    PipelineResult result;
    try {
        result = merge_probe(source, calibration, options, site_known);
    } catch (const InputError&) {
        throw;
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
