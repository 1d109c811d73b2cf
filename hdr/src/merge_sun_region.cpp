#include "merge_sun_region.hpp"

#include <algorithm>
#include <cmath>

namespace skyprobe::merge_kernels {

std::uint64_t sun_row(const Accumulators& a, const SunState& ss, std::size_t j0, const std::uint16_t* raw_row,
                      std::ptrdiff_t acc_shift, int x_begin, int x_end, float dy2, const RowGeometry& g,
                      const FrameParams& fp, const NoiseParams& np, const KeepRank& kr, const FrameTables& ft) {
    std::uint64_t dropped = 0;
    for (int x = x_begin; x < x_end; ++x) {
        const float e = fp.factor * lut_value(fp.lut, rho_of(x, dy2, g));
        const auto i = static_cast<std::size_t>(acc_shift + x);
        const std::size_t j = j0 + static_cast<std::size_t>(x - x_begin);
        const bool had_samples = (a.nflags[i] & kCountMask) != 0;
        const float prior_x = had_samples ? a.sum_d[i] / a.sum_e[i] : 0.0f;
        const int y_raw = raw_row[x];
        const float d = static_cast<float>(y_raw - fp.black_dn);
        const SampleClass seen = y_raw < fp.lo_raw    ? SampleClass::underexposed
                                 : y_raw >= fp.hi_raw ? SampleClass::saturated
                                                      : SampleClass::valid;
        const std::uint8_t authority = ss.frame[j];
        if (authority == kNoFrame || fp.factor < ft.factor[authority]) {
            if (seen != SampleClass::valid && np.motion) {
                dropped += drop_contradicted(a, i, e, {seen, d, static_cast<float>(fp.saturated_dn)}, np);
            }
            ss.frame[j] = fp.index;
            ss.seen[j] = seen;
            ss.e[j] = e;
            ss.d[j] = d;
            if (seen == SampleClass::underexposed) {
                fold_underexposed_reading(ss, j, d, e, true, np);
            } else {
                ss.under_w[j] = 0.0;
                ss.under_wx[j] = 0.0;
            }
        } else if (seen == SampleClass::underexposed && ss.seen[j] == SampleClass::underexposed) {
            fold_underexposed_reading(ss, j, d, e, false, np);
        } else if (seen == SampleClass::valid && ss.seen[j] != SampleClass::valid && np.motion) {
            const float e_auth = ss.e[j];
            const float predicted = d / e * e_auth;
            const float ratio = e_auth / e;
            const AuthorityReading r{ss.seen[j], ss.d[j], ft.saturated_dn[authority]};
            if (contradicts(r, predicted, ratio * ratio * (d * np.inv_gain + np.read_var), np)) {
                ++dropped;
                continue;
            }
        }
        const int n_before = a.nflags[i] & kCountMask;
        const std::uint64_t stepped = step_pixel(a, i, y_raw, e, fp, np, kr);
        dropped += stepped;
        const int n_after = a.nflags[i] & kCountMask;
        // Either the accumulated samples gave way to this one, or this one was dropped.
        const bool replaced = stepped > 0 && had_samples && n_after == 1 && a.keep[i] == fp.index;
        if (stepped > 0) note_dropped(ss, j, replaced ? prior_x : d / e);
        track_sample_time(ss, j, n_before, n_after, replaced, e * fp.weight, fp.middle_s);
    }
    return dropped;
}

RowSpans sun_spans(const SunRegion& region, int width, int height, const std::vector<int>& x_begin,
                   const std::vector<int>& x_end) {
    RowSpans spans;
    spans.begin.assign(static_cast<std::size_t>(height), 0);
    spans.end.assign(static_cast<std::size_t>(height), 0);
    auto clamp_to = [](double v, int hi) { return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(hi))); };
    const int y0 = clamp_to(std::floor(region.y_px - region.radius_px - 1.0), height);
    const int y1 = clamp_to(std::ceil(region.y_px + region.radius_px + 1.0), height);
    const int left = clamp_to(std::floor(region.x_px - region.radius_px - 1.0), width);
    const int right = clamp_to(std::ceil(region.x_px + region.radius_px + 1.0), width);
    for (int y = y0; y < y1; ++y) {
        const auto row = static_cast<std::size_t>(y);
        int begin = x_end[row];
        int end = x_begin[row];
        for (int x = std::max(left, x_begin[row]); x < std::min(right, x_end[row]); ++x) {
            if (region.contains(x, y)) {
                begin = std::min(begin, x);
                end = x + 1;
            }
        }
        if (end > begin) {
            spans.begin[row] = begin;
            spans.end[row] = end;
        }
    }
    return spans;
}

}  // namespace skyprobe::merge_kernels
