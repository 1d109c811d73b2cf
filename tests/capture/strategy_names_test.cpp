// The strategies' one list of names: every name makes its strategy, the daemon's are a subset, and
// an unknown name is refused with the list.
#include <algorithm>
#include <stdexcept>

#include <gtest/gtest.h>

#include "skyprobe/capture/strategy.hpp"

namespace skyprobe {
namespace {

CameraCapabilities camera() {
    CameraCapabilities caps;
    caps.shutter_speeds_s = standard_shutter_speeds_s(1.0 / 8000, 30.0);
    caps.f_numbers = standard_f_numbers(2.8, 22.0);
    caps.isos = {100};
    caps.width_px = 64;
    caps.height_px = 64;
    return caps;
}

TEST(StrategyNames, EveryNameMakesItsStrategy) {
    for (const auto& name : strategy_names()) {
        EXPECT_TRUE(is_strategy_name(name));
        const auto s = make_strategy(name, camera(), {}, std::nullopt, UtcTime{});
        ASSERT_TRUE(s) << name;
        EXPECT_EQ(s->name(), name);
    }
}

TEST(StrategyNames, TheDaemonsAreASubsetWithoutTheReferenceBracket) {
    const auto& all = strategy_names();
    for (const auto& name : daemon_strategy_names()) {
        EXPECT_NE(std::find(all.begin(), all.end(), name), all.end()) << name;
    }
    const auto& daemon = daemon_strategy_names();
    EXPECT_EQ(std::find(daemon.begin(), daemon.end(), "bracket1"), daemon.end());
}

TEST(StrategyNames, AnUnknownNameIsRefusedWithTheList) {
    EXPECT_FALSE(is_strategy_name("bracket2"));
    EXPECT_FALSE(is_strategy_name(""));
    try {
        (void)make_strategy("bracket2", camera(), {}, std::nullopt, UtcTime{});
        FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(strategy_name_list()), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace skyprobe
