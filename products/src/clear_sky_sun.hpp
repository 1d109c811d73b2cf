// Internal: the clear-sky direct light the measured sun is compared with (direct_share).
#pragma once

namespace skyprobe::products_detail {

// Illuminance at normal incidence (lux) of a clear sun's disc at this apparent elevation: per channel
// α·exp(−β·m) with the Kasten–Young air mass m (webcam clip art eqs. 4–5, Table 1's α, β), scaled so
// the disc at air mass 1 has a mean luminance of 1.6e9 cd/m² (the clear, high sun), over the disc's
// 0.53° diameter. Zero below the horizon.
double clear_sky_direct_normal_lx(double apparent_elevation_deg);

}  // namespace skyprobe::products_detail
