// Integrals over a probe (illuminance, sun energy, the sun as a directional light) and the planning
// summary the predictive strategy reads from a merged mosaic. Sums are compensated (Neumaier) in double.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <optional>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/capture/strategy.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

// Neumaier's compensated summation: the error stays O(eps) of the sum, not O(n·eps).
class NeumaierSum {
public:
    void add(double v) {
        const double t = sum_ + v;
        compensation_ += std::abs(sum_) >= std::abs(v) ? (sum_ - t) + v : (v - t) + sum_;
        sum_ = t;
    }
    void add(const NeumaierSum& other) {
        add(other.sum_);
        add(other.compensation_);
    }
    double value() const { return sum_ + compensation_; }

private:
    double sum_ = 0.0;
    double compensation_ = 0.0;
};

struct ProbeIntegral {
    Rgb rgb_sr{0.0, 0.0, 0.0};    // ∫ RGB dΩ (or ∫ RGB cosθ dΩ), cd·sr/m² per channel
    double luminance_lx = 0.0;    // the same for luminance: cd·sr/m² = lux
    double solid_angle_sr = 0.0;  // of the pixels integrated
    std::uint64_t pixels = 0;
    bool lower_bound = false;  // a pixel integrated was saturated in every frame
};

// Probe pixel (i, j) to a unit vector (x east, y north, z up), the probe's own fisheye geometry;
// empty outside its image circle.
std::optional<std::array<double, 3>> probe_pixel_direction(const Probe& probe, int i, int j);
// The same for any point of the image, in pixel coordinates (pixel (i, j)'s centre is (i + 0.5, j + 0.5)).
std::optional<std::array<double, 3>> probe_point_direction(const Probe& probe, double x_px, double y_px);
// Solid angle of a probe pixel at normalised radius rho: Calibration::pixel_solid_angle_sr scaled by
// the probe's pixel size (a half-size probe pixel covers four sensor pixels).
double probe_pixel_solid_angle_sr(const Probe& probe, const Calibration& calibration, double rho);

// Global horizontal illuminance: ∫ L cosθ dΩ over the probe's pixels inside the image circle (lux).
ProbeIntegral global_horizontal_illuminance(const Probe& probe, const Calibration& calibration);
// ∫ L dΩ over pixels whose centre lies within half_angle_deg of `centre` (lux at normal incidence).
ProbeIntegral integrate_cone(const Probe& probe, const Calibration& calibration, const SkyDirection& centre,
                             double half_angle_deg);
// The sun's energy: its disc (0.265° radius) plus `circumsolar_deg` around it.
ProbeIntegral sun_energy(const Probe& probe, const Calibration& calibration, const SkyDirection& sun,
                         double circumsolar_deg = 5.0);

// The paper's section 5: pixels above a luminance threshold become one directional light placed at
// their energy-weighted centroid direction, carrying their total energy.
struct DirectionalLight {
    SkyDirection direction;
    ProbeIntegral energy;  // over the pixels above the threshold
    bool found() const { return energy.pixels > 0; }
};
DirectionalLight directional_sun(const Probe& probe, const Calibration& calibration, double threshold_cd_m2);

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
// plus the background (the window border's per-colour mean). A disc at least two pixels across: its
// position and flux per CFA colour are fitted to the window's values above the background (least
// squares, the fluxes linear for each position; position by grid and pattern search to 1/64 px). A
// smaller one: its colour from the aureole around it, its flux from the sum of its sites (see
// integrals.cpp, unresolved_disc_peak). Units: the mosaic's (DN above black per unit
// exposure factor, vignetting removed). Empty when the window holds a site saturated in every frame
// (its value is only a lower bound), when the window reaches outside the image circle, or when the
// window shows no positive excess.
struct DiscPeakEstimate {
    double recorded_peak = 0.0;          // the window's brightest site, as recorded
    double centred_peak = 0.0;           // the brightest colour's flux x largest share + its background
    std::array<double, 3> flux{};        // the disc's flux per colour (red, green, blue) above background
    std::array<double, 3> background{};  // per colour, the window border's mean
    double largest_pixel_share = 0.0;
    SolarDiscImage disc;             // as fitted
    double residual_fraction = 0.0;  // the fit's residual sum of squares over the excess's
    bool aureole_colour = false;     // an unresolved disc's colour came from its aureole
    bool position_fitted = false;    // a resolved disc: `disc` is where the fit put it
};
std::optional<DiscPeakEstimate> estimate_disc_peak(const MergedMosaic& mosaic, const Calibration& calibration, int x_px,
                                                   int y_px);

// What the next probe's plan needs (raw-referred: DN above black per unit exposure_factor, vignetting
// included) over sky pixels (inside the circle, above the horizon mask). Percentiles come from a log
// histogram (1/16-octave bins): low = 0.1th, high = 99.9th (the sun disc is far below 0.1% of the sky).
// Vignetting is multiplied back with the darkest of the merged apertures for `low` and the brightest for
// `high`/`peak`, so the plan errs towards covering both ends. peak_is_lower_bound when any sky pixel
// saturated every frame. brightest_site is the brightest sky site as recorded; peak is the larger of it
// and estimate_disc_peak around it (the brightest site the next probe's disc can give wherever it
// lands: stable against the disc's sub-pixel position and colour, where the recorded one jitters).
SkyRadianceSummary summarize_for_planning(const MergedMosaic& mosaic, const Calibration& calibration,
                                          UtcTime captured_at);
inline constexpr double kPlanningLowPercentile = 0.001;
inline constexpr double kPlanningHighPercentile = 0.999;

}  // namespace skyprobe
