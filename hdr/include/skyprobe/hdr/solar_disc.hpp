// The solar disc as the fisheye images it, and the estimate of the brightest site a recorded disc
// can give wherever it lands on the sensor (the planning summary's peak; the developed sun's check).
#pragma once

#include <array>
#include <optional>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/merge.hpp"

namespace skyprobe {

// The solar disc's angular radius.
inline constexpr double kSunDiscRadiusDeg = 0.265;

// The solar disc as the equidistant fisheye images it around one point: locally an ellipse whose
// radial semi-axis is the disc's 0.265° at the radial scale (radius_px per 90°) and whose tangential
// semi-axis is stretched by θ/sinθ (θ the zenith angle: 1.57x at the horizon), brightness falling to
// the limb with the linear limb-darkening law 1 − u·(1 − μ). Pixels integrate it over their whole
// area (box filter): the simulator renders it so (8x8 subsamples, no PSF), and a lens blur or an
// anti-aliasing filter only spreads it further, which lowers the largest pixel share below.
struct SolarDiscImage {
    double centre_x_px = 0.0;  // continuous frame coordinates (pixel (x, y) spans [x, x+1) x [y, y+1))
    double centre_y_px = 0.0;
    double radial_x = 1.0;  // unit vector from the fisheye centre toward the disc
    double radial_y = 0.0;
    double radial_semi_axis_px = 0.0;
    double tangential_semi_axis_px = 0.0;
    double limb_darkening_u = 0.0;
};
// The visible-band linear limb-darkening coefficient (the simulator's; the real sun's is 0.5–0.7 across
// the visible): the disc's centre is 1/(1 − u/3) = 1.25x its mean.
inline constexpr double kSolarLimbDarkeningU = 0.6;
// The disc centred at (centre_x_px, centre_y_px) of the calibration's frame.
SolarDiscImage solar_disc_image(const Calibration& calibration, double centre_x_px, double centre_y_px,
                                double limb_darkening_u = kSolarLimbDarkeningU);
// The share of the disc's flux that pixel (x_px, y_px) receives (exact along rows, 32 sub-rows per disc
// diameter or more): the shares of all pixels sum to 1.
double solar_disc_pixel_share(const SolarDiscImage& disc, int x_px, int y_px);
// The largest share one pixel can receive: the disc centred on it (a limb-darkened ellipse and a
// square pixel are both symmetric and log-concave, so their overlap peaks there).
double solar_disc_largest_pixel_share(const SolarDiscImage& disc);

// The brightest single raw site a solar disc like the one recorded around mosaic site (x_px, y_px) can
// give, wherever it lands on the sensor. A disc of a pixel or two spreads over a few sites at random
// sub-pixel offsets, of three colours: the brightest recorded site jitters by up to two stops from probe
// to probe. The prediction is, for the disc's brightest colour, its flux times the largest pixel share
// plus the background (the window border's per-colour mean; a colour its outermost ring misses, from
// the ring inside it). A disc at least two pixels across: its position and flux per CFA colour are
// fitted to the window's values above the background (least squares, the fluxes linear for each
// position; position by grid and pattern search to 1/64 px). A smaller one: its colour from the
// aureole around it, its flux from the sum of its sites (see solar_disc.cpp, unresolved_disc_peak).
// Units: the mosaic's (DN above black per unit exposure factor, vignetting removed). Empty when the
// window holds a site saturated in every frame (its value is only a lower bound), when the window
// reaches outside the image circle, or when the window shows no positive excess.
struct DiscPeakEstimate {
    double recorded_peak = 0.0;          // the window's brightest site, as recorded
    double centred_peak = 0.0;           // the brightest colour's flux x largest share + its background
    std::array<double, 3> flux{};        // the disc's flux per colour (red, green, blue) above background
    std::array<double, 3> background{};  // per colour, the window border's mean (see above)
    double largest_pixel_share = 0.0;
    SolarDiscImage disc;             // as fitted
    double residual_fraction = 0.0;  // the fit's residual sum of squares over the excess's
    bool aureole_colour = false;     // an unresolved disc's colour came from its aureole
    bool position_fitted = false;    // a resolved disc: `disc` is where the fit put it
};
std::optional<DiscPeakEstimate> estimate_disc_peak(const MergedMosaic& mosaic, const Calibration& calibration, int x_px,
                                                   int y_px);

}  // namespace skyprobe
