#include <gtest/gtest.h>

#include <OpenEXR/ImfDoubleAttribute.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStandardAttributes.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/hdr/probe_json.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

class ExrTest : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() / ("skyprobe_exr_test_" + std::to_string(::getpid()) + "_" +
                                            ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }
    fs::path dir_;
};

ProbeMetadata sample_metadata() {
    ProbeMetadata m;
    m.capture_start = UtcTime{} + std::chrono::seconds(1797150000) + std::chrono::nanoseconds(123456789);
    m.capture_end = m.capture_start + std::chrono::milliseconds(8250);
    m.site = {47.3769, 8.5417, 408.0};
    m.strategy = "predictive";
    m.calibration_id = "sim-5d2-2026";
    m.camera = {"sim", "Canon", "EOS 5D Mark II", "SIM-0001", true};
    for (int k = 0; k < 3; ++k) {
        FrameRecord f;
        f.settings = {k < 2 ? 4.0 : 16.0, 1.0 / (1 << (3 * k)), 100};
        f.exposure_start = m.capture_start + std::chrono::seconds(2 * k);
        f.exposure_end = f.exposure_start + std::chrono::milliseconds(500);
        f.saturated_sky_fraction = 0.01 * k;
        f.underexposed_sky_fraction = 0.3 - 0.1 * k;
        f.reason = k == 0 ? "meter" : "saturated";
        m.frames.push_back(f);
    }
    m.sky_reference_time = m.frames.front().exposure_start + std::chrono::milliseconds(250);
    m.sun_reference_time =
        m.frames.back().exposure_start + std::chrono::microseconds(62500) + std::chrono::nanoseconds(7);
    m.sun = {151.25, 18.5, 18.55, 0.9842};
    m.flags = {"sun_clipped", "fell_back_to_paper"};
    m.motion_dropped_samples = 12345678901ull;
    m.software_version = "0.1.0-test";
    return m;
}

// A probe spanning lo..hi cd/m² log-uniformly inside its circle, with a validity pattern.
Probe extreme_probe(int w, int h, double lo, double hi, std::uint32_t seed = 1) {
    Probe p;
    p.width_px = w;
    p.height_px = h;
    p.rgb_cd_m2.assign(static_cast<std::size_t>(3 * w * h), 0.0f);
    p.validity.assign(static_cast<std::size_t>(w * h), static_cast<std::uint8_t>(Validity::outside_image));
    p.fisheye = {w / 2.0, h / 2.0, h / 2.0 - 1.0, 12.5};
    p.luminance_weights = {0.25, 0.7, 0.05};
    p.metadata = sample_metadata();
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(std::log(lo), std::log(hi));
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            if (std::hypot(x + 0.5 - p.fisheye.center_x_px, y + 0.5 - p.fisheye.center_y_px) > p.fisheye.radius_px) {
                continue;
            }
            const std::size_t o = static_cast<std::size_t>(y * w + x);
            for (int c = 0; c < 3; ++c) {
                p.rgb_cd_m2[3 * o + static_cast<std::size_t>(c)] = static_cast<float>(std::exp(u(rng)));
            }
            p.validity[o] = static_cast<std::uint8_t>((x + y) % 3);
        }
    }
    // The extremes themselves: the sun and the night sky.
    const std::size_t c = static_cast<std::size_t>((h / 2) * w + w / 2);
    p.rgb_cd_m2[3 * c] = static_cast<float>(hi);
    p.rgb_cd_m2[3 * c + 3] = static_cast<float>(lo);
    return p;
}

