#include "sky_pass.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "skyprobe/base/parallel_rows.hpp"

namespace skyprobe::products_detail {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
// The pass's share of threads: as many as the merge uses, and a fixed count, so the sums (added
// band by band in order) are the same on every machine.
constexpr int kBands = 2;

void add(SkyPass& into, SkyPass&& band) {
    into.ghi.sum.add(band.ghi.sum);
    into.ghi.lower_bound = into.ghi.lower_bound || band.ghi.lower_bound;
    for (std::size_t f = 0; f < 4; ++f) {
        into.facade[f].sum.add(band.facade[f].sum);
        into.facade[f].lower_bound = into.facade[f].lower_bound || band.facade[f].lower_bound;
    }
    into.near_sun.insert(into.near_sun.end(), band.near_sun.begin(), band.near_sun.end());
    into.saturated_pixels += band.saturated_pixels;
    into.cloud_sr.add(band.cloud_sr);
    into.classified_sr.add(band.classified_sr);
}

// Plain double sums over a chunk of this many pixels (their rounding error stays near 1e-13 of the
// sum), added into the compensated sums chunk by chunk: the compensation's cost is paid per chunk.
constexpr std::size_t kChunkPixels = 4096;

struct ChunkSums {
    double ghi = 0.0;
    std::array<double, 4> facade{0.0, 0.0, 0.0, 0.0};
    double cloud_sr = 0.0, classified_sr = 0.0;
    bool saturated = false;
    std::array<bool, 4> facade_saturated{false, false, false, false};

