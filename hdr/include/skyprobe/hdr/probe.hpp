// One HDR probe of sun and sky: calibrated linear RGB in cd/m² plus a validity channel, and the
// metadata that travels with it in the OpenEXR header.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/capture/camera.hpp"
#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/capture/strategy.hpp"

namespace skyprobe {

// Per-pixel validity, stored as its own EXR channel ("validity", half floats holding these integer codes).
enum class Validity : std::uint8_t {
    valid = 0,             // at least one sample inside [underexposed, saturated]
    saturated_all = 1,     // saturated in every frame: the value is a lower bound, the largest
                           // (raw − black)/exposure over the frames (normally the shortest frame's)
    underexposed_all = 2,  // underexposed in every frame: the longest frame's (noisy) estimate
    outside_image = 3,     // outside the fisheye image circle / below the horizon mask: zero
};

struct FrameRecord {
    ExposureSettings settings;
    UtcTime exposure_start{};
    UtcTime exposure_end{};
    double saturated_sky_fraction = 0.0;
    double underexposed_sky_fraction = 0.0;
    std::string reason;  // why the strategy took it ("meter", "underexposed", "saturated", "plan", ...)
};

// The middle of a frame's exposure.
inline UtcTime frame_middle(const FrameRecord& f) { return f.exposure_start + (f.exposure_end - f.exposure_start) / 2; }

struct ProbeMetadata {
    UtcTime capture_start{};
    UtcTime capture_end{};
    Site site;
    std::string strategy;
    std::string calibration_id;
    CameraIdentity camera;
    std::vector<FrameRecord> frames;
    // When the probe shows the sky: the sun's region (pipeline.hpp kProbeSunRegionDeg around the sun
    // at capture_start) as at sun_reference_time, the rest of the sky as at sky_reference_time. On
    // a motion disagreement the merge keeps the first frame's samples, except within the disc's path,
    // where it keeps the frame with the smallest exposure factor, the only one that sees the disc
    // unsaturated. Where that frame measured most of its part, the part is as it saw it and the
    // time is its middle; where it measured little (a bracket from short to long under an
    // overcast: its first frame sees only the sun's surround, its shortest frame no sky at all), the
    // part is as the frames that did measure it saw it, and the time is their weighted moment
    // (pipeline.hpp set_reference_times). With the sun below the horizon there is no disc to see and
    // sun_reference_time is sky_reference_time. On a slow camera the two are tens of seconds apart.
    // A file without them reads back with both at the capture's mid-point.
    UtcTime sky_reference_time{};
    UtcTime sun_reference_time{};
    SunPosition sun;  // ephemeris at sun_reference_time, so it matches the disc in the image
    // By name; ProbeFlag (capture/probe_flag.hpp) lists them. "sun_moment_mixed": the sun region's
    // longer frames disagreed where the shortest frame had no valid sample to say which moment is
    // right, by more than 1% of the region's value (MergedMosaic::sun_region_moment_disagreement),
    // so no single time, sun_reference_time included, describes it.
    std::vector<std::string> flags;
    std::uint64_t motion_dropped_samples = 0;
    std::string software_version;
    // What the next probe's predictive plan needs (header attribute skyprobe:planning, JSON), so a
    // probe file alone is enough to plan from (`skyprobe capture --previous PROBE.exr`).
    std::optional<SkyRadianceSummary> planning;
    // The probe's sky products (skyprobe/products, header attribute skyprobe:products) in their one
    // JSON serialisation, when they were computed before the file was written; empty otherwise.
    std::string products_json;
    bool simulated() const { return camera.simulated; }
};

struct Probe {
    int width_px = 0;
    int height_px = 0;
    std::vector<float> rgb_cd_m2;        // interleaved RGB, width*height*3, linear Rec.709, cd/m²
    std::vector<std::uint8_t> validity;  // width*height, Validity codes
    // Pixel geometry of the probe image (a half-size probe has half the centre and radius).
    FisheyeGeometry fisheye;
    Rgb luminance_weights{0.2126, 0.7152, 0.0722};
    ProbeMetadata metadata;
};

class ProbeFileError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

enum class ExrPixelType { float32, half };

// Writes atomically (temporary file, fsync, rename, fsync dir). ZIP compression. Half output that
// would overflow or flush to zero is refused (ProbeFileError) unless a scale is stored
// (allow_scaled_half): then the header carries skyprobe:halfScale and readers multiply back.
// A full disk (ENOSPC, EDQUOT, EFBIG) is a std::system_error with that errno; other failures
// are ProbeFileError.
void write_probe_exr(const Probe& probe, const std::filesystem::path& path, ExrPixelType type = ExrPixelType::float32,
                     bool allow_scaled_half = false);
// Reads pixels and metadata back. Throws ProbeFileError naming the file.
Probe read_probe_exr(const std::filesystem::path& path);
// Header only (fast): used to re-index files without catalog rows.
ProbeMetadata read_probe_metadata(const std::filesystem::path& path);

}  // namespace skyprobe
