#include "skyprobe/bench/report.hpp"

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <span>
#include <sstream>
#include <stdexcept>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/bench/paired.hpp"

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

// The sky error exists only over pixels with a valid sample; a sky without any (twilight through
// the ND filter) reports it as undefined, never as a 0 that would read as perfect.
std::optional<double> sky_rms(const SkyMetrics& m) {
    return m.sky_error_defined() ? std::optional(m.sky_rel_rms) : std::nullopt;
}
std::optional<double> sky_p99(const SkyMetrics& m) {
    return m.sky_error_defined() ? std::optional(m.sky_rel_p99) : std::nullopt;
}
std::optional<double> no_sample_rms(const SkyMetrics& m) {
    return m.no_sample_scored_pixels > 0 ? std::optional(m.no_sample_rel_rms) : std::nullopt;
}
std::string optional_csv(const std::optional<double>& v) { return v ? fmt("%.9g", *v) : std::string(); }

// The sky products' columns, in the order every output lists them: the Markdown header, the CSV and
// JSON key (the value as measured), and the factor and format of the Markdown figure.
struct ProductColumn {
    const char* markdown;
    const char* key;
    std::optional<double> ProductsMetrics::*value;
    double markdown_scale;
    const char* markdown_format;
};

constexpr ProductColumn kProductColumns[] = {
    {"products GHI err %", "products_ghi_err", &ProductsMetrics::ghi_err, 100.0, "%.3f"},
    {"DHI err %", "products_dhi_err", &ProductsMetrics::dhi_err, 100.0, "%.3f"},
    {"DNI err %", "products_dni_err", &ProductsMetrics::dni_err, 100.0, "%.3f"},
    {"vertical N err %", "products_vertical_n_err", &ProductsMetrics::vertical_n_err, 100.0, "%.3f"},
    {"vertical E err %", "products_vertical_e_err", &ProductsMetrics::vertical_e_err, 100.0, "%.3f"},
    {"vertical S err %", "products_vertical_s_err", &ProductsMetrics::vertical_s_err, 100.0, "%.3f"},
    {"vertical W err %", "products_vertical_w_err", &ProductsMetrics::vertical_w_err, 100.0, "%.3f"},
    {"sun direction err deg", "products_sun_direction_err_deg", &ProductsMetrics::sun_direction_err_deg, 1.0, "%.3f"},
    {"cloud fraction err pp", "products_cloud_fraction_err", &ProductsMetrics::cloud_fraction_err, 100.0, "%.2f"},
};

std::string product_markdown_headers() {
    std::string out;
    for (const auto& c : kProductColumns) out += std::string(" ") + c.markdown + " |";
    return out;
}
std::string product_markdown_cells(const ProductsMetrics& m) {
    std::string out;
    for (const auto& c : kProductColumns) {
        const auto& v = m.*c.value;
        out += " " + (v ? fmt(c.markdown_format, c.markdown_scale * *v) : std::string("n/a")) + " |";
    }
    return out;
}
std::string product_csv_headers() {
    std::string out;
    for (const auto& c : kProductColumns) out += std::string(c.key) + ",";
    return out;
}
std::string product_csv_cells(const ProductsMetrics& m) {
    std::string out;
    for (const auto& c : kProductColumns) out += optional_csv(m.*c.value) + ",";
    return out;
}

}  // namespace

