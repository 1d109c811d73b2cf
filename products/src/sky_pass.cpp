#include "sky_pass.hpp"

#include "sky_pass_kernel.hpp"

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

// One run of a row's sky pixels into `c` and `pass`: the kernel, then the rare pixels one by one.
void run_row(const Probe& probe, const ProbeGeometry& g, const SkyPassRequest& rq, const ProbeGeometry::Run& run,
             const CloudReference::Row* clouds, bool avx2, ChunkSums& c, SkyPass& pass) {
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
    const RunSums sums = avx2 ? run_kernel_avx2(in) : run_kernel(in);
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
    const bool avx2 = run_kernel_avx2_available();
    ChunkSums c;
    std::size_t in_chunk = 0;
    for (std::size_t r = begin; r < end; ++r) {
        const ProbeGeometry::Run& run = g.runs()[r];
        if (classify) rq.clouds->fill_row(static_cast<int>(run.y), row);
        run_row(probe, g, rq, run, classify ? &row : nullptr, avx2, c, pass);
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
