// The box filter both the preview (from a probe) and a thumbnail (from a preview) scale down with.
#pragma once

#include <algorithm>
#include <cmath>

namespace skyprobe {

struct BoxScale {
    int out_width_px = 1;
    int out_height_px = 1;
    double scale = 1.0;  // source pixels per output pixel, both ways (the aspect is kept)
};

// `width_px` wide, never wider than the source.
inline BoxScale box_scale(int src_width_px, int src_height_px, int width_px) {
    BoxScale b;
    b.out_width_px = std::clamp(width_px, 1, src_width_px);
    b.scale = static_cast<double>(src_width_px) / b.out_width_px;
    b.out_height_px = std::max(1, static_cast<int>(std::lround(src_height_px / b.scale)));
    return b;
}

// Calls fn(ox, oy, x0, x1, y0, y1) for every output pixel with the source rectangle
// [x0, x1) x [y0, y1) it averages (at least one source pixel).
template <class Fn>
void for_each_box(const BoxScale& b, int src_width_px, int src_height_px, Fn fn) {
    for (int oy = 0; oy < b.out_height_px; ++oy) {
        const int y0 = static_cast<int>(oy * b.scale);
        const int y1 = std::max(y0 + 1, std::min(src_height_px, static_cast<int>((oy + 1) * b.scale)));
        for (int ox = 0; ox < b.out_width_px; ++ox) {
            const int x0 = static_cast<int>(ox * b.scale);
            const int x1 = std::max(x0 + 1, std::min(src_width_px, static_cast<int>((ox + 1) * b.scale)));
            fn(ox, oy, x0, x1, y0, y1);
        }
    }
}

}  // namespace skyprobe