std::string markdown_table(const std::vector<BenchRow>& rows) {
    std::ostringstream out;
    std::string alignment = "|---|---|---|";
    for (int i = 0; i < 20 + static_cast<int>(std::size(kProductColumns)); ++i) alignment += "---:|";
    out << "| scene | strategy | merge | frames | bound frames | excess frames | capture s | analysis ms | merge ms | "
           "demosaic ms | write ms | cpu ms "
           "| products ms | peak MiB | sky rel RMS % | sky sampling RMS % | sky rel p99 % | sun energy err % | sun "
           "sampling err % | GHI err % | GHI sampling err % | no-sample % | no-sample RMS % |"
        << product_markdown_headers() << " flags |\n"
        << alignment << "---|\n";
    for (const auto& r : rows) {
        out << "| " << r.scene << " | " << r.strategy << " | " << r.merge << " | " << r.frames << " | "
            << (r.bound_frames ? std::to_string(*r.bound_frames) : std::string("n/a")) << " | "
            << (r.bound_frames ? std::to_string(r.frames - *r.bound_frames) : std::string("n/a")) << " | "
            << fmt("%.2f", r.capture_s) << " | " << fmt("%.1f", r.cpu_ms.analysis) << " | "
            << fmt("%.1f", r.cpu_ms.merge) << " | " << fmt("%.1f", r.cpu_ms.demosaic) << " | "
            << fmt("%.1f", r.cpu_ms.write) << " | " << fmt("%.1f", r.cpu_ms.total()) << " | "
            << fmt("%.1f", r.cpu_ms.products) << " | " << fmt("%.0f", r.peak_memory_mib) << " | "
            << optional_pct(sky_rms(r.metrics)) << " | " << optional_pct(r.metrics.sky_sampling_rel_rms) << " | "
            << optional_pct(sky_p99(r.metrics)) << " | " << optional_pct(r.metrics.sun_energy_err) << " | "
            << optional_pct(r.metrics.sun_sampling_err) << " | " << fmt("%.3f", 100.0 * r.metrics.ghi_err) << " | "
            << optional_pct(r.metrics.ghi_sampling_err) << " | " << fmt("%.4f", 100.0 * r.metrics.no_sample_fraction)
            << " | " << optional_pct(no_sample_rms(r.metrics)) << " |" << product_markdown_cells(r.products) << " "
            << join(r.flags, " ") << " |\n";
    }
    return out.str();
}

std::string markdown_table(const DaySummary& day) {
    std::ostringstream out;
    out << "Day " << day.date << " at " << fmt("%.4f", day.latitude_deg) << ", " << fmt("%.4f", day.longitude_deg)
        << ", every " << fmt("%.0f", day.interval_s) << " s: " << day.slots << " slots, " << day.night_skipped
        << " skipped at night (sun below -6 deg).\n\n"
        << "| strategy | probes | total frames | mean bound frames | mean frames | mean excess frames | total capture "
           "s | mean sky rel RMS % | probes without a valid "
           "sky sample | mean no-sample % | mean sun energy err % | mean abs sun sampling err % | mean GHI err % "
           "| mean abs GHI sampling err % | total cpu s |\n"
        << "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const auto& r : day.rows) {
        const bool rms_defined = r.probes > r.probes_without_valid_sky;
        out << "| " << r.strategy << " | " << r.probes << " | " << r.total_frames << " | "
            << fmt("%.3f", r.mean_bound_frames()) << " | " << fmt("%.3f", r.mean_frames()) << " | "
            << fmt("%.3f", r.mean_excess_frames()) << " | " << fmt("%.1f", r.total_capture_s) << " | "
            << (rms_defined ? fmt("%.3f", 100.0 * r.mean_sky_rel_rms) : std::string("n/a")) << " | "
            << r.probes_without_valid_sky << " | " << fmt("%.3f", 100.0 * r.mean_no_sample_fraction) << " | "
            << optional_pct(r.mean_sun_energy_err) << " | " << optional_pct(r.mean_sun_sampling_abs_err) << " | "
            << fmt("%.3f", 100.0 * r.mean_ghi_err) << " | " << optional_pct(r.mean_ghi_sampling_abs_err) << " | "
            << fmt("%.1f", r.total_cpu_ms / 1000.0) << " |\n";
    }
    const std::vector<PairedComparison> paired = paired_comparisons(day);
    if (paired.empty()) return out.str();
    out << "\nEach strategy against " << paired.front().baseline
        << " at the same slots: the mean of its error minus the baseline's, in percentage points, with half its 95% "
           "interval (1.96 standard errors of the differences), and the probes where its error is the lower.\n\n"
        << "| strategy | against | sky RMS diff pp | lower | sun energy err diff pp | lower | GHI err diff pp | "
           "lower |\n"
        << "|---|---|---:|---:|---:|---:|---:|---:|\n";
    auto cells = [](std::ostream& o, const PairedDifference& d) {
        o << fmt("%+.3f", 100.0 * d.mean) << " ± " << fmt("%.3f", 100.0 * d.half_interval_95) << " | " << d.lower
          << " of " << d.pairs;
    };
    for (const auto& c : paired) {
        out << "| " << c.strategy << " | " << c.baseline << " | ";
        cells(out, c.sky_rel_rms);
        out << " | ";
        cells(out, c.sun_energy_err);
        out << " | ";
        cells(out, c.ghi_err);
        out << " |\n";
    }
    return out.str();
}

