// The sky pass's kernel four pixels at a time (AVX2, double lanes), the baseline kernel for a run's
// last pixels. The same arithmetic as run_kernel in sky_pass_kernel.cpp, lane by lane.
#include <immintrin.h>

#include <cstring>

#include "sky_pass_kernel.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/clouds.hpp"

namespace skyprobe::products_detail {

namespace {

using V = __m256d;

__attribute__((target("avx2"))) double lane_sum(V v) {
    const __m128d lo = _mm256_castpd256_pd128(v), hi = _mm256_extractf128_pd(v, 1);
    const __m128d pair = _mm_add_pd(lo, hi);
    return _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)));
}

// Four interleaved triples p[0..11] as three vectors of one channel each (shuffles, not gathers:
// a gather costs several times a load here).
struct Triples {
    V c0, c1, c2;
};
__attribute__((target("avx2"))) Triples deinterleave(const float* p) {
    const __m128 a = _mm_loadu_ps(p), b = _mm_loadu_ps(p + 4), c = _mm_loadu_ps(p + 8);
    // a = x0 y0 z0 x1, b = y1 z1 x2 y2, c = z2 x3 y3 z3
    const __m128 x = _mm_shuffle_ps(_mm_shuffle_ps(a, a, _MM_SHUFFLE(0, 3, 0, 0)),
                                    _mm_shuffle_ps(b, c, _MM_SHUFFLE(0, 1, 0, 2)), _MM_SHUFFLE(2, 0, 2, 0));
    const __m128 y = _mm_shuffle_ps(_mm_shuffle_ps(a, b, _MM_SHUFFLE(0, 0, 0, 1)),
                                    _mm_shuffle_ps(b, c, _MM_SHUFFLE(0, 2, 0, 3)), _MM_SHUFFLE(2, 0, 2, 0));
    const __m128 z = _mm_shuffle_ps(_mm_shuffle_ps(a, b, _MM_SHUFFLE(0, 1, 0, 2)),
                                    _mm_shuffle_ps(c, c, _MM_SHUFFLE(0, 3, 0, 0)), _MM_SHUFFLE(2, 0, 2, 0));
    return {_mm256_cvtps_pd(x), _mm256_cvtps_pd(y), _mm256_cvtps_pd(z)};
}

// Four validity codes, one per 64-bit lane.
__attribute__((target("avx2"))) __m256i codes(const std::uint8_t* v) {
    std::int32_t four;
    std::memcpy(&four, v, sizeof four);
    return _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(four));
}

__attribute__((target("avx2"))) V is_code(__m256i codes, Validity v) {
    return _mm256_castsi256_pd(_mm256_cmpeq_epi64(codes, _mm256_set1_epi64x(static_cast<std::int64_t>(v))));
}

// Nodes ix and ix + 1 of a row's grid, interpolated at fx; `same` when the four lanes share one ix
// (the nodes are a dozen pixels apart: most of the time), which needs no gather.
__attribute__((target("avx2"))) V lerp_nodes(const double* nodes, __m128i ix, V fx, bool same, int ix0) {
    if (same) {
        const V a = _mm256_set1_pd(nodes[ix0]), c = _mm256_set1_pd(nodes[ix0 + 1]);
        return _mm256_add_pd(a, _mm256_mul_pd(fx, _mm256_sub_pd(c, a)));
    }
    // The masked gathers: GCC 12 warns of the unmasked ones' undefined source operand.
    const V all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1)), none = _mm256_setzero_pd();
    const V a = _mm256_mask_i32gather_pd(none, nodes, ix, all, 8),
            c = _mm256_mask_i32gather_pd(none, nodes + 1, ix, all, 8);
    return _mm256_add_pd(a, _mm256_mul_pd(fx, _mm256_sub_pd(c, a)));
}