void expect_metadata_equal(const ProbeMetadata& a, const ProbeMetadata& b) {
    EXPECT_EQ(a.capture_start, b.capture_start);
    EXPECT_EQ(a.capture_end, b.capture_end);
    EXPECT_EQ(a.sky_reference_time, b.sky_reference_time);
    EXPECT_EQ(a.sun_reference_time, b.sun_reference_time);
    EXPECT_EQ(a.site.latitude_deg, b.site.latitude_deg);
    EXPECT_EQ(a.site.longitude_deg, b.site.longitude_deg);
    EXPECT_EQ(a.site.elevation_m, b.site.elevation_m);
    EXPECT_EQ(a.strategy, b.strategy);
    EXPECT_EQ(a.calibration_id, b.calibration_id);
    EXPECT_EQ(a.camera.backend, b.camera.backend);
    EXPECT_EQ(a.camera.make, b.camera.make);
    EXPECT_EQ(a.camera.model, b.camera.model);
    EXPECT_EQ(a.camera.serial, b.camera.serial);
    EXPECT_EQ(a.simulated(), b.simulated());
    ASSERT_EQ(a.frames.size(), b.frames.size());
    for (std::size_t k = 0; k < a.frames.size(); ++k) {
        EXPECT_EQ(a.frames[k].settings, b.frames[k].settings);
        EXPECT_EQ(a.frames[k].exposure_start, b.frames[k].exposure_start);
        EXPECT_EQ(a.frames[k].exposure_end, b.frames[k].exposure_end);
        EXPECT_EQ(a.frames[k].saturated_sky_fraction, b.frames[k].saturated_sky_fraction);
        EXPECT_EQ(a.frames[k].underexposed_sky_fraction, b.frames[k].underexposed_sky_fraction);
        EXPECT_EQ(a.frames[k].reason, b.frames[k].reason);
    }
    EXPECT_EQ(a.sun.azimuth_deg, b.sun.azimuth_deg);
    EXPECT_EQ(a.sun.elevation_deg, b.sun.elevation_deg);
    EXPECT_EQ(a.sun.apparent_elevation_deg, b.sun.apparent_elevation_deg);
    EXPECT_EQ(a.sun.distance_au, b.sun.distance_au);
    EXPECT_EQ(a.flags, b.flags);
    EXPECT_EQ(a.motion_dropped_samples, b.motion_dropped_samples);
    EXPECT_EQ(a.software_version, b.software_version);
}

