#include "skyprobe/capture/raw_io.hpp"

#include <gtest/gtest.h>
#include <tiffio.h>

#include <OpenImageIO/imageio.h>

#include <unistd.h>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

namespace skyprobe {
namespace {

using namespace std::chrono_literals;

RawFrame test_frame(int width = 600, int height = 400, CfaPattern cfa = CfaPattern::rggb(), unsigned seed = 7) {
    RawFrame f;
    f.width_px = width;
    f.height_px = height;
    f.cfa = cfa;
    f.black_level_dn = 256;
    f.white_level_dn = 16380;
    // 12-bit values reported in steps of 4 (Canon 1Ds style), 0..16380.
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> level(0, 4095);
    f.cfa_dn.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    for (auto& v : f.cfa_dn) {
        v = static_cast<std::uint16_t>(level(rng) * 4);
    }
    f.settings = {16.0, 1.0 / 8000, 100};
    f.exposure_start = parse_iso8601("2026-12-13T10:15:00.123Z") + 456789ns;
    f.exposure_end = f.exposure_start + 125us;
    f.camera = {"sim", "skyprobe", "SimCam 1Ds", "SIM-0001", true};
    return f;
}

std::filesystem::path temp_dir() {
    const auto dir =
        std::filesystem::temp_directory_path() / ("skyprobe_raw_io_test_" + std::to_string(::getpid()) + "_" +
                                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

void expect_same_frame(const RawFrame& back, const RawFrame& f) {
    EXPECT_EQ(back.width_px, f.width_px);
    EXPECT_EQ(back.height_px, f.height_px);
    EXPECT_TRUE(back.cfa_dn == f.cfa_dn) << "raw DN differ";
    EXPECT_EQ(back.cfa.name(), f.cfa.name());
    EXPECT_EQ(back.black_level_dn, f.black_level_dn);
    EXPECT_EQ(back.white_level_dn, f.white_level_dn);
    EXPECT_EQ(back.settings.f_number, f.settings.f_number);
    EXPECT_EQ(back.settings.shutter_s, f.settings.shutter_s);  // exactly the nominal value
    EXPECT_EQ(back.settings.iso, f.settings.iso);
    EXPECT_EQ(back.exposure_start, f.exposure_start);
    EXPECT_EQ(back.exposure_end, f.exposure_end);
    EXPECT_EQ(std::chrono::floor<std::chrono::milliseconds>(back.exposure_start),
              std::chrono::floor<std::chrono::milliseconds>(f.exposure_start));
    EXPECT_EQ(back.camera.make, f.camera.make);
    EXPECT_EQ(back.camera.model, f.camera.model);
    EXPECT_EQ(back.camera.serial, f.camera.serial);
    EXPECT_EQ(back.camera.backend, f.camera.backend);
    EXPECT_EQ(back.camera.simulated, f.camera.simulated);
}

std::string error_of(const std::function<void()>& action) {
    try {
        action();
    } catch (const RawFileError& e) {
        return e.what();
    }
    return "(no RawFileError)";
}

// A TIFF written directly with libtiff, to make files our writer refuses to produce.
void write_tiff(const std::filesystem::path& path, int photometric, int samples, bool with_exposure) {
    TIFF* t = TIFFOpen(path.c_str(), "w");
    ASSERT_NE(t, nullptr);
    const std::uint32_t w = 64;
    const std::uint32_t h = 32;
    TIFFSetField(t, TIFFTAG_SUBFILETYPE, 0);
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 16);
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, samples);
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, photometric);
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, h);
    TIFFSetField(t, TIFFTAG_MAKE, "skyprobe");
    TIFFSetField(t, TIFFTAG_MODEL, "Test");
    const std::uint8_t version[4] = {1, 4, 0, 0};
    TIFFSetField(t, TIFFTAG_DNGVERSION, version);
    TIFFSetField(t, TIFFTAG_UNIQUECAMERAMODEL, "skyprobe Test");
    const float matrix[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    TIFFSetField(t, TIFFTAG_COLORMATRIX1, std::uint16_t{9}, matrix);
    if (photometric == 32803) {
        const std::uint16_t repeat[2] = {2, 2};
        const std::uint8_t pattern[4] = {0, 1, 1, 2};
        TIFFSetField(t, TIFFTAG_CFAREPEATPATTERNDIM, repeat);
        TIFFSetField(t, TIFFTAG_CFAPATTERN, std::uint16_t{4}, pattern);
    }
    if (with_exposure) {
        // Exposure tags straight in IFD0 are enough for LibRaw.
        TIFFSetField(t, TIFFTAG_DATETIME, "2026:12:13 10:15:00");
    }
    std::vector<std::uint16_t> pixels(static_cast<std::size_t>(w) * h * static_cast<std::size_t>(samples), 1000);
    TIFFWriteEncodedStrip(t, 0, pixels.data(), static_cast<tmsize_t>(pixels.size() * 2));
    TIFFWriteDirectory(t);
    TIFFClose(t);
}

TEST(RawIo, DngRoundTripsThroughLibRaw) {
    const auto dir = temp_dir();
    const auto path = dir / "frame.dng";
    const auto f = test_frame();
    write_dng(f, path);
    expect_same_frame(read_raw(path), f);
    // No temporary file is left next to it.
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator{}), 1);
    std::filesystem::remove_all(dir);
}

