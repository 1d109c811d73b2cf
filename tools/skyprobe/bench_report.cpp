#include "skyprobe/bench_report.hpp"

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <span>
#include <stdexcept>

#include "skyprobe/capture/atomic_file.hpp"

namespace skyprobe::bench {
namespace {

std::string fmt(const char* format, double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, format, v);
    return buf;
}

std::string join(const std::vector<std::string>& items, const char* sep) {
    std::string out;
    for (const auto& s : items) out += (out.empty() ? "" : sep) + s;
    return out;
}

std::string optional_pct(const std::optional<double>& v) { return v ? fmt("%.3f", 100.0 * *v) : "n/a"; }

nlohmann::json optional_json(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(); }

}  // namespace

std::string markdown_table(const std::vector<BenchRow>& rows) {
    std::ostringstream out;
    out << "| scene | strategy | merge | frames | capture s | analysis ms | merge ms | demosaic ms | write ms | cpu ms "
           "| peak MiB | sky rel RMS % | sky rel p99 % | sun energy err % | GHI err % | no-sample % | flags |\n"
        << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    for (const auto& r : rows) {
        out << "| " << r.scene << " | " << r.strategy << " | " << r.merge << " | " << r.frames << " | "
            << fmt("%.2f", r.capture_seconds) << " | " << fmt("%.1f", r.cpu_ms.analysis) << " | "
            << fmt("%.1f", r.cpu_ms.merge) << " | " << fmt("%.1f", r.cpu_ms.demosaic) << " | "
            << fmt("%.1f", r.cpu_ms.write) << " | " << fmt("%.1f", r.cpu_ms.total()) << " | "
            << fmt("%.0f", r.peak_memory_mib) << " | " << fmt("%.3f", 100.0 * r.metrics.sky_rel_rms) << " | "
            << fmt("%.3f", 100.0 * r.metrics.sky_rel_p99) << " | " << optional_pct(r.metrics.sun_energy_err) << " | "
            << fmt("%.3f", 100.0 * r.metrics.ghi_err) << " | " << fmt("%.4f", 100.0 * r.metrics.no_sample_fraction)
            << " | " << join(r.flags, " ") << " |\n";
    }
    return out.str();
}

std::string markdown_table(const DaySummary& day) {
    std::ostringstream out;
    out << "Day " << day.date << " at " << fmt("%.4f", day.latitude_deg) << ", " << fmt("%.4f", day.longitude_deg)
        << ", every " << fmt("%.0f", day.interval_s) << " s: " << day.slots << " slots, " << day.night_skipped
        << " skipped at night (sun below -6 deg).\n\n"
        << "| strategy | probes | total frames | total capture s | mean sky rel RMS % | mean sun energy err % "
           "| mean GHI err % | total cpu s |\n"
        << "|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const auto& r : day.rows) {
        out << "| " << r.strategy << " | " << r.probes << " | " << r.total_frames << " | "
            << fmt("%.1f", r.total_capture_seconds) << " | " << fmt("%.3f", 100.0 * r.mean_sky_rel_rms) << " | "
            << optional_pct(r.mean_sun_energy_err) << " | " << fmt("%.3f", 100.0 * r.mean_ghi_err) << " | "
            << fmt("%.1f", r.total_cpu_ms / 1000.0) << " |\n";
    }
    return out.str();
}

std::string csv(const std::vector<BenchRow>& rows) {
    std::ostringstream out;
    out << "scene,strategy,merge,frames,capture_seconds,cpu_ms_analysis,cpu_ms_merge,cpu_ms_demosaic,cpu_ms_write,"
           "cpu_ms_total,peak_memory_mib,sky_rel_rms,sky_rel_p99,sun_energy_err,ghi_err,no_sample_fraction,flags\n";
    for (const auto& r : rows) {
        out << r.scene << ',' << r.strategy << ',' << r.merge << ',' << r.frames << ','
            << fmt("%.6g", r.capture_seconds) << ',' << fmt("%.6g", r.cpu_ms.analysis) << ','
            << fmt("%.6g", r.cpu_ms.merge) << ',' << fmt("%.6g", r.cpu_ms.demosaic) << ','
            << fmt("%.6g", r.cpu_ms.write) << ',' << fmt("%.6g", r.cpu_ms.total()) << ','
            << fmt("%.6g", r.peak_memory_mib) << ',' << fmt("%.9g", r.metrics.sky_rel_rms) << ','
            << fmt("%.9g", r.metrics.sky_rel_p99) << ','
            << (r.metrics.sun_energy_err ? fmt("%.9g", *r.metrics.sun_energy_err) : std::string()) << ','
            << fmt("%.9g", r.metrics.ghi_err) << ',' << fmt("%.9g", r.metrics.no_sample_fraction) << ','
            << join(r.flags, ";") << '\n';
    }
    return out.str();
}

nlohmann::json to_json(const BenchRow& r) {
    const auto& m = r.metrics;
    return {{"scene", r.scene},
            {"strategy", r.strategy},
            {"merge", r.merge},
            {"frames", r.frames},
            {"capture_seconds", r.capture_seconds},
            {"cpu_ms",
             {{"analysis", r.cpu_ms.analysis},
              {"merge", r.cpu_ms.merge},
              {"demosaic", r.cpu_ms.demosaic},
              {"write", r.cpu_ms.write},
              {"total", r.cpu_ms.total()}}},
            {"peak_memory_mib", r.peak_memory_mib},
            {"sky_rel_rms", m.sky_rel_rms},
            {"sky_rel_p99", m.sky_rel_p99},
            {"sun_energy_err", optional_json(m.sun_energy_err)},
            {"ghi_err", m.ghi_err},
            {"no_sample_fraction", m.no_sample_fraction},
            {"scored_pixels", m.scored_pixels},
            {"ghi_probe_lux", m.ghi_probe_lux},
            {"ghi_truth_lux", m.ghi_truth_lux},
            {"sun_energy_probe_lux", m.sun_energy_probe_lux},
            {"sun_energy_truth_lux", m.sun_energy_truth_lux},
            {"scale_applied", m.scale_applied},
            {"flags", r.flags}};
}

nlohmann::json to_json(const DaySummary& day) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& r : day.rows) {
        rows.push_back({{"strategy", r.strategy},
                        {"probes", r.probes},
                        {"total_frames", r.total_frames},
                        {"total_capture_seconds", r.total_capture_seconds},
                        {"mean_sky_rel_rms", r.mean_sky_rel_rms},
                        {"mean_sun_energy_err", optional_json(r.mean_sun_energy_err)},
                        {"mean_ghi_err", r.mean_ghi_err},
                        {"total_cpu_ms", r.total_cpu_ms}});
    }
    return {{"date", day.date},
            {"interval_s", day.interval_s},
            {"latitude_deg", day.latitude_deg},
            {"longitude_deg", day.longitude_deg},
            {"slots", day.slots},
            {"night_skipped", day.night_skipped},
            {"strategies", rows}};
}

void write_text_file(const std::filesystem::path& path, const std::string& text) {
    write_file_atomically(path, std::span(reinterpret_cast<const unsigned char*>(text.data()), text.size()));
}

}  // namespace skyprobe::bench
