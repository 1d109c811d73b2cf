// Two strategies of a simulated day compared probe by probe: the paired differences' mean, its 95%
// interval and the count of lower errors, over the slots where both have the error.
#include "skyprobe/bench/paired.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

namespace skyprobe::bench {
namespace {

DayProbe probe(const std::string& strategy, const std::string& slot, std::optional<double> sky,
               std::optional<double> sun, double ghi) {
    DayProbe p;
    p.strategy = strategy;
    p.slot_utc = slot;
    p.sky_rel_rms = sky;
    p.sun_energy_err = sun;
    p.ghi_err = ghi;
    return p;
}

DaySummary two_strategies() {
    DaySummary day;
    day.rows.resize(2);
    day.rows[0].strategy = "paper";
    day.rows[1].strategy = "predictive";
    // Interleaved as the day runs them; the third slot has no sun, the fourth no baseline probe.
    day.probes = {probe("paper", "t1", 0.010, 0.030, 0.010),      probe("predictive", "t1", 0.008, 0.020, 0.012),
                  probe("paper", "t2", 0.020, 0.050, 0.020),      probe("predictive", "t2", 0.021, 0.110, 0.010),
                  probe("paper", "t3", 0.030, std::nullopt, 0.0), probe("predictive", "t3", 0.020, std::nullopt, 0.0),
                  probe("predictive", "t4", 0.500, 0.500, 0.500)};
    return day;
}

TEST(PairedComparison, DifferencesArePairedBySlotOverTheSlotsWhereBothHaveTheError) {
    const auto paired = paired_comparisons(two_strategies());
    ASSERT_EQ(paired.size(), 1u);
    const PairedComparison& c = paired.front();
    EXPECT_EQ(c.strategy, "predictive");
    EXPECT_EQ(c.baseline, "paper");
    // Sun: t1 −0.010, t2 +0.060 (t3 has no sun, t4 no baseline).
    EXPECT_EQ(c.sun_energy_err.pairs, 2);
    EXPECT_NEAR(c.sun_energy_err.mean, 0.025, 1e-12);
    const double sd = std::sqrt((0.035 * 0.035 + 0.035 * 0.035) / 1.0);
    EXPECT_NEAR(c.sun_energy_err.half_interval_95, 1.96 * sd / std::sqrt(2.0), 1e-12);
    EXPECT_EQ(c.sun_energy_err.lower, 1);
    // Sky: −0.002, +0.001, −0.010.
    EXPECT_EQ(c.sky_rel_rms.pairs, 3);
    EXPECT_NEAR(c.sky_rel_rms.mean, -0.011 / 3.0, 1e-12);
    EXPECT_EQ(c.sky_rel_rms.lower, 2);
    // GHI: +0.002, −0.010, 0 (equal is not lower).
    EXPECT_EQ(c.ghi_err.pairs, 3);
    EXPECT_NEAR(c.ghi_err.mean, -0.008 / 3.0, 1e-12);
    EXPECT_EQ(c.ghi_err.lower, 1);
}

TEST(PairedComparison, OnePairHasNoIntervalAndOneStrategyNoComparison) {
    DaySummary day = two_strategies();
    day.probes.resize(2);  // t1 alone
    const auto paired = paired_comparisons(day);
    ASSERT_EQ(paired.size(), 1u);
    EXPECT_EQ(paired.front().sun_energy_err.pairs, 1);
    EXPECT_EQ(paired.front().sun_energy_err.half_interval_95, 0.0);
    day.rows.resize(1);
    EXPECT_TRUE(paired_comparisons(day).empty());
}

TEST(PairedComparison, TheDaysReportsCarryIt) {
    const DaySummary day = two_strategies();
    const std::string md = markdown_table(day);
    EXPECT_NE(md.find("| predictive | paper | -0.367 ± "), std::string::npos) << md;
    EXPECT_NE(md.find(" | 2 of 3 | +2.500 ± "), std::string::npos) << md;
    const nlohmann::json j = to_json(day);
    ASSERT_EQ(j.at("paired").size(), 1u);
    EXPECT_EQ(j.at("paired")[0].at("sun_energy_err").at("pairs"), 2);
    EXPECT_NEAR(j.at("paired")[0].at("sun_energy_err").at("mean").get<double>(), 0.025, 1e-12);
}

}  // namespace
}  // namespace skyprobe::bench
