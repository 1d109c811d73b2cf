// From the merged raw mosaic to a calibrated probe: demosaic, ND-filter colour correction, camera RGB
// to linear Rec.709 in cd/m², image-circle and horizon masking.
#pragma once

#include <cstdint>

#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/hdr/merge.hpp"
#include "skyprobe/hdr/pipeline.hpp"
#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

struct DevelopStats {
    // Channels set to 0 because the pixel's luminance itself was not positive (noise in the darkest
    // pixels) — a negative radiance has no meaning downstream.
    std::uint64_t negative_clipped = 0;
    // Pixels with a channel the colour matrices drove below zero but a positive luminance (noise, or a
    // sharp feature such as the sun's disc seen by one CFA colour of a block): desaturated towards the
    // grey of the same luminance until the lowest channel is 0, so luminance and its integrals are kept.
    std::uint64_t gamut_desaturated_px = 0;
    // Channels that left float range (never expected: the merged values are bounded); clamped to FLT_MAX.
    std::uint64_t nonfinite_clamped = 0;
    std::uint64_t below_horizon_px = 0;  // inside the circle but under the horizon mask: set outside_image
};

// half_size: one RGB pixel per 2x2 CFA block (R, mean of the two G, B); its validity is the worst of
// the block's, in the order valid < underexposed_all < saturated_all < outside_image, so a pixel
// touching a saturated sample is flagged as a lower bound. The probe geometry halves centre and radius.
// full_size: bilinear — each pixel keeps its own sample and averages the 3x3 neighbours of the missing
// colours that lie inside the image circle; validity is the worst over the samples used.
// Outside the image circle or below the calibration's horizon mask: zero, Validity::outside_image.
// metadata.motion_dropped_samples is taken from the mosaic.
// automatic: the full-size demosaic writes the bilinear sums out for interior pixels of a Bayer
// mosaic; reference: the general per-neighbour loop everywhere (what tests compare it with: the two
// are bit-identical). The half-size demosaic has one path.
enum class DevelopKernel { automatic, reference };
Probe develop(const MergedMosaic& mosaic, const Calibration& calibration, DemosaicMode mode,
              const ProbeMetadata& metadata, DevelopStats* stats = nullptr,
              DevelopKernel kernel = DevelopKernel::automatic);

// Severity of a validity code for combining samples (higher is worse).
int validity_severity(Validity v);

}  // namespace skyprobe
