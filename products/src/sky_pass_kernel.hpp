// Internal: the sky pass's per-pixel kernel over one run of a row's sky pixels, in a baseline form and
// an AVX2 form chosen at run time. Both add the same figures; their sums differ only in the order of
// the additions (four lanes against one), at the level of 1e-15 of the sum.
#pragma once

#include <array>
#include <cstdint>

#include "cloud_reference.hpp"

namespace skyprobe::products_detail {

// What one run's pixels add: the sums, and the counts that send the run through the rare per-pixel
// path (a saturated pixel's limits, the pixels near the sun).
struct RunSums {
    double ghi = 0.0, north = 0.0, east = 0.0, south = 0.0, west = 0.0, classified_sr = 0.0, cloud_sr = 0.0;
    int saturated = 0, near_sun = 0;

    RunSums& operator+=(const RunSums& o) {
        ghi += o.ghi;
        north += o.north;
        east += o.east;
        south += o.south;
        west += o.west;
        classified_sr += o.classified_sr;
        cloud_sr += o.cloud_sr;
        saturated += o.saturated;
        near_sun += o.near_sun;
        return *this;
    }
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

RunSums run_kernel(const RunInputs& in);
// Requires run_kernel_avx2_available().
RunSums run_kernel_avx2(const RunInputs& in);
bool run_kernel_avx2_available();

}  // namespace skyprobe::products_detail
