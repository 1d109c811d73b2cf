#include "skyprobe/bench/paired.hpp"

#include <cmath>
#include <map>
#include <optional>

#include "skyprobe/hdr/integrals.hpp"

namespace skyprobe::bench {
namespace {

// Which error of a probe is compared (empty where the probe has none).
using Error = std::optional<double> (*)(const DayProbe&);

PairedDifference paired(const std::map<std::string, const DayProbe*>& baseline,
                        const std::vector<const DayProbe*>& probes, Error error) {
    std::vector<double> differences;
    PairedDifference d;
    for (const DayProbe* p : probes) {
        const auto at = baseline.find(p->slot_utc);
        if (at == baseline.end()) continue;
        const auto mine = error(*p), theirs = error(*at->second);
        if (!mine || !theirs) continue;
        differences.push_back(*mine - *theirs);
        d.lower += *mine < *theirs;
    }
    d.pairs = static_cast<int>(differences.size());
    if (differences.empty()) return d;
    NeumaierSum sum;
    for (const double x : differences) sum.add(x);
    d.mean = sum.value() / d.pairs;
    if (d.pairs > 1) {
        NeumaierSum squares;
        for (const double x : differences) squares.add((x - d.mean) * (x - d.mean));
        const double standard_deviation = std::sqrt(squares.value() / (d.pairs - 1));
        d.half_interval_95 = 1.96 * standard_deviation / std::sqrt(static_cast<double>(d.pairs));
    }
    return d;
}

}  // namespace

std::vector<PairedComparison> paired_comparisons(const DaySummary& day) {
    std::vector<PairedComparison> out;
    if (day.rows.size() < 2) return out;
    const std::string& baseline_name = day.rows.front().strategy;
    std::map<std::string, const DayProbe*> baseline;
    for (const auto& p : day.probes) {
        if (p.strategy == baseline_name) baseline.emplace(p.slot_utc, &p);
    }
    for (std::size_t i = 1; i < day.rows.size(); ++i) {
        std::vector<const DayProbe*> probes;
        for (const auto& p : day.probes) {
            if (p.strategy == day.rows[i].strategy) probes.push_back(&p);
        }
        PairedComparison c;
        c.strategy = day.rows[i].strategy;
        c.baseline = baseline_name;
        c.sky_rel_rms = paired(baseline, probes, [](const DayProbe& p) { return p.sky_rel_rms; });
        c.sun_energy_err = paired(baseline, probes, [](const DayProbe& p) { return p.sun_energy_err; });
        c.ghi_err = paired(baseline, probes, [](const DayProbe& p) { return std::optional<double>(p.ghi_err); });
        out.push_back(std::move(c));
    }
    return out;
}

}  // namespace skyprobe::bench
