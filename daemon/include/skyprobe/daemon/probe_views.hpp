// What the dashboard shows of each probe beyond its catalog row: where the compass points and the
// sun (ephemeris and measured) fall on the preview, the tone curve it was drawn with, its column of
// the day's sky strip, and its thumbnail. Computed once per probe (from the probe in memory when
// it is archived, else from its EXR) and kept in bounded caches shared by the HTTP threads.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe::daemon {

// Height of a sky-strip column: the meridian from the northern to the southern horizon.
inline constexpr int kSkyStripHeightPx = 128;
// Width of a thumbnail (`{id}.jpg?size=thumb`).
inline constexpr int kThumbnailWidthPx = 160;
// The sun counts as measured (visible) when the image's peak reaches this: the unobscured disc is
// ~1e9 cd/m², the brightest cloud edges and aureole stay below it.
inline constexpr double kSunVisiblePeak_cd_m2 = 1e6;

struct ProbeView {
    nlohmann::json json;  // the /api/v1/probes/{id}/view answer
    std::vector<std::array<unsigned char, 3>> strip_column;
};

ProbeView make_probe_view(std::int64_t id, const Probe& probe);

class ProbeViews {
public:
    explicit ProbeViews(std::size_t max_views = 4096, std::size_t max_thumbnails = 512)
        : max_views_(max_views), max_thumbnails_(max_thumbnails) {}
    // From a probe in memory (the archive writer's, as it commits it).
    ProbeView remember(std::int64_t id, const Probe& probe);
    // Cached, else computed from the probe's EXR. Throws ProbeFileError / StorageError.
    ProbeView view(const Archive& archive, const ProbeRow& row);
    std::string thumbnail(const Archive& archive, const ProbeRow& row);
    // One column per probe, in the order given, kSkyStripHeightPx high, as a JPEG.
    std::vector<unsigned char> sky_strip(const Archive& archive, const std::vector<ProbeRow>& rows);

private:
    template <class Map, class Value>
    void insert_bounded(Map& map, std::size_t bound, std::int64_t id, Value value);
    std::size_t max_views_;
    std::size_t max_thumbnails_;
    std::mutex mutex_;
    std::map<std::int64_t, ProbeView> views_;      // the oldest (smallest id) evicted first
    std::map<std::int64_t, std::string> thumbs_;  // likewise
};

}  // namespace skyprobe::daemon
