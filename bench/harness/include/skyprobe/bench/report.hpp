// One benchmark row per (scene, strategy, merge) and the three ways it is reported: a Markdown
// table for people, CSV for spreadsheets, JSON for scripts and the bench test.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "skyprobe/bench/metrics.hpp"
#include "skyprobe/bench/products_score.hpp"

namespace skyprobe::bench {

struct CpuMs {
    double analysis = 0.0;
    double merge = 0.0;
    double demosaic = 0.0;
    double write = 0.0;
    // The probe's sky products (geometry tables built beforehand). Not in total(): the capture's
    // stages are what a peer tool's time compares with.
    double products = 0.0;
    double total() const { return analysis + merge + demosaic + write; }
};

struct BenchRow {
    std::string scene;
    std::string strategy;  // fixed | paper | predictive | bracket1 | a peer tool's name
    std::string merge;     // inverse_variance | hat | the peer's own
    int frames = 0;
    std::optional<int> bound_frames;  // the scene's coverage bound (coverage.hpp); empty for peer tools
    double capture_s = 0.0;     // camera-bound, simulated clock
    CpuMs cpu_ms;
    double peak_memory_mib = 0.0;
    SkyMetrics metrics;
    ProductsMetrics products;  // empty for a peer tool's output
    std::vector<std::string> flags;
};

// Whole-day summary for one strategy.
struct DayRow {
    std::string strategy;
    int probes = 0;
    int total_frames = 0;
    // The coverage bound (coverage.hpp) summed over the probes, and the frames taken beyond it.
    int total_bound_frames = 0;
    double mean_bound_frames() const { return probes > 0 ? static_cast<double>(total_bound_frames) / probes : 0.0; }
    double mean_frames() const { return probes > 0 ? static_cast<double>(total_frames) / probes : 0.0; }
    double mean_excess_frames() const { return mean_frames() - mean_bound_frames(); }
    double total_capture_s = 0.0;
    double mean_sky_rel_rms = 0.0;     // over the probes with a valid sky sample (sky_error_defined)
    int probes_without_valid_sky = 0;  // every sky pixel flagged (e.g. twilight through the ND filter)
    double mean_no_sample_fraction = 0.0;
    std::optional<double> mean_sun_energy_err;  // over probes where the sun's energy is defined
    // Mean |sun_sampling_err| over the probes that have one: the Bayer sampling's share, apart.
    std::optional<double> mean_sun_sampling_abs_err;
    double mean_ghi_err = 0.0;                        // against the sampled truth (SkyMetrics::ghi_err)
    std::optional<double> mean_ghi_sampling_abs_err;  // mean |ghi_sampling_err|
    double total_cpu_ms = 0.0;
};

// One probe of a simulated day, for finding where in the day two strategies part.
struct DayProbe {
    std::string strategy;
    std::string slot_utc;  // ISO 8601, the slot the probe was scheduled at
    double sun_elevation_deg = 0.0;
    int frames = 0;
    int bound_frames = 0;         // the coverage bound of the scene at the slot (coverage.hpp)
    std::string bound_exposures;  // one set of frames that reaches it, as `exposures`
    double capture_s = 0.0;
    std::optional<double> sky_rel_rms;     // empty: no valid sky sample
    std::optional<double> sun_energy_err;  // empty: no sun above the horizon
    double ghi_err = 0.0;
    std::string exposures;  // each frame "f/N 1/Ts" (or "Ts") in shooting order, ';'-separated
    std::vector<std::string> flags;
};

struct DaySummary {
    std::string date;
    double interval_s = 60.0;
    double latitude_deg = 0.0;
    double longitude_deg = 0.0;
    int slots = 0;          // probe times in the day
    int night_skipped = 0;  // slots with the sun below -6 degrees: no probe
    std::vector<DayRow> rows;
    std::vector<DayProbe> probes;  // every probe, in slot order, strategies interleaved
};

std::string markdown_table(const std::vector<BenchRow>& rows);
std::string markdown_table(const DaySummary& day);
std::string csv(const std::vector<BenchRow>& rows);
std::string csv(const std::vector<DayProbe>& probes);
nlohmann::json to_json(const BenchRow& row);
nlohmann::json to_json(const DaySummary& day);

// Writes `text` to `path` atomically (temporary file + rename); errors name the path.
void write_text_file(const std::filesystem::path& path, const std::string& text);

}  // namespace skyprobe::bench
