#include "merge_kernels.hpp"

#include <algorithm>
#include <cstring>

namespace skyprobe::merge_kernels {

SpanResult scalar_row(const Accumulators& a, const std::uint16_t* raw_row, std::ptrdiff_t acc_shift, int x_begin,
                      int x_end, float dy2, const RowGeometry& g, const FrameParams& fp, const NoiseParams& np,
                      const KeepRank& kr) {
    SpanResult r;
    for (int x = x_begin; x < x_end; ++x) {
        const float v = lut_value(fp.lut, rho_of(x, dy2, g));
        const float e = fp.factor * v;
        const auto i = static_cast<std::size_t>(acc_shift + x);
        const int n_before = a.nflags[i] & kCountMask;
        const std::uint64_t dropped = step_pixel(a, i, raw_row[x], e, fp, np, kr);
        r.dropped += dropped;
        const int n_after = a.nflags[i] & kCountMask;
        // Accepted: the count grew, or the sample replaced the accumulated ones (resolve_conflict).
        if (n_after > n_before || (dropped > 0 && n_after == 1 && a.keep[i] == fp.index)) {
            ++r.accepted;
            r.accepted_dn += raw_row[x] - fp.black_dn;
        }
    }
    return r;
}

namespace {

__attribute__((target("avx2"))) inline void store_bytes8(std::uint8_t* out, __m256i v) {
    const __m256i p16 = _mm256_packus_epi32(v, v);
    const __m256i p8 = _mm256_packus_epi16(p16, p16);
    const std::uint32_t lo = static_cast<std::uint32_t>(_mm256_extract_epi32(p8, 0));
    const std::uint32_t hi = static_cast<std::uint32_t>(_mm256_extract_epi32(p8, 4));
    std::memcpy(out, &lo, 4);
    std::memcpy(out + 4, &hi, 4);
}

__attribute__((target("avx2"))) inline __m256i load_bytes8(const std::uint8_t* in) {
    return _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(in)));
}

}  // namespace

