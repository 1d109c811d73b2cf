#include "skyprobe/capture/probe_flag.hpp"

#include <set>
#include <string>

#include <gtest/gtest.h>

namespace skyprobe {
namespace {

TEST(ProbeFlag, EveryFlagHasOneNameThatParsesBack) {
    std::set<std::string> names;
    for (const ProbeFlag flag : kAllProbeFlags) {
        const std::string name = to_string(flag);
        EXPECT_TRUE(names.insert(name).second) << name << " is the name of two flags";
        EXPECT_EQ(parse_probe_flag(name), flag) << name;
    }
    EXPECT_EQ(parse_probe_flag("sun_clipped"), ProbeFlag::sun_clipped);
    EXPECT_FALSE(parse_probe_flag("sun clipped").has_value());
    EXPECT_FALSE(parse_probe_flag("").has_value());
}

TEST(ProbeFlag, AddedOnceInTheOrderFirstAddedAndJoinedForTheLog) {
    std::vector<std::string> flags;
    EXPECT_EQ(join_flags(flags), "none");
    add_flag(flags, ProbeFlag::plan_extended);
    add_flag(flags, ProbeFlag::sun_clipped);
    add_flag(flags, ProbeFlag::plan_extended);
    add_flag(flags, std::string("sun_clipped"));
    add_flag(flags, std::string("a_name_from_an_older_file"));
    EXPECT_EQ(flags, (std::vector<std::string>{"plan_extended", "sun_clipped", "a_name_from_an_older_file"}));
    EXPECT_TRUE(has_flag(flags, ProbeFlag::sun_clipped));
    EXPECT_FALSE(has_flag(flags, ProbeFlag::long_exposure));
    EXPECT_EQ(join_flags(flags), "plan_extended,sun_clipped,a_name_from_an_older_file");
}

}  // namespace
}  // namespace skyprobe
