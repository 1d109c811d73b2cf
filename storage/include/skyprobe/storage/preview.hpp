// What people look at: the probe's preview JPEG (its tone curve), thumbnails of it, and the
// column of a day's sky strip. Quick looks for people and the web page, not measurements.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "skyprobe/hdr/probe.hpp"

namespace skyprobe {

// A filmic log curve over one probe's range: the sky's log-average luminance is middle grey
// (18% linear), the image's brightest pixel is white, and between them display value rises with
// log luminance (a shoulder 14 or more stops long on a clear day, so the sky keeps its blue and the
// sun is the brightest thing in the picture); below middle grey a power toe that meets the shoulder
// with the same slope. Colour is kept by ratio, its distance from grey widened by kSaturation (a
// film's colour response: linear Rec.709 ratios alone show a clear sky grey-blue), and blends to
// white toward the top, so a bright pixel never clips into another hue.
struct ToneCurve {
    static constexpr const char* kName = "filmic log (middle grey at the log-average, white at the peak)";
    static constexpr double kMiddleGrey = 0.18;
    static constexpr double kSaturation = 1.4;
    double middle_grey_cd_m2 = 1.0;
    double white_cd_m2 = 2.0;
    double toe_power = 1.0;  // display = middle grey * (L / middle_grey_cd_m2)^toe_power below it

    static ToneCurve for_range(double log_average_cd_m2, double peak_cd_m2);
    static ToneCurve for_probe(const Probe& probe);
    // Linear display value in [0, 1] of a luminance; 1 exactly at and above white_cd_m2.
    double display(double luminance_cd_m2) const;
    // sRGB 8-bit of a linear Rec.709 colour in cd/m² of luminance `luminance_cd_m2`.
    std::array<unsigned char, 3> encode(const double rgb_cd_m2[3], double luminance_cd_m2) const;
};

// The luminance range the curve spans: the log-average and the peak over the image circle.
struct LuminanceRange {
    double log_average_cd_m2 = 1.0;
    double min_cd_m2 = 0.0;
    double peak_cd_m2 = 0.0;
};
LuminanceRange luminance_range(const Probe& probe);

// A small sRGB preview through ToneCurve::for_probe, `width_px` wide (aspect kept), validity
// outside_image drawn black.
std::vector<unsigned char> encode_preview_jpeg(const Probe& probe, int width_px, int quality);

// The probe's north-south meridian through the zenith, `height_px` samples from the northern to
// the southern horizon, tone-mapped with ToneCurve::for_probe: one column of a day's sky strip.
std::vector<std::array<unsigned char, 3>> meridian_column(const Probe& probe, int height_px);

// Interleaved 8-bit sRGB (width*height*3) to a JPEG. Throws StorageError.
std::vector<unsigned char> encode_rgb8_jpeg(const std::vector<unsigned char>& rgb8, int width_px, int height_px,
                                            int quality);
// A JPEG scaled down to `width_px` (box filter, aspect kept; never up). Throws StorageError.
std::vector<unsigned char> thumbnail_jpeg(const std::string& jpeg, int width_px, int quality);

}  // namespace skyprobe