    void add_to(SkyPass& pass) const {
        pass.ghi.add(ghi, saturated);
        for (std::size_t f = 0; f < 4; ++f) pass.facade[f].add(facade[f], facade_saturated[f]);
        pass.cloud_sr.add(cloud_sr);
        pass.classified_sr.add(classified_sr);
    }
};

// What one run's pixels add: the sums, and the counts that send the run through the rare per-pixel
// path (a saturated pixel's limits, the pixels near the sun).
struct RunSums {
    double ghi = 0.0, north = 0.0, east = 0.0, south = 0.0, west = 0.0, classified_sr = 0.0, cloud_sr = 0.0;
    int saturated = 0, near_sun = 0;
};

struct RunInputs {
    const std::uint8_t* validity;
    const float* rgb;
    const float* direction;
    const double* omega_sr;
    std::uint8_t* mask;  // or null: no classification
    const CloudReference::Row* clouds;
    int x_begin;
    int length;
    std::array<double, 3> luminance_weights;
    std::array<double, 3> sun_dir;
    double cos_search, cos_exclusion;
};

// The per-pixel work, written without data-dependent branches: a sky's pixels go either way at random,
// and a mispredicted branch per pixel would cost more than the pixel's arithmetic.
template <bool kClassify>
RunSums run_kernel(const RunInputs& in) {
    const double w0 = in.luminance_weights[0], w1 = in.luminance_weights[1], w2 = in.luminance_weights[2];
    const double s0 = in.sun_dir[0], s1 = in.sun_dir[1], s2 = in.sun_dir[2];
    const double cos_search = in.cos_search, cos_exclusion = in.cos_exclusion;
    const std::uint8_t* const validity = in.validity;
    const float* const rgb = in.rgb;
    const float* const d = in.direction;
    const double* const omega_sr = in.omega_sr;
    std::uint8_t* const mask = in.mask;
    const CloudReference::Row* const clouds = in.clouds;
    const int n = in.length, x0 = in.x_begin;
    double ghi = 0.0, fn = 0.0, fe = 0.0, fs = 0.0, fw = 0.0, classified_sr = 0.0, cloud_sr = 0.0;
    int saturated = 0, near_sun = 0;
    for (int i = 0; i < n; ++i) {
        const std::uint8_t v = validity[i];
        const double l = w0 * rgb[3 * i] + w1 * rgb[3 * i + 1] + w2 * rgb[3 * i + 2];
        const double inside = v != static_cast<std::uint8_t>(Validity::outside_image) ? 1.0 : 0.0;
        const double omega = omega_sr[i] * inside;
        const double e = l * omega;
        const double east = d[3 * i], north = d[3 * i + 1], up = d[3 * i + 2];
        ghi += e * up;
        fn += e * std::max(0.0, north);
        fe += e * std::max(0.0, east);
        fs += e * std::max(0.0, -north);
        fw += e * std::max(0.0, -east);
        saturated += v == static_cast<std::uint8_t>(Validity::saturated_all) ? 1 : 0;
        const double to_sun = east * s0 + north * s1 + up * s2;
        near_sun += (to_sun >= cos_search) & (inside > 0.0) ? 1 : 0;
        if constexpr (kClassify) {
            const bool classified = (v == static_cast<std::uint8_t>(Validity::valid)) & (to_sun < cos_exclusion);
            const bool cloud = clouds->is_cloud(x0 + i, &rgb[3 * i], l);
            const double counted_sr = classified ? omega : 0.0;
            classified_sr += counted_sr;
            cloud_sr += cloud ? counted_sr : 0.0;
            static_assert(static_cast<int>(CloudClass::clear) == 0 && static_cast<int>(CloudClass::cloud) == 1);
            const std::uint8_t unclassified = v == static_cast<std::uint8_t>(Validity::outside_image)
                                                  ? static_cast<std::uint8_t>(CloudClass::not_sky)
                                                  : static_cast<std::uint8_t>(CloudClass::unknown);
            mask[i] = classified ? static_cast<std::uint8_t>(cloud) : unclassified;
        }
    }
    return {ghi, fn, fe, fs, fw, classified_sr, cloud_sr, saturated, near_sun};
}

// One run of a row's sky pixels into `c` and `pass`: the kernel, then the rare pixels one by one.
void run_row(const Probe& probe, const ProbeGeometry& g, const SkyPassRequest& rq, const ProbeGeometry::Run& run,
             const CloudReference::Row* clouds, ChunkSums& c, SkyPass& pass) {
    const std::size_t o0 = static_cast<std::size_t>(run.y) * static_cast<std::size_t>(probe.width_px) + run.x_begin;
    const RunInputs in{&probe.validity[o0],
                       &probe.rgb_cd_m2[3 * o0],
                       g.direction(run.k_begin),
                       &g.solid_angle_table_sr()[run.k_begin],
                       clouds ? &rq.mask->classes[o0] : nullptr,
                       clouds,
                       static_cast<int>(run.x_begin),
                       static_cast<int>(run.length),
                       probe.luminance_weights,
                       rq.sun_dir,
                       std::cos(kSunSearchDeg * kDeg),
                       std::cos(kCloudSunExclusionDeg * kDeg)};
    const RunSums sums = in.mask ? run_kernel<true>(in) : run_kernel<false>(in);
    c.ghi += sums.ghi;
    c.facade[0] += sums.north;
    c.facade[1] += sums.east;
    c.facade[2] += sums.south;
    c.facade[3] += sums.west;
    c.classified_sr += sums.classified_sr;
    c.cloud_sr += sums.cloud_sr;
    if (sums.saturated == 0 && (sums.near_sun == 0 || !rq.collect_near_sun)) return;
    pass.saturated_pixels += static_cast<std::size_t>(sums.saturated);
    for (int i = 0; i < in.length; ++i) {
        const auto v = static_cast<Validity>(in.validity[i]);
        if (v == Validity::outside_image) continue;
        const float* d = in.direction + 3 * i;
        if (v == Validity::saturated_all) {
            c.saturated = true;
            c.facade_saturated[0] = c.facade_saturated[0] || d[1] > 0.0f;
            c.facade_saturated[1] = c.facade_saturated[1] || d[0] > 0.0f;
            c.facade_saturated[2] = c.facade_saturated[2] || d[1] < 0.0f;
            c.facade_saturated[3] = c.facade_saturated[3] || d[0] < 0.0f;
        }
        if (rq.collect_near_sun && dot(d, rq.sun_dir) >= in.cos_search) {
            pass.near_sun.push_back(
                {run.k_begin + static_cast<std::size_t>(i), luminance(in.rgb + 3 * i, probe.luminance_weights)});
        }
    }
}

// Runs [begin, end) into `pass`.
void run_band(const Probe& probe, const ProbeGeometry& g, const SkyPassRequest& rq, std::size_t begin, std::size_t end,
              SkyPass& pass) {
    const bool classify = rq.clouds != nullptr && rq.mask != nullptr;
    CloudReference::Row row;
    ChunkSums c;
    std::size_t in_chunk = 0;
    for (std::size_t r = begin; r < end; ++r) {
        const ProbeGeometry::Run& run = g.runs()[r];
        if (classify) rq.clouds->fill_row(static_cast<int>(run.y), row);
        run_row(probe, g, rq, run, classify ? &row : nullptr, c, pass);
        in_chunk += run.length;
        if (in_chunk >= kChunkPixels) {
            c.add_to(pass);
            c = ChunkSums{};
            in_chunk = 0;
        }
    }
    c.add_to(pass);
}

}  // namespace

SkyPass run_sky_pass(const Probe& probe, const ProbeGeometry& geometry, const SkyPassRequest& request) {
    // Bands of whole runs holding near-equal shares of the sky's pixels.
    std::array<std::size_t, kBands + 1> first_run{};
    const auto& runs = geometry.runs();
    for (std::size_t b = 1; b < kBands; ++b) {
        const std::size_t k = geometry.size() * b / kBands;
        first_run[b] = static_cast<std::size_t>(
            std::partition_point(runs.begin(), runs.end(), [&](const ProbeGeometry::Run& r) { return r.k_begin < k; }) -
            runs.begin());
    }
    first_run[kBands] = runs.size();
    std::array<SkyPass, kBands> bands;
    run_in_bands(kBands, [&](int band) {
        const auto b = static_cast<std::size_t>(band);
        run_band(probe, geometry, request, first_run[b], first_run[b + 1], bands[b]);
    });
    SkyPass pass = std::move(bands[0]);
    for (std::size_t b = 1; b < kBands; ++b) add(pass, std::move(bands[b]));
    return pass;
}

MeasuredValue cloud_fraction(const SkyPass& pass) {
    if (!(pass.classified_sr.value() > 0.0)) {
        return MeasuredValue::not_available("no sky pixel with a valid sample to classify");
    }
    return MeasuredValue::of(pass.cloud_sr.value() / pass.classified_sr.value());
}

}  // namespace skyprobe::products_detail