__attribute__((target("avx2"))) SpanResult avx2_row(const Accumulators& a, const std::uint16_t* raw_row,
                                                    std::ptrdiff_t acc_shift, int x_begin, int x_end, float dy2,
                                                    const RowGeometry& g, const FrameParams& fp, const NoiseParams& np,
                                                    const KeepRank& kr) {
    std::uint64_t dropped = 0;
    __m256i v_accepted_dn = _mm256_setzero_si256();  // per lane: < 2^31 for rows up to 2^18 px
    std::int64_t conflict_accepted_dn = 0;
    std::uint64_t accepted = 0;
    const __m256 iota = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256 v_half_minus_cx = _mm256_set1_ps(g.half_minus_cx);
    const __m256 v_dy2 = _mm256_set1_ps(dy2);
    const __m256 v_inv_r = _mm256_set1_ps(g.inv_radius);
    const __m256 v_scale = _mm256_set1_ps(static_cast<float>(kLutIntervals));
    const __m256 v_factor = _mm256_set1_ps(fp.factor);
    const __m256i v_black = _mm256_set1_epi32(fp.black_dn);
    const __m256i v_lo = _mm256_set1_epi32(fp.lo_raw);
    const __m256i v_hi = _mm256_set1_epi32(fp.hi_raw);
    const __m256 v_inv_gain = _mm256_set1_ps(np.inv_gain);
    const __m256 v_read_var = _mm256_set1_ps(np.read_var);
    const __m256 v_est_inv_gain = _mm256_set1_ps(np.est_inv_gain);
    const __m256 v_est_read_var = _mm256_set1_ps(np.est_read_var);
    const __m256 v_weight = _mm256_set1_ps(fp.weight);
    const __m256 v_read_weight = _mm256_set1_ps(fp.read_weight);
    const __m256 v_k2 = _mm256_set1_ps(np.k2);
    const __m256 v_rank = _mm256_set1_ps(kr.rank);
    const __m256i v_index = _mm256_set1_epi32(fp.index);
    const __m256i v_count_mask = _mm256_set1_epi32(kCountMask);
    const __m256i v_one = _mm256_set1_epi32(1);
    const __m256i v_zero = _mm256_setzero_si256();
    const __m256i v_sat_bit = _mm256_set1_epi32(kSaturatedSeen);
    const __m256i v_under_bit = _mm256_set1_epi32(kUnderexposedSeen);

    int x = x_begin;
    for (; x + 8 <= x_end; x += 8) {
        const std::size_t i = static_cast<std::size_t>(acc_shift + x);
        const __m256i y = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(raw_row + x)));
        const __m256 d = _mm256_cvtepi32_ps(_mm256_sub_epi32(y, v_black));
        const __m256i under = _mm256_cmpgt_epi32(v_lo, y);    // y < lo
        const __m256i not_sat = _mm256_cmpgt_epi32(v_hi, y);  // y < hi
        const __m256i valid = _mm256_andnot_si256(under, not_sat);
        const __m256i sat = _mm256_xor_si256(not_sat, _mm256_set1_epi32(-1));

        const __m256 xf = _mm256_add_ps(_mm256_set1_ps(static_cast<float>(x)), iota);
        const __m256 dx = _mm256_add_ps(xf, v_half_minus_cx);
        const __m256 rho = _mm256_mul_ps(_mm256_sqrt_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), v_dy2)), v_inv_r);
        const __m256 t = _mm256_mul_ps(rho, v_scale);
        const __m256i ti = _mm256_cvttps_epi32(t);
        const __m256 frac = _mm256_sub_ps(t, _mm256_cvtepi32_ps(ti));
        const __m256 l0 = _mm256_i32gather_ps(fp.lut, ti, 4);
        const __m256 l1 = _mm256_i32gather_ps(fp.lut + 1, ti, 4);
        const __m256 vig = _mm256_add_ps(l0, _mm256_mul_ps(frac, _mm256_sub_ps(l1, l0)));
        const __m256 e = _mm256_mul_ps(v_factor, vig);
        const __m256 xi = _mm256_div_ps(d, e);

        const __m256i nf = load_bytes8(a.nflags + i);
        __m256i nf_new = _mm256_or_si256(nf, _mm256_and_si256(sat, v_sat_bit));
        nf_new = _mm256_or_si256(nf_new, _mm256_and_si256(under, v_under_bit));

        std::uint32_t conflict_bits = 0;
        if (!_mm256_testz_si256(valid, valid)) {
            const __m256i n = _mm256_and_si256(nf, v_count_mask);
            const __m256i has = _mm256_cmpgt_epi32(n, v_zero);
            const __m256 sd = _mm256_loadu_ps(a.sum_d + i);
            const __m256 se = _mm256_loadu_ps(a.sum_e + i);
            const __m256 sx = _mm256_loadu_ps(a.sum_x + i);
            __m256i accept = valid;
            if (np.motion) {
                const __m256 xh = _mm256_div_ps(sd, se);
                const __m256 var_i = _mm256_div_ps(
                    _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(xh, e), v_inv_gain), v_read_var), _mm256_mul_ps(e, e));
                const __m256 var_est =
                    _mm256_div_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(xh, se), v_est_inv_gain),
                                                _mm256_mul_ps(_mm256_cvtepi32_ps(n), v_est_read_var)),
                                  _mm256_mul_ps(se, se));
                const __m256 diff = _mm256_sub_ps(xi, xh);
                const __m256 far = _mm256_cmp_ps(_mm256_mul_ps(diff, diff),
                                                 _mm256_mul_ps(v_k2, _mm256_add_ps(var_i, var_est)), _CMP_GT_OQ);
                const __m256i conflict = _mm256_and_si256(_mm256_and_si256(valid, has), _mm256_castps_si256(far));
                accept = _mm256_andnot_si256(conflict, valid);
                conflict_bits = static_cast<std::uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(conflict)));
            }
            const __m256 hasf = _mm256_castsi256_ps(has);
            const __m256 acc = _mm256_castsi256_ps(accept);
            const __m256 dw = _mm256_mul_ps(d, v_weight);
            const __m256 ew = _mm256_mul_ps(e, v_weight);
            const __m256 sd_new = _mm256_blendv_ps(dw, _mm256_add_ps(sd, dw), hasf);
            const __m256 se_new = _mm256_blendv_ps(ew, _mm256_add_ps(se, ew), hasf);
            const __m256 xk = _mm256_mul_ps(xi, v_read_weight);
            const __m256 sx_new = _mm256_blendv_ps(xk, _mm256_add_ps(sx, xk), hasf);
            _mm256_storeu_ps(a.sum_d + i, _mm256_blendv_ps(sd, sd_new, acc));
            _mm256_storeu_ps(a.sum_e + i, _mm256_blendv_ps(se, se_new, acc));
            _mm256_storeu_ps(a.sum_x + i, _mm256_blendv_ps(sx, sx_new, acc));
            if (a.sum_k) {
                const __m256 sk = _mm256_loadu_ps(a.sum_k + i);
                const __m256 sk_new = _mm256_blendv_ps(v_read_weight, _mm256_add_ps(sk, v_read_weight), hasf);
                _mm256_storeu_ps(a.sum_k + i, _mm256_blendv_ps(sk, sk_new, acc));
            }
            nf_new = _mm256_add_epi32(nf_new, _mm256_and_si256(accept, v_one));
            v_accepted_dn = _mm256_add_epi32(v_accepted_dn, _mm256_and_si256(_mm256_sub_epi32(y, v_black), accept));
            accepted += static_cast<std::uint64_t>(
                __builtin_popcount(static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(accept)))));

            const __m256i keep = _mm256_and_si256(load_bytes8(a.keep + i), v_count_mask);
            const __m256 keep_rank = _mm256_i32gather_ps(kr.table, keep, 4);
            const __m256i nearer = _mm256_castps_si256(_mm256_cmp_ps(v_rank, keep_rank, _CMP_LT_OQ));
            const __m256i take =
                _mm256_and_si256(accept, _mm256_or_si256(_mm256_xor_si256(has, _mm256_set1_epi32(-1)), nearer));
            if (!_mm256_testz_si256(take, take)) {
                store_bytes8(a.keep + i, _mm256_blendv_epi8(keep, v_index, take));
            }
        }
        const __m256i not_under_seen = _mm256_cmpeq_epi32(_mm256_and_si256(nf, v_under_bit), v_zero);
        if (!_mm256_testz_si256(under, under)) {
            const __m256 fbf = _mm256_loadu_ps(a.fb_f + i);
            const __m256 fbx = _mm256_loadu_ps(a.fb_x + i);
            const __m256i longer = _mm256_castps_si256(_mm256_cmp_ps(v_factor, fbf, _CMP_GT_OQ));
            const __m256 upd = _mm256_castsi256_ps(_mm256_and_si256(under, _mm256_or_si256(not_under_seen, longer)));
            _mm256_storeu_ps(a.fb_x + i, _mm256_blendv_ps(fbx, xi, upd));
            _mm256_storeu_ps(a.fb_f + i, _mm256_blendv_ps(fbf, v_factor, upd));
        }
        // Saturated lanes: the largest clipped reading / e as the lower bound (scalar: step_pixel).
        // The lanes are disjoint from the underexposed ones above, so the order of the two is free.
        // Lanes with an accepted sample are skipped: outside the sun's region (the only pixels this
        // kernel sees) a count never returns to zero, so their bound is never read, and long frames
        // shot after the sky's bulk saturate mostly such pixels.
        const __m256i no_sample = _mm256_cmpeq_epi32(_mm256_and_si256(nf, v_count_mask), v_zero);
        const __m256i sat_bound = _mm256_and_si256(_mm256_and_si256(sat, not_under_seen), no_sample);
        if (!_mm256_testz_si256(sat_bound, sat_bound)) {
            const __m256 fbx = _mm256_loadu_ps(a.fb_x + i);
            const __m256i first = _mm256_cmpeq_epi32(_mm256_and_si256(nf, v_sat_bit), v_zero);
            const __m256i larger = _mm256_castps_si256(_mm256_cmp_ps(xi, fbx, _CMP_GT_OQ));
            const __m256i upd = _mm256_and_si256(sat_bound, _mm256_or_si256(first, larger));
            if (!_mm256_testz_si256(upd, upd)) {
                _mm256_storeu_ps(a.fb_x + i, _mm256_blendv_ps(fbx, xi, _mm256_castsi256_ps(upd)));
            }
        }
        const __m256i changed = _mm256_xor_si256(nf_new, nf);
        if (!_mm256_testz_si256(changed, changed)) {
            store_bytes8(a.nflags + i, nf_new);
        }
        while (conflict_bits != 0) {
            const int lane = __builtin_ctz(conflict_bits);
            conflict_bits &= conflict_bits - 1;
            alignas(32) float d_l[8];
            alignas(32) float e_l[8];
            alignas(32) float x_l[8];
            _mm256_store_ps(d_l, d);
            _mm256_store_ps(e_l, e);
            _mm256_store_ps(x_l, xi);
            const std::size_t li = i + static_cast<std::size_t>(lane);
            const std::uint64_t lane_dropped =
                resolve_conflict(a, li, d_l[lane] * fp.weight, e_l[lane] * fp.weight, x_l[lane], fp, kr);
            dropped += lane_dropped;
            if ((a.nflags[li] & kCountMask) == 1 && a.keep[li] == fp.index) {  // it replaced them
                ++accepted;
                conflict_accepted_dn += static_cast<std::int64_t>(d_l[lane]);
            }
        }
    }
    alignas(32) std::int32_t lanes[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), v_accepted_dn);
    SpanResult r{dropped, accepted, conflict_accepted_dn};
    for (const std::int32_t v : lanes) r.accepted_dn += v;
    r += scalar_row(a, raw_row, acc_shift, x, x_end, dy2, g, fp, np, kr);
    return r;
}

bool cpu_has_avx2() {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
}

}  // namespace skyprobe::merge_kernels