TEST(RawIo, DecodesFromMemory) {
    const auto f = test_frame(320, 200, CfaPattern::from_name("GBRG"), 11);
    const auto bytes = encode_dng(f);
    expect_same_frame(decode_raw(bytes, "memory.dng"), f);
}

TEST(RawIo, RoundTripsOtherPatternsLevelsAndSettings) {
    for (const char* name : {"BGGR", "GRBG", "GBRG"}) {
        auto f = test_frame(64, 48, CfaPattern::from_name(name), 3);
        f.black_level_dn = 0;
        f.white_level_dn = 15000;
        f.settings = {4.0, 1.0 / 30, 400};
        f.camera = {"gphoto2", "Canon", "EOS 5D Mark IV", "serial with spaces %", false};
        expect_same_frame(decode_raw(encode_dng(f), name), f);
    }
    // Every nominal shutter speed and f-number survives EXIF's rationals exactly.
    for (const double s : standard_shutter_speeds_s(1.0 / 8000, 30.0)) {
        auto f = test_frame(32, 32);
        f.settings.shutter_s = s;
        f.exposure_end = f.exposure_start + seconds_to_duration(s);
        EXPECT_EQ(decode_raw(encode_dng(f), "shutter").settings.shutter_s, s) << format_shutter(s);
    }
    for (const double n : standard_f_numbers(2.8, 22)) {
        auto f = test_frame(32, 32);
        f.settings.f_number = n;
        EXPECT_EQ(decode_raw(encode_dng(f), "aperture").settings.f_number, n) << n;
    }
}

// The tags-only read says what the full read says about everything but the pixels and levels.
TEST(RawIo, InfoFromTagsAloneMatchesTheFullRead) {
    const auto dir = temp_dir();
    for (const char* name : {"RGGB", "GBRG"}) {
        auto f = test_frame(96, 64, CfaPattern::from_name(name), 5);
        f.settings = {5.6, 1.0 / 250, 200};
        f.exposure_end = f.exposure_start + 4ms;
        const auto path = dir / (std::string(name) + ".dng");
        write_dng(f, path);
        const RawFileInfo info = read_raw_info(path);
        const RawFrame back = read_raw(path);
        EXPECT_EQ(info.width_px, back.width_px);
        EXPECT_EQ(info.height_px, back.height_px);
        EXPECT_EQ(info.cfa.name(), name);
        EXPECT_EQ(info.settings.f_number, f.settings.f_number);
        EXPECT_EQ(info.settings.shutter_s, f.settings.shutter_s);
        EXPECT_EQ(info.settings.iso, f.settings.iso);
        EXPECT_EQ(info.exposure_start, f.exposure_start);
        EXPECT_EQ(info.exposure_end, f.exposure_end);
        EXPECT_EQ(info.camera.make, f.camera.make);
        EXPECT_EQ(info.camera.model, f.camera.model);
        EXPECT_EQ(info.camera.serial, f.camera.serial);
        EXPECT_EQ(info.camera.backend, f.camera.backend);
        EXPECT_EQ(info.camera.simulated, f.camera.simulated);
    }
    std::filesystem::remove_all(dir);
}

TEST(RawIo, InfoErrorsNameTheFileLikeTheFullRead) {
    const auto dir = temp_dir();
    const auto missing = dir / "missing.dng";
    EXPECT_NE(error_of([&] { read_raw_info(missing); }).find(missing.string()), std::string::npos);
    const auto text = dir / "notes.txt";
    std::ofstream(text) << "this is not a raw file\n";
    EXPECT_NE(error_of([&] { read_raw_info(text); }).find(text.string()), std::string::npos);
    const auto linear = dir / "linear.dng";
    write_tiff(linear, 34892, 3, true);  // no CFA
    EXPECT_NE(error_of([&] { read_raw_info(linear); }).find(linear.string()), std::string::npos);
    const auto no_exif = dir / "no_exposure.dng";
    write_tiff(no_exif, 32803, 1, false);
    const std::string e = error_of([&] { read_raw_info(no_exif); });
    EXPECT_NE(e.find(no_exif.string()), std::string::npos) << e;
    EXPECT_NE(e.find("exposure"), std::string::npos) << e;
    std::filesystem::remove_all(dir);
}

