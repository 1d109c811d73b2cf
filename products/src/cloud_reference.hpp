// Internal: the clear sky a probe's pixels are classified against, prepared once per probe. Each
// sky pixel's blue-to-red ratio is compared with a threshold between the clear sky's (the
// simulator's Perez/Preetham clear sky at the probe's site and sun reference time, its turbidity
// fitted to the clearest-looking part of the sky) and the colour of the light on the cloud bases (the
// clear sky's horizontal illuminance), and its luminance with the clear sky's. Near the sun the clear
// sky whitens too, which keeps the glare from reading as cloud.
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "skyprobe/capture/ephemeris.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/products/probe_geometry.hpp"

namespace skyprobe::products_detail {

// Within this of the sun the disc and its glare dominate every pixel: not classified.
inline constexpr double kCloudSunExclusionDeg = 2.5;

class CloudReference {
public:
    // The reference for this probe, or the reason there is none (sun too low for daylight colour,
    // no valid sky pixel to fit the turbidity to).
    static std::optional<CloudReference> prepare(const Probe& probe, const ProbeGeometry& geometry,
                                                 const SunPosition& sun, std::string& why_not);

    // The reference along one probe row: the grid interpolated to the row once (fill_row), then
    // to each pixel along it.
    class Row {
    public:
        // Pixel x of the row, with its RGB and luminance (cd/m²): cloud (true) or clear sky. Branch-free:
        // a sky's pixels go either way at random.
        bool is_cloud(int x_px, const float* rgb, double luminance_cd_m2) const {
            const double gx = x_px * inv_spacing_px_;
            const int ix = static_cast<int>(gx);  // a signed conversion is one instruction, an unsigned one is not
            const double fx = gx - ix;
            const double threshold_ratio =
                threshold_ratio_[ix] + fx * (threshold_ratio_[ix + 1] - threshold_ratio_[ix]);
            const double clear_l =
                clear_luminance_cd_m2_[ix] + fx * (clear_luminance_cd_m2_[ix + 1] - clear_luminance_cd_m2_[ix]);
            const double r = std::max(static_cast<double>(rgb[0]), kMinChannelCdM2);
            const double b = std::max(static_cast<double>(rgb[2]), kMinChannelCdM2);
            // Beyond the threshold toward the illuminant's blue-to-red ratio, whichever side of it the
            // clear sky lies on.
            const bool bluer_clear = threshold_ratio > white_ratio_;
            const bool below = b < threshold_ratio * r;
            const bool whiter = bluer_clear == below;
            return whiter | (luminance_cd_m2 < kDarkerThanClearShare * clear_l);
        }

        // The same figures for a vectorised kernel: per node of the row, and the grid's spacing.
        const double* threshold_ratio() const { return threshold_ratio_.data(); }
        const double* clear_luminance_cd_m2() const { return clear_luminance_cd_m2_.data(); }
        double inv_spacing_px() const { return inv_spacing_px_; }
        double white_ratio() const { return white_ratio_; }

    private:
        friend class CloudReference;
        double inv_spacing_px_ = 1.0;
        double white_ratio_ = 0.0;
        std::vector<double> threshold_ratio_;
        std::vector<double> clear_luminance_cd_m2_;
    };
    void fill_row(int y_px, Row& row) const;

    double fitted_turbidity() const { return turbidity_; }

    // Blue-to-red ratios are taken of values above this (cd/m²) only: below, the ratio is noise.
    static constexpr double kMinChannelCdM2 = 1e-6;
    // A pixel is cloud, whatever its colour, when it is darker than this share of the clear sky's
    // radiance there: a thick cloud's base (an overcast is as white as the light on it, but far darker
    // than the sky).
    static constexpr double kDarkerThanClearShare = 0.5;

private:
    CloudReference() = default;

    double turbidity_ = 0.0;
    double white_ratio_ = 0.0;  // the illuminant's blue-to-red ratio
    // The clear sky on a grid of nodes `spacing` pixels apart (node (i, j) at pixel centre
    // (i·spacing, j·spacing)), bilinearly interpolated: it is smooth away from the sun.
    double inv_spacing_px_ = 1.0;
    std::size_t nodes_x_ = 0;
    std::vector<float> threshold_ratio_;
    std::vector<float> clear_luminance_cd_m2_;
};

}  // namespace skyprobe::products_detail
