// Percent-encoding: what each caller keeps, upper-case hex, and decoding as its exact inverse.
#include <gtest/gtest.h>

#include <string>

#include "skyprobe/base/percent_encoding.hpp"

namespace skyprobe {
namespace {

bool alnum_only(unsigned char c) { return (c >= '0' && c <= '9') || (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z'); }

TEST(PercentEncoding, EncodesWhatTheCallerRejectsInUpperCaseHex) {
    EXPECT_EQ(percent_encode("a b%c=d", alnum_only), "a%20b%25c%3Dd");
    EXPECT_EQ(percent_encode(std::string("\x00\xff", 2), alnum_only), "%00%FF");
    EXPECT_EQ(percent_encode("", alnum_only), "");
}

TEST(PercentEncoding, DecodingInvertsEncodingForEveryByte) {
    std::string all;
    for (int b = 0; b < 256; ++b) all += static_cast<char>(b);
    EXPECT_EQ(percent_decode(percent_encode(all, alnum_only)), all);
}

TEST(PercentEncoding, DecodesEitherCaseAndKeepsAStrayPercent) {
    EXPECT_EQ(percent_decode("%3d%3D"), "==");
    EXPECT_EQ(percent_decode("100%"), "100%");
    EXPECT_EQ(percent_decode("%4"), "%4");
    EXPECT_EQ(percent_decode("%zz%41"), "%zzA");
}

}  // namespace
}  // namespace skyprobe