template <bool kClassify>
__attribute__((target("avx2"))) RunSums kernel(const RunInputs& in) {
    const V w0 = _mm256_set1_pd(in.luminance_weights[0]), w1 = _mm256_set1_pd(in.luminance_weights[1]),
            w2 = _mm256_set1_pd(in.luminance_weights[2]);
    const V s0 = _mm256_set1_pd(in.sun_dir[0]), s1 = _mm256_set1_pd(in.sun_dir[1]), s2 = _mm256_set1_pd(in.sun_dir[2]);
    const V cos_search = _mm256_set1_pd(in.cos_search), cos_exclusion = _mm256_set1_pd(in.cos_exclusion);
    const V zero = _mm256_setzero_pd();
    V ghi = zero, fn = zero, fe = zero, fs = zero, fw = zero, classified_sr = zero, cloud_sr = zero;
    int saturated = 0, near_sun = 0;
    const CloudReference::Row* const row = in.clouds;
    const V inv_spacing = _mm256_set1_pd(kClassify ? row->inv_spacing_px() : 1.0);
    const V white = _mm256_set1_pd(kClassify ? row->white_ratio() : 0.0);
    const V min_channel = _mm256_set1_pd(CloudReference::kMinChannelCdM2);
    const V dark_share = _mm256_set1_pd(CloudReference::kDarkerThanClearShare);
    const V lane_x = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
    const int n4 = in.length / 4 * 4;
    for (int i = 0; i < n4; i += 4) {
        const __m256i v = codes(in.validity + i);
        const float* rgb = in.rgb + 3 * i;
        const float* d = in.direction + 3 * i;
        const auto [r, g, b] = deinterleave(rgb);
        const V l = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(w0, r), _mm256_mul_pd(w1, g)), _mm256_mul_pd(w2, b));
        const V inside =
            _mm256_xor_pd(is_code(v, Validity::outside_image), _mm256_castsi256_pd(_mm256_set1_epi64x(-1)));
        const V omega = _mm256_and_pd(_mm256_loadu_pd(in.omega_sr + i), inside);
        const V e = _mm256_mul_pd(l, omega);
        const auto [east, north, up] = deinterleave(d);
        ghi = _mm256_add_pd(ghi, _mm256_mul_pd(e, up));
        fn = _mm256_add_pd(fn, _mm256_mul_pd(e, _mm256_max_pd(zero, north)));
        fe = _mm256_add_pd(fe, _mm256_mul_pd(e, _mm256_max_pd(zero, east)));
        fs = _mm256_add_pd(fs, _mm256_mul_pd(e, _mm256_max_pd(zero, _mm256_sub_pd(zero, north))));
        fw = _mm256_add_pd(fw, _mm256_mul_pd(e, _mm256_max_pd(zero, _mm256_sub_pd(zero, east))));
        saturated += __builtin_popcount(static_cast<unsigned>(_mm256_movemask_pd(is_code(v, Validity::saturated_all))));
        const V to_sun =
            _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(east, s0), _mm256_mul_pd(north, s1)), _mm256_mul_pd(up, s2));
        near_sun += __builtin_popcount(static_cast<unsigned>(
            _mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd(to_sun, cos_search, _CMP_GE_OQ), inside))));
        if constexpr (kClassify) {
            const V classified =
                _mm256_and_pd(is_code(v, Validity::valid), _mm256_cmp_pd(to_sun, cos_exclusion, _CMP_LT_OQ));
            const V gx = _mm256_mul_pd(_mm256_add_pd(_mm256_set1_pd(in.x_begin + i), lane_x), inv_spacing);
            const __m128i ix = _mm256_cvttpd_epi32(gx);
            const V fx = _mm256_sub_pd(gx, _mm256_cvtepi32_pd(ix));
            const int ix0 = _mm_cvtsi128_si32(ix), ix3 = _mm_extract_epi32(ix, 3);
            const V threshold = lerp_nodes(row->threshold_ratio(), ix, fx, ix0 == ix3, ix0);
            const V clear_l = lerp_nodes(row->clear_luminance_cd_m2(), ix, fx, ix0 == ix3, ix0);
            const V below = _mm256_cmp_pd(_mm256_max_pd(b, min_channel),
                                          _mm256_mul_pd(threshold, _mm256_max_pd(r, min_channel)), _CMP_LT_OQ);
            const V bluer_clear = _mm256_cmp_pd(threshold, white, _CMP_GT_OQ);
            // whiter = (bluer_clear == below)
            const V whiter =
                _mm256_xor_pd(_mm256_xor_pd(bluer_clear, below), _mm256_castsi256_pd(_mm256_set1_epi64x(-1)));
            const V dark = _mm256_cmp_pd(l, _mm256_mul_pd(dark_share, clear_l), _CMP_LT_OQ);
            const V cloud = _mm256_or_pd(whiter, dark);
            const V counted = _mm256_and_pd(classified, omega);
            classified_sr = _mm256_add_pd(classified_sr, counted);
            cloud_sr = _mm256_add_pd(cloud_sr, _mm256_and_pd(cloud, counted));
            const int m_classified = _mm256_movemask_pd(classified), m_cloud = _mm256_movemask_pd(cloud);
            const int m_outside = _mm256_movemask_pd(is_code(v, Validity::outside_image));
            static_assert(static_cast<int>(CloudClass::clear) == 0 && static_cast<int>(CloudClass::cloud) == 1);
            for (int j = 0; j < 4; ++j) {
                const auto unclassified =
                    static_cast<std::uint8_t>((m_outside >> j) & 1 ? CloudClass::not_sky : CloudClass::unknown);
                in.mask[i + j] = (m_classified >> j) & 1 ? static_cast<std::uint8_t>((m_cloud >> j) & 1) : unclassified;
            }
        }
    }
    RunSums sums{lane_sum(ghi),           lane_sum(fn),       lane_sum(fe), lane_sum(fs), lane_sum(fw),
                 lane_sum(classified_sr), lane_sum(cloud_sr), saturated,    near_sun};
    if (n4 < in.length) {
        RunInputs tail = in;
        tail.validity += n4;
        tail.rgb += 3 * n4;
        tail.direction += 3 * n4;
        tail.omega_sr += n4;
        if (tail.mask) tail.mask += n4;
        tail.x_begin += n4;
        tail.length -= n4;
        sums += run_kernel(tail);
    }
    return sums;
}

}  // namespace

RunSums run_kernel_avx2(const RunInputs& in) { return in.mask ? kernel<true>(in) : kernel<false>(in); }

bool run_kernel_avx2_available() { return __builtin_cpu_supports("avx2"); }

}  // namespace skyprobe::products_detail
