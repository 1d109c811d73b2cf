// The shared OpenEXR RGB reader/writer (simulator truth, env maps, the bench's scoring), checked
// against files written and read by an independent implementation (OpenImageIO).
#include "skyprobe/base/exr_rgb.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <vector>

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir() {
    const auto dir = fs::temp_directory_path() / ("skyprobe_exr_rgb_test_" + std::to_string(::getpid()) + "_" +
                                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

void write_with_oiio(const fs::path& p, int w, int h, const std::vector<std::string>& channels,
                     const std::vector<float>& pixels, OIIO::TypeDesc type = OIIO::TypeDesc::FLOAT) {
    OIIO::ImageSpec spec(w, h, static_cast<int>(channels.size()), type);
    spec.channelnames = channels;
    auto out = OIIO::ImageOutput::create(p.string());
    ASSERT_TRUE(out);
    ASSERT_TRUE(out->open(p.string(), spec));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()));
    ASSERT_TRUE(out->close());
}

std::string error_of(const std::function<void()>& action) {
    try {
        action();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "(no exception)";
}

TEST(ExrRgb, RoundTripsExtremeFloatsAndAttributesReadableByOpenImageIO) {
    const auto dir = temp_dir();
    const int w = 5, h = 3;
    std::vector<float> rgb(static_cast<std::size_t>(w * h * 3));
    for (std::size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<float>(std::pow(10.0, -4.0 + 0.5 * i));
    rgb[0] = std::numeric_limits<float>::denorm_min();
    rgb[1] = 3.0e38f;
    const auto path = dir / "rgb.exr";
    write_exr_rgb(path, w, h, rgb, {{"skyprobe:units", "cd/m2"}});
    EXPECT_TRUE(is_openexr_file(path));
    EXPECT_EQ(exr_channel_names(path), (std::vector<std::string>{"B", "G", "R"}));  // OpenEXR sorts them

    const ExrRgbImage back = read_exr_rgb(path);
    EXPECT_EQ(back.width_px, w);
    EXPECT_EQ(back.height_px, h);
    EXPECT_EQ(back.rgb, rgb);  // float32 stored as is: bit-exact

    auto in = OIIO::ImageInput::open(path.string());
    ASSERT_TRUE(in) << OIIO::geterror();
    EXPECT_EQ(in->spec().get_string_attribute("skyprobe:units"), "cd/m2");
    std::vector<float> oiio(rgb.size());
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, oiio.data()));
    EXPECT_EQ(oiio, rgb);
    fs::remove_all(dir);
}

TEST(ExrRgb, ReadsHalfChannelsAndALuminanceOnlyFileAsGrey) {
    const auto dir = temp_dir();
    const auto half = dir / "half.exr";
    write_with_oiio(half, 2, 1, {"R", "G", "B"}, {1.f, 2.f, 4.f, 0.5f, 0.25f, 8.f}, OIIO::TypeDesc::HALF);
    EXPECT_EQ(read_exr_rgb(half).rgb, (std::vector<float>{1.f, 2.f, 4.f, 0.5f, 0.25f, 8.f}));

    const auto grey = dir / "y.exr";
    write_with_oiio(grey, 3, 1, {"Y"}, {1.f, 10.f, 100.f});
    const ExrRgbImage g = read_exr_rgb(grey);
    EXPECT_EQ(g.rgb, (std::vector<float>{1.f, 1.f, 1.f, 10.f, 10.f, 10.f, 100.f, 100.f, 100.f}));
    fs::remove_all(dir);
}

TEST(ExrRgb, ErrorsNameTheFileAndWhatIsWrong) {
    const auto dir = temp_dir();
    const auto two = dir / "depth.exr";
    write_with_oiio(two, 2, 2, {"Z", "A"}, std::vector<float>(8, 1.f));
    std::string e = error_of([&] { read_exr_rgb(two); });
    EXPECT_NE(e.find(two.string()), std::string::npos) << e;
    EXPECT_NE(e.find("A, Z"), std::string::npos) << e;  // the channels it does have

    const auto text = dir / "notes.exr";
    std::ofstream(text) << "not an image\n";
    EXPECT_FALSE(is_openexr_file(text));
    EXPECT_FALSE(is_openexr_file(dir / "missing.exr"));
    e = error_of([&] { read_exr_rgb(text); });
    EXPECT_NE(e.find(text.string()), std::string::npos) << e;
    e = error_of([&] { exr_channel_names(text); });
    EXPECT_NE(e.find(text.string()), std::string::npos) << e;

    const std::vector<float> short_rgb(5, 1.f);
    e = error_of([&] { write_exr_rgb(dir / "bad.exr", 2, 1, short_rgb); });
    EXPECT_NE(e.find("bad.exr"), std::string::npos) << e;
    EXPECT_FALSE(fs::exists(dir / "bad.exr"));
    e = error_of([&] { write_exr_rgb(dir / "no_such_dir" / "x.exr", 1, 1, std::vector<float>(3, 1.f)); });
    EXPECT_NE(e.find("x.exr"), std::string::npos) << e;
    fs::remove_all(dir);
}

}  // namespace
}  // namespace skyprobe