std::string csv(const std::vector<BenchRow>& rows) {
    std::ostringstream out;
    out << "scene,strategy,merge,frames,capture_s,cpu_ms_analysis,cpu_ms_merge,cpu_ms_demosaic,cpu_ms_write,"
           "cpu_ms_total,cpu_ms_products,peak_memory_mib,sky_rel_rms,sky_sampling_rel_rms,sky_rel_p99,sun_energy_err,"
           "sun_sampling_err,ghi_err,ghi_sampling_err,no_sample_fraction,no_sample_rel_rms,sky_pixels,saturated_pixels,"
           "underexposed_pixels,non_finite_pixels,"
        << product_csv_headers() << "flags\n";
    for (const auto& r : rows) {
        out << r.scene << ',' << r.strategy << ',' << r.merge << ',' << r.frames << ','
            << fmt("%.6g", r.capture_s) << ',' << fmt("%.6g", r.cpu_ms.analysis) << ','
            << fmt("%.6g", r.cpu_ms.merge) << ',' << fmt("%.6g", r.cpu_ms.demosaic) << ','
            << fmt("%.6g", r.cpu_ms.write) << ',' << fmt("%.6g", r.cpu_ms.total()) << ','
            << fmt("%.6g", r.cpu_ms.products) << ',' << fmt("%.6g", r.peak_memory_mib) << ','
            << optional_csv(sky_rms(r.metrics)) << ',' << optional_csv(r.metrics.sky_sampling_rel_rms) << ','
            << optional_csv(sky_p99(r.metrics)) << ',' << optional_csv(r.metrics.sun_energy_err) << ','
            << optional_csv(r.metrics.sun_sampling_err) << ',' << fmt("%.9g", r.metrics.ghi_err) << ','
            << optional_csv(r.metrics.ghi_sampling_err) << ',' << fmt("%.9g", r.metrics.no_sample_fraction) << ','
            << optional_csv(no_sample_rms(r.metrics)) << ',' << r.metrics.sky_pixels << ','
            << r.metrics.saturated_pixels << ',' << r.metrics.underexposed_pixels << ',' << r.metrics.non_finite_pixels
            << ',' << product_csv_cells(r.products) << join(r.flags, ";") << '\n';
    }
    return out.str();
}

std::string csv(const std::vector<DayProbe>& probes) {
    std::ostringstream out;
    out << "slot_utc,strategy,sun_elevation_deg,frames,bound_frames,capture_s,sky_rel_rms,sun_energy_err,ghi_err,"
           "exposures,bound_exposures,flags\n";
    for (const auto& p : probes) {
        out << p.slot_utc << ',' << p.strategy << ',' << fmt("%.4f", p.sun_elevation_deg) << ',' << p.frames << ','
            << p.bound_frames << ',' << fmt("%.6g", p.capture_s) << ',' << optional_csv(p.sky_rel_rms) << ','
            << optional_csv(p.sun_energy_err) << ',' << fmt("%.9g", p.ghi_err) << ',' << p.exposures << ','
            << p.bound_exposures << ',' << join(p.flags, ";") << '\n';
    }
    return out.str();
}