std::size_t files_in(const fs::path& dir) {
    return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

TEST_F(ExrTest, Float32RoundTripOfAnExtremeProbeIsExactWithAllMetadata) {
    const Probe p = extreme_probe(96, 64, 1e-4, 1e10);
    const fs::path file = dir_ / "probe.exr";
    write_probe_exr(p, file);
    EXPECT_EQ(files_in(dir_), 1u);  // no temporary left behind
    const Probe q = read_probe_exr(file);
    ASSERT_EQ(q.width_px, p.width_px);
    ASSERT_EQ(q.height_px, p.height_px);
    EXPECT_EQ(q.rgb_cd_m2, p.rgb_cd_m2);
    EXPECT_EQ(q.validity, p.validity);
    EXPECT_EQ(q.fisheye.center_x_px, p.fisheye.center_x_px);
    EXPECT_EQ(q.fisheye.radius_px, p.fisheye.radius_px);
    EXPECT_EQ(q.fisheye.north_azimuth_deg, p.fisheye.north_azimuth_deg);
    EXPECT_EQ(q.luminance_weights, p.luminance_weights);
    expect_metadata_equal(q.metadata, p.metadata);
    expect_metadata_equal(read_probe_metadata(file), p.metadata);

    // OpenEXR's own standard attributes, read with the library directly.
    Imf::InputFile in(file.c_str());
    const Imf::Header& h = in.header();
    ASSERT_TRUE(Imf::hasCapDate(h));
    EXPECT_EQ(Imf::capDate(h), "2026:12:13 08:20:00");
    EXPECT_EQ(Imf::utcOffset(h), 0.0f);
    EXPECT_FLOAT_EQ(Imf::latitude(h), 47.3769f);
    EXPECT_FLOAT_EQ(Imf::longitude(h), 8.5417f);
    EXPECT_FLOAT_EQ(Imf::altitude(h), 408.0f);
    EXPECT_TRUE(Imf::hasChromaticities(h));
    EXPECT_EQ(Imf::whiteLuminance(h), 1.0f);
    EXPECT_EQ(h.compression(), Imf::ZIP_COMPRESSION);
    EXPECT_NE(h.findTypedAttribute<Imf::StringAttribute>("skyprobe:frames"), nullptr);
    EXPECT_EQ(h.findTypedAttribute<Imf::StringAttribute>("skyprobe:units")->value(), "cd/m^2");
    EXPECT_EQ(h.findTypedAttribute<Imf::StringAttribute>("skyprobe:simulated")->value(), "true");
    EXPECT_EQ(h.findTypedAttribute<Imf::DoubleAttribute>("skyprobe:frame.2.f_number")->value(), 16.0);
}

// The next probe's predictive plan is read from this header, white level included.
TEST_F(ExrTest, ThePlanningSummaryRoundTripsWithTheCamerasWhiteLevel) {
    Probe p = extreme_probe(32, 32, 1e-2, 1e6);
    SkyRadianceSummary plan;
    plan.captured_at = p.metadata.capture_start;
    plan.low_dn_per_exposure = 12.5;
    plan.high_dn_per_exposure = 3.25e6;
    plan.peak_dn_per_exposure = 7.5e9;
    plan.peak_is_lower_bound = true;
    plan.beyond_disc_dn_per_exposure = 3.25e7;
    plan.disc_zone_sites = 113;
    plan.brightest_site_dn_per_exposure = 4.5e9;
    plan.white_level_dn = 4095;
    p.metadata.planning = plan;
    const fs::path file = dir_ / "planned.exr";
    write_probe_exr(p, file);
    const auto q = read_probe_metadata(file).planning;
    ASSERT_TRUE(q.has_value());
    EXPECT_EQ(q->captured_at, plan.captured_at);
    EXPECT_EQ(q->low_dn_per_exposure, plan.low_dn_per_exposure);
    EXPECT_EQ(q->high_dn_per_exposure, plan.high_dn_per_exposure);
    EXPECT_EQ(q->peak_dn_per_exposure, plan.peak_dn_per_exposure);
    EXPECT_TRUE(q->peak_is_lower_bound);
    EXPECT_EQ(q->beyond_disc_dn_per_exposure, plan.beyond_disc_dn_per_exposure);
    EXPECT_EQ(q->disc_zone_sites, 113u);
    EXPECT_EQ(q->brightest_site_dn_per_exposure, plan.brightest_site_dn_per_exposure);
    EXPECT_EQ(q->white_level_dn, 4095);
}

// A summary written before the fields beyond the disc and the brightest site were recorded reads
// them as 0, unknown to the planner; a recorded field of the wrong type is an error.
TEST(PlanningJson, FieldsAbsentFromAnOlderSummaryReadAsUnknown) {
    nlohmann::json j = {{"captured_at_ns", "1782000000000000000"},
                        {"low_dn_per_exposure", 2.0e4},
                        {"high_dn_per_exposure", 2.0e6},
                        {"peak_dn_per_exposure", 1.5e10},
                        {"peak_is_lower_bound", false}};
    const SkyRadianceSummary s = planning_from_json(j);
    EXPECT_EQ(s.captured_at.time_since_epoch().count(), 1782000000000000000);
    EXPECT_EQ(s.beyond_disc_dn_per_exposure, 0.0);
    EXPECT_EQ(s.disc_zone_sites, 0u);
    EXPECT_EQ(s.brightest_site_dn_per_exposure, 0.0);
    EXPECT_EQ(s.white_level_dn, 0);
    EXPECT_EQ(planning_from_json(planning_json(s)).peak_dn_per_exposure, 1.5e10);
    j["high_dn_per_exposure"] = "bright";
    EXPECT_THROW(planning_from_json(j), nlohmann::json::exception);
    j.erase("high_dn_per_exposure");
    EXPECT_THROW(planning_from_json(j), nlohmann::json::exception);
}

TEST_F(ExrTest, HalfWithinRangeRoundTripsWithinATenthOfAPercent) {
    const Probe p = extreme_probe(64, 48, 1e-3, 6e4);
    const fs::path file = dir_ / "half.exr";
    write_probe_exr(p, file, ExrPixelType::half);
    const Probe q = read_probe_exr(file);
    for (std::size_t i = 0; i < p.rgb_cd_m2.size(); ++i) {
        ASSERT_LE(std::abs(q.rgb_cd_m2[i] - p.rgb_cd_m2[i]), 1e-3 * p.rgb_cd_m2[i]) << i;
    }
    EXPECT_EQ(q.validity, p.validity);
}

TEST_F(ExrTest, HalfBeyondRangeIsRefusedOrScaled) {
    // 1e2 .. 1e10: 26.6 stops, fits half only with a scale.
    const Probe bright = extreme_probe(64, 48, 1e2, 1e10);
    const fs::path file = dir_ / "bright.exr";
    try {
        write_probe_exr(bright, file, ExrPixelType::half);
        FAIL() << "half output of a 1e10 sun was not refused";
    } catch (const ProbeFileError& e) {
        EXPECT_NE(std::string(e.what()).find("half_range_exceeded"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
    }
    EXPECT_EQ(files_in(dir_), 0u);
    write_probe_exr(bright, file, ExrPixelType::half, true);
    const Probe q = read_probe_exr(file);
    for (std::size_t i = 0; i < bright.rgb_cd_m2.size(); ++i) {
        ASSERT_LE(std::abs(q.rgb_cd_m2[i] - bright.rgb_cd_m2[i]), 1e-3 * bright.rgb_cd_m2[i]) << i;
    }
    Imf::InputFile in(file.c_str());
    ASSERT_NE(in.header().findTypedAttribute<Imf::DoubleAttribute>("skyprobe:halfScale"), nullptr);

    // The night sky and the sun in one probe: 1e-4 .. 1e10 is 47 stops; half cannot hold it at all.
    const Probe extreme = extreme_probe(64, 48, 1e-4, 1e10);
    for (bool allow : {false, true}) {
        try {
            write_probe_exr(extreme, dir_ / "extreme.exr", ExrPixelType::half, allow);
            FAIL() << "a 47-stop probe was written as half";
        } catch (const ProbeFileError& e) {
            EXPECT_NE(std::string(e.what()).find("half_range_exceeded"), std::string::npos) << e.what();
        }
    }
    EXPECT_FALSE(fs::exists(dir_ / "extreme.exr"));
}

// A copy of `from` with the named header attributes removed, pixels untouched.
// A fresh header with every attribute but `names` (OpenEXR 3.1's Header::erase leaks the attribute it
// removes, which the sanitizer build reports).
void copy_without(const fs::path& from, const fs::path& to, const std::vector<std::string>& names) {
    Imf::InputFile in(from.c_str());
    const Imf::Header& source = in.header();
    Imf::Header header(source.displayWindow(), source.dataWindow(), source.pixelAspectRatio(),
                       source.screenWindowCenter(), source.screenWindowWidth(), source.lineOrder(),
                       source.compression());
    for (auto it = source.begin(); it != source.end(); ++it) {
        if (std::find(names.begin(), names.end(), it.name()) == names.end()) header.insert(it.name(), it.attribute());
    }
    Imf::OutputFile out(to.c_str(), header);
    out.copyPixels(in);
}

TEST_F(ExrTest, ReferenceTimesAreInTheHeaderAndOlderFilesReadAsTheCaptureMidpoint) {
    const Probe p = extreme_probe(64, 48, 1.0, 1e5);
    const fs::path file = dir_ / "probe.exr";
    write_probe_exr(p, file);
    {
        Imf::InputFile in(file.c_str());
        const auto* sun = in.header().findTypedAttribute<Imf::StringAttribute>("skyprobe:sunReferenceTime");
        ASSERT_NE(sun, nullptr);
        EXPECT_EQ(sun->value(), format_iso8601_utc(p.metadata.sun_reference_time));
        const auto* sky = in.header().findTypedAttribute<Imf::StringAttribute>("skyprobe:skyReferenceTime");
        ASSERT_NE(sky, nullptr);
        EXPECT_EQ(sky->value(), format_iso8601_utc(p.metadata.sky_reference_time));
    }
    // Without the nanosecond form the ISO form is read.
    const fs::path iso_only = dir_ / "iso_only.exr";
    copy_without(file, iso_only, {"skyprobe:skyReferenceTimeNs", "skyprobe:sunReferenceTimeNs"});
    const ProbeMetadata a = read_probe_metadata(iso_only);
    EXPECT_EQ(a.sun_reference_time, parse_iso8601(format_iso8601_utc(p.metadata.sun_reference_time)));
    EXPECT_EQ(a.sky_reference_time, parse_iso8601(format_iso8601_utc(p.metadata.sky_reference_time)));
    EXPECT_LT(std::abs(duration_to_seconds(a.sun_reference_time - p.metadata.sun_reference_time)), 1e-3);
    // A probe written before the attributes existed: both at the capture's mid-point.
    const fs::path old = dir_ / "old.exr";
    copy_without(file, old,
                 {"skyprobe:skyReferenceTime", "skyprobe:sunReferenceTime", "skyprobe:skyReferenceTimeNs",
                  "skyprobe:sunReferenceTimeNs"});
    const Probe q = read_probe_exr(old);
    const UtcTime mid = p.metadata.capture_start + (p.metadata.capture_end - p.metadata.capture_start) / 2;
    EXPECT_EQ(q.metadata.sky_reference_time, mid);
    EXPECT_EQ(q.metadata.sun_reference_time, mid);
    EXPECT_EQ(q.rgb_cd_m2, p.rgb_cd_m2);
}

TEST_F(ExrTest, FrameTimesTakeTheApisNamesAndFilesWithTheEarlierNamesStillRead) {
    const Probe p = extreme_probe(64, 48, 1.0, 1e5);
    const fs::path file = dir_ / "probe.exr";
    write_probe_exr(p, file);
    nlohmann::json frames;
    {
        Imf::InputFile in(file.c_str());
        frames =
            nlohmann::json::parse(in.header().findTypedAttribute<Imf::StringAttribute>("skyprobe:frames")->value());
    }
    ASSERT_FALSE(frames.empty());
    for (const char* key : {"exposure_start", "exposure_end", "exposure_start_ns", "exposure_end_ns"}) {
        EXPECT_TRUE(frames[0].contains(key)) << key;
    }
    // The same frames under the names files were written with before: start_ns, end_ns.
    nlohmann::json earlier = nlohmann::json::array();
    for (const auto& f : frames) {
        nlohmann::json e = f;
        e["start_ns"] = e["exposure_start_ns"];
        e["end_ns"] = e["exposure_end_ns"];
        e.erase("exposure_start_ns");
        e.erase("exposure_end_ns");
        earlier.push_back(e);
    }
    const fs::path without = dir_ / "without.exr";
    copy_without(file, without, {"skyprobe:frames"});
    const fs::path old = dir_ / "old_frames.exr";
    {
        Imf::InputFile in(without.c_str());
        Imf::Header header = in.header();
        header.insert("skyprobe:frames", Imf::StringAttribute(earlier.dump()));
        Imf::OutputFile out(old.c_str(), header);
        out.copyPixels(in);
    }
    const ProbeMetadata m = read_probe_metadata(old);
    ASSERT_EQ(m.frames.size(), p.metadata.frames.size());
    for (std::size_t k = 0; k < m.frames.size(); ++k) {
        EXPECT_EQ(m.frames[k].exposure_start, p.metadata.frames[k].exposure_start);
        EXPECT_EQ(m.frames[k].exposure_end, p.metadata.frames[k].exposure_end);
    }
}

TEST_F(ExrTest, CorruptTruncatedAndMissingFilesRaiseProbeFileErrorNamingTheFile) {
    const fs::path good = dir_ / "good.exr";
    write_probe_exr(extreme_probe(64, 48, 1.0, 1e5), good);
    const auto size = fs::file_size(good);

    const fs::path truncated = dir_ / "truncated.exr";
    fs::copy_file(good, truncated);
    fs::resize_file(truncated, size / 2);
    const fs::path garbage = dir_ / "garbage.exr";
    {
        std::ofstream out(garbage, std::ios::binary);
        out << "this is not an OpenEXR file at all";
    }
    const fs::path flipped = dir_ / "flipped.exr";
    fs::copy_file(good, flipped);
    {
        std::fstream io(flipped, std::ios::binary | std::ios::in | std::ios::out);
        io.seekp(static_cast<std::streamoff>(size - 200));
        io.write("\xff\xff\xff\xff\xff\xff\xff\xff", 8);
    }
    for (const fs::path& bad : {truncated, garbage, flipped, dir_ / "missing.exr"}) {
        try {
            read_probe_exr(bad);
            ADD_FAILURE() << bad << " was read without an error";
        } catch (const ProbeFileError& e) {
            EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos) << e.what();
        }
    }
    for (const fs::path& bad : {garbage, dir_ / "missing.exr"}) {
        EXPECT_THROW(read_probe_metadata(bad), ProbeFileError);
    }
    EXPECT_THROW(write_probe_exr(extreme_probe(64, 48, 1.0, 2.0), dir_ / "no" / "such" / "dir.exr"), ProbeFileError);
    Probe inconsistent = extreme_probe(64, 48, 1.0, 2.0);
    inconsistent.validity.pop_back();
    EXPECT_THROW(write_probe_exr(inconsistent, dir_ / "x.exr"), ProbeFileError);
}

}  // namespace
}  // namespace skyprobe