TEST(RawIo, DcrawReadsTheSameDn) {
    if (std::system("command -v dcraw > /dev/null 2>&1") != 0) {
        GTEST_SKIP() << "dcraw is not installed";
    }
    const auto dir = temp_dir();
    const auto path = dir / "frame.dng";
    const auto f = test_frame(96, 64);
    write_dng(f, path);
    // -D: document mode (raw values, no scaling), -4: 16-bit linear, -c: to stdout as PGM.
    const std::string command = "dcraw -D -4 -c '" + path.string() + "' > '" + (dir / "frame.pgm").string() + "'";
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
    std::ifstream pgm(dir / "frame.pgm", std::ios::binary);
    std::string magic;
    int width = 0;
    int height = 0;
    int maxval = 0;
    pgm >> magic >> width >> height >> maxval;
    pgm.get();
    ASSERT_EQ(magic, "P5");
    ASSERT_EQ(width, f.width_px);
    ASSERT_EQ(height, f.height_px);
    std::vector<unsigned char> data(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 2);
    pgm.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(data.size()));
    ASSERT_TRUE(pgm);
    for (std::size_t i = 0; i < f.cfa_dn.size(); ++i) {
        const int dn = data[2 * i] << 8 | data[2 * i + 1];  // PGM is big-endian
        ASSERT_EQ(dn, f.cfa_dn[i]) << "pixel " << i;
    }
    std::filesystem::remove_all(dir);
}

TEST(RawIo, OpenImageIoOpensTheDng) {
    const auto dir = temp_dir();
    const auto path = dir / "frame.dng";
    write_dng(test_frame(128, 96), path);
    auto in = OIIO::ImageInput::open(path.string());
    if (!in) {
        const std::string error = OIIO::geterror();
        std::filesystem::remove_all(dir);
        if (error.find("format") != std::string::npos || error.find("plugin") != std::string::npos) {
            GTEST_SKIP() << "OpenImageIO has no raw reader: " << error;
        }
        FAIL() << error;
    }
    EXPECT_EQ(in->spec().width, 128);
    EXPECT_EQ(in->spec().height, 96);
    in->close();
    std::filesystem::remove_all(dir);
}

TEST(RawIo, ErrorsNameTheFile) {
    const auto dir = temp_dir();
    const auto missing = dir / "missing.dng";
    EXPECT_NE(error_of([&] { read_raw(missing); }).find(missing.string()), std::string::npos);
    EXPECT_NE(error_of([&] { read_raw(dir); }).find(dir.string()), std::string::npos);

    const auto text = dir / "notes.txt";
    std::ofstream(text) << "this is not a raw file\n";
    auto e = error_of([&] { read_raw(text); });
    EXPECT_NE(e.find(text.string()), std::string::npos) << e;

    const auto rgb = dir / "rgb.tif";
    write_tiff(rgb, PHOTOMETRIC_RGB, 3, true);
    e = error_of([&] { read_raw(rgb); });
    EXPECT_NE(e.find(rgb.string()), std::string::npos) << e;

    const auto linear = dir / "linear.dng";
    write_tiff(linear, 34892, 3, true);  // LinearRaw: demosaiced, no CFA
    e = error_of([&] { read_raw(linear); });
    EXPECT_NE(e.find(linear.string()), std::string::npos) << e;

    const auto no_exif = dir / "no_exposure.dng";
    write_tiff(no_exif, 32803, 1, false);
    e = error_of([&] { read_raw(no_exif); });
    EXPECT_NE(e.find(no_exif.string()), std::string::npos) << e;
    EXPECT_NE(e.find("exposure"), std::string::npos) << e;

    // Truncated bytes from memory name the caller's label.
    auto bytes = encode_dng(test_frame(64, 64));
    bytes.resize(200);
    e = error_of([&] { decode_raw(bytes, "camera:capt0001.cr2"); });
    EXPECT_NE(e.find("camera:capt0001.cr2"), std::string::npos) << e;
    e = error_of([&] { decode_raw({}, "empty-download"); });
    EXPECT_NE(e.find("empty-download"), std::string::npos) << e;
    std::filesystem::remove_all(dir);
}

TEST(RawIo, RejectsFramesItCannotWriteFaithfully) {
    auto f = test_frame(32, 32);
    f.cfa_dn.pop_back();
    EXPECT_THROW(encode_dng(f), RawFileError);
    f = test_frame(32, 32);
    f.settings.shutter_s = 0.0;
    EXPECT_THROW(encode_dng(f), RawFileError);
    f = test_frame(32, 32);
    f.white_level_dn = f.black_level_dn;
    EXPECT_THROW(encode_dng(f), RawFileError);
    f = test_frame(32, 32);
    f.exposure_end = f.exposure_start - 1s;
    EXPECT_THROW(encode_dng(f), RawFileError);
    EXPECT_THROW(encode_dng(test_frame(16, 16)), RawFileError);  // below what raw decoders accept
    const auto target = std::filesystem::temp_directory_path() / "skyprobe-no-such-dir" / "x" / "frame.dng";
    const auto e = error_of([&] { write_dng(test_frame(32, 32), target); });
    EXPECT_NE(e.find(target.string()), std::string::npos) << e;
}

}  // namespace
}  // namespace skyprobe
