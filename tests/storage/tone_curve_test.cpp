// The preview's tone curve on its own: monotonic over a clear day's whole range, white exactly at
// the peak, smooth at middle grey, and a bright pixel never clips into another hue.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "skyprobe/storage/preview.hpp"

namespace skyprobe {
namespace {

// A clear day: the sky's log-average ~6000 cd/m², the sun's core 1.2e9 cd/m².
const ToneCurve kClearDay = ToneCurve::for_range(6000.0, 1.2e9);

TEST(ToneCurve, RisesOverTheWholeRangeAndIsWhiteOnlyAtThePeak) {
    double previous = -1.0;
    for (double l = 1e-3; l < 1.2e9; l *= 1.05) {
        const double d = kClearDay.display(l);
        EXPECT_GT(d, previous) << l;
        EXPECT_LT(d, 1.0) << l;
        previous = d;
    }
    EXPECT_EQ(kClearDay.display(1.2e9), 1.0);
    EXPECT_EQ(kClearDay.display(0.0), 0.0);
    EXPECT_EQ(kClearDay.display(-5.0), 0.0);
    EXPECT_EQ(kClearDay.display(std::nan("")), 0.0);
}

TEST(ToneCurve, MiddleGreyAtTheLogAverageWithoutAKink) {
    EXPECT_NEAR(kClearDay.display(6000.0), ToneCurve::kMiddleGrey, 1e-12);
    const double h = 1e-4;
    const double below = (std::log(kClearDay.display(6000.0)) - std::log(kClearDay.display(6000.0 * (1 - h)))) / h;
    const double above =
        (kClearDay.display(6000.0 * (1 + h)) - kClearDay.display(6000.0)) / (h * ToneCurve::kMiddleGrey);
    EXPECT_NEAR(below, above, 1e-3);
}

TEST(ToneCurve, TheSunIsWhiteAndTheSkyBlue) {
    const double sun[3] = {1.25e9, 1.2e9, 1.1e9};
    const auto white = kClearDay.encode(sun, 1.2e9);
    EXPECT_EQ(white[0], 255);
    EXPECT_EQ(white[1], 255);
    EXPECT_EQ(white[2], 255);
    // A bright, strongly coloured pixel next to the sun: brighter than the sky, its hue kept
    // (red below green below blue), no channel wrapped or clipped to black.
    const double halo[3] = {2e7, 3e7, 6e7};
    const auto h = kClearDay.encode(halo, 0.2126 * 2e7 + 0.7152 * 3e7 + 0.0722 * 6e7);
    EXPECT_LT(h[0], h[1]);
    EXPECT_LE(h[1], h[2]);
    EXPECT_GT(h[0], 100);
    const double sky[3] = {3500.0, 6000.0, 11000.0};
    const auto s = kClearDay.encode(sky, 0.2126 * 3500 + 0.7152 * 6000 + 0.0722 * 11000);
    EXPECT_GT(s[2], s[0] + 40);
    EXPECT_GT(h[0] + h[1] + h[2], s[0] + s[1] + s[2]);
    EXPECT_LT(h[0] + h[1] + h[2], 3 * 255);
}

TEST(ToneCurve, AFlatOrEmptyImageStillHasARange) {
    const ToneCurve flat = ToneCurve::for_range(100.0, 100.0);
    EXPECT_EQ(flat.white_cd_m2, 200.0);
    EXPECT_TRUE(std::isfinite(flat.toe_power));
    const ToneCurve none = ToneCurve::for_range(0.0, 0.0);
    EXPECT_GT(none.white_cd_m2, none.middle_grey_cd_m2);
    EXPECT_TRUE(std::isfinite(none.display(1.0)));
}

}  // namespace
}  // namespace skyprobe
