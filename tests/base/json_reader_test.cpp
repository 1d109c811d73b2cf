#include "skyprobe/base/json_reader.hpp"

#include <gtest/gtest.h>

#include "skyprobe/base/host_port.hpp"

namespace skyprobe {
namespace {

using nlohmann::json;

bool has_problem(const std::vector<JsonProblem>& problems, const std::string& key_path, const std::string& words) {
    for (const auto& p : problems) {
        if (p.key_path == key_path && p.message.find(words) != std::string::npos) return true;
    }
    return false;
}

TEST(JsonReader, SyntaxErrorsNameTheLineAndColumn) {
    try {
        (void)parse_json_text("{\n  \"a\": 1,\n  b\n}");
        FAIL();
    } catch (const JsonSyntaxError& e) {
        EXPECT_NE(std::string(e.what()).find("invalid JSON at line 3, column 3"), std::string::npos) << e.what();
    }
    try {
        (void)parse_json_text("{\"a\":\n 1e400}");
        FAIL();
    } catch (const JsonSyntaxError& e) {
        EXPECT_NE(std::string(e.what()).find("number 1e400 at line 2"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("too large for a double"), std::string::npos) << e.what();
    }
}

TEST(JsonReader, AKeyGivenTwiceIsAProblemAtItsPath) {
    const auto problems = find_duplicate_keys(R"({"a": {"b": 1, "b": 2}, "c": [{"d": 1, "d": 1}], "e": 1})");
    ASSERT_EQ(problems.size(), 2u);
    EXPECT_TRUE(has_problem(problems, "a.b", "appears more than once"));
    EXPECT_TRUE(has_problem(problems, "c[].d", "appears more than once"));
    EXPECT_TRUE(find_duplicate_keys(R"({"a": 1, "b": {"a": 1}})").empty());
}

TEST(JsonReader, WrongTypesMissingAndUnknownKeysAreProblemsNamingTheKeyPath) {
    const json j = json::parse(R"({"n": "x", "i": 1.5, "s": 3, "block": {"k": 1, "typo": 2}, "list": [1, "two"]})");
    std::vector<JsonProblem> problems;
    JsonObjectReader r(&j, "", problems);
    double n = 7.0;
    int i = 3;
    std::string s = "kept";
    std::vector<double> list{9.0};
    r.number("n", n);
    r.integer("i", i);
    r.string("s", s);
    r.numbers("list", list);
    r.require("absent");
    JsonObjectReader block = r.child("block");
    int k = 0;
    block.integer("k", k);
    block.finish();
    r.finish();
    EXPECT_TRUE(has_problem(problems, "n", "must be a number, not a string"));
    EXPECT_TRUE(has_problem(problems, "i", "must be an integer, not a number"));
    EXPECT_TRUE(has_problem(problems, "s", "must be a string, not an integer"));
    EXPECT_TRUE(has_problem(problems, "list[1]", "must be a number, not a string"));
    EXPECT_TRUE(has_problem(problems, "absent", "is required"));
    EXPECT_TRUE(has_problem(problems, "block.typo", "unknown key (allowed here: k)"));
    EXPECT_EQ(problems.size(), 6u);
    // A wrong value leaves the output as it was.
    EXPECT_EQ(n, 7.0);
    EXPECT_EQ(i, 3);
    EXPECT_EQ(s, "kept");
    EXPECT_EQ(list, std::vector<double>{9.0});
    EXPECT_EQ(k, 1);
}

TEST(JsonReader, IntegersOutsideTheirTypeAndArraysOfTheWrongSizeAreProblems) {
    const json j = json::parse(R"({"small": 70000, "neg": -1, "three": [1, 2], "ok": [1, 2, 3], "obj": []})");
    std::vector<JsonProblem> problems;
    JsonObjectReader r(&j, "top", problems);
    std::int16_t small = 0;
    unsigned neg = 0;
    std::array<double, 3> three{};
    std::array<double, 3> ok{};
    r.integer("small", small);
    r.integer("neg", neg);
    r.fixed_numbers("three", three);
    r.fixed_numbers("ok", ok);
    JsonObjectReader obj = r.child("obj");
    r.finish();
    EXPECT_TRUE(has_problem(problems, "top.small", "must be at most 32767"));
    EXPECT_TRUE(has_problem(problems, "top.neg", "must be between 0 and"));
    EXPECT_TRUE(has_problem(problems, "top.three", "must be 3 numbers, not 2"));
    EXPECT_TRUE(has_problem(problems, "top.obj", "must be an object, not an array"));
    EXPECT_EQ(problems.size(), 4u);
    EXPECT_EQ(ok, (std::array<double, 3>{1, 2, 3}));
}

TEST(JsonReader, NullClearsAnOptionalAndAnAbsentKeyLeavesIt) {
    const json j = json::parse(R"({"cleared": null, "bad": "x"})");
    std::vector<JsonProblem> problems;
    JsonObjectReader r(&j, "", problems);
    std::optional<double> cleared = 1.0;
    std::optional<double> absent = 2.0;
    std::optional<int> bad = 3;
    r.optional_number("cleared", cleared);
    r.optional_number("absent", absent);
    r.optional_integer("bad", bad);
    r.finish();
    EXPECT_FALSE(cleared.has_value());
    EXPECT_EQ(absent, 2.0);
    EXPECT_EQ(bad, 3);
    EXPECT_EQ(problems.size(), 1u);
}

TEST(HostPort, HostsPortsAndBracketedV6) {
    EXPECT_EQ(split_host("[::1]:80", "x"), (std::pair<std::string, std::string>{"::1", "80"}));
    EXPECT_EQ(split_host("host:80:81", "x"), (std::pair<std::string, std::string>{"host", "80:81"}));
    EXPECT_EQ(split_host("host", "x"), (std::pair<std::string, std::string>{"host", ""}));
    EXPECT_THROW((void)split_host("[::1", "x"), std::invalid_argument);
    EXPECT_TRUE(valid_host("camera.local"));
    EXPECT_FALSE(valid_host("a b"));
    EXPECT_FALSE(valid_host(""));
    EXPECT_EQ(parse_port_number("0", "x", true), 0);
    EXPECT_THROW((void)parse_port_number("0", "x", false), std::invalid_argument);
    EXPECT_THROW((void)parse_port_number("65536", "x", true), std::invalid_argument);
    try {
        (void)parse_port_number("8o", "listen 8o", true);
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("listen 8o"), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace skyprobe