nlohmann::json to_json(const BenchRow& r) {
    const auto& m = r.metrics;
    nlohmann::json j = {{"scene", r.scene},
                        {"strategy", r.strategy},
                        {"bound_frames", r.bound_frames ? nlohmann::json(*r.bound_frames) : nlohmann::json()},
                        {"merge", r.merge},
                        {"frames", r.frames},
                        {"capture_s", r.capture_s},
                        {"cpu_ms",
                         {{"analysis", r.cpu_ms.analysis},
                          {"merge", r.cpu_ms.merge},
                          {"demosaic", r.cpu_ms.demosaic},
                          {"write", r.cpu_ms.write},
                          {"total", r.cpu_ms.total()},
                          {"products", r.cpu_ms.products}}},
                        {"peak_memory_mib", r.peak_memory_mib},
                        {"sky_rel_rms", optional_json(sky_rms(m))},
                        {"sky_sampling_rel_rms", optional_json(m.sky_sampling_rel_rms)},
                        {"sky_rel_p99", optional_json(sky_p99(m))},
                        {"sun_energy_err", optional_json(m.sun_energy_err)},
                        {"sun_sampling_err", optional_json(m.sun_sampling_err)},
                        {"sun_merge_err", optional_json(m.sun_merge_err)},
                        {"sun_energy_lower_bound", m.sun_energy_lower_bound},
                        {"ghi_err", m.ghi_err},
                        {"ghi_sampling_err", optional_json(m.ghi_sampling_err)},
                        {"ghi_merge_err", optional_json(m.ghi_merge_err)},
                        {"ghi_lower_bound", m.ghi_lower_bound},
                        {"no_sample_fraction", m.no_sample_fraction},
                        {"no_sample_rel_rms", optional_json(no_sample_rms(m))},
                        {"no_sample_scored_pixels", m.no_sample_scored_pixels},
                        {"sky_pixels", m.sky_pixels},
                        {"saturated_pixels", m.saturated_pixels},
                        {"underexposed_pixels", m.underexposed_pixels},
                        {"non_finite_pixels", m.non_finite_pixels},
                        {"scored_pixels", m.scored_pixels},
                        {"ghi_probe_lux", m.ghi_probe_lux},
                        {"ghi_truth_lux", m.ghi_truth_lux},
                        {"sun_energy_probe_lux", m.sun_energy_probe_lux},
                        {"sun_energy_truth_lux", m.sun_energy_truth_lux},
                        {"sun_energy_sampled_lux", m.sun_energy_sampled_lux},
                        {"ghi_sampled_lux", m.ghi_sampled_lux},
                        {"scale_applied", m.scale_applied},
                        {"products_lower_bound", r.products.lower_bound},
                        {"flags", r.flags}};
    for (const auto& c : kProductColumns) j[c.key] = optional_json(r.products.*c.value);
    return j;
}

nlohmann::json to_json(const DaySummary& day) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& r : day.rows) {
        rows.push_back({{"strategy", r.strategy},
                        {"probes", r.probes},
                        {"total_frames", r.total_frames},
                        {"mean_bound_frames", r.mean_bound_frames()},
                        {"mean_excess_frames", r.mean_excess_frames()},
                        {"total_capture_s", r.total_capture_s},
                        {"mean_sky_rel_rms",
                         r.probes > r.probes_without_valid_sky ? nlohmann::json(r.mean_sky_rel_rms) : nlohmann::json()},
                        {"probes_without_valid_sky", r.probes_without_valid_sky},
                        {"mean_no_sample_fraction", r.mean_no_sample_fraction},
                        {"mean_sun_energy_err", optional_json(r.mean_sun_energy_err)},
                        {"mean_sun_sampling_abs_err", optional_json(r.mean_sun_sampling_abs_err)},
                        {"mean_ghi_err", r.mean_ghi_err},
                        {"mean_ghi_sampling_abs_err", optional_json(r.mean_ghi_sampling_abs_err)},
                        {"total_cpu_ms", r.total_cpu_ms}});
    }
    auto difference = [](const PairedDifference& d) {
        return nlohmann::json{
            {"pairs", d.pairs}, {"mean", d.mean}, {"half_interval_95", d.half_interval_95}, {"lower", d.lower}};
    };
    nlohmann::json paired = nlohmann::json::array();
    for (const auto& c : paired_comparisons(day)) {
        paired.push_back({{"strategy", c.strategy},
                          {"baseline", c.baseline},
                          {"sky_rel_rms", difference(c.sky_rel_rms)},
                          {"sun_energy_err", difference(c.sun_energy_err)},
                          {"ghi_err", difference(c.ghi_err)}});
    }
    return {{"date", day.date},
            {"interval_s", day.interval_s},
            {"latitude_deg", day.latitude_deg},
            {"longitude_deg", day.longitude_deg},
            {"slots", day.slots},
            {"night_skipped", day.night_skipped},
            {"strategies", rows},
            {"paired", paired}};
}

void write_text_file(const std::filesystem::path& path, const std::string& text) {
    write_file_atomically(path, std::span(reinterpret_cast<const unsigned char*>(text.data()), text.size()));
}

}  // namespace skyprobe::bench
