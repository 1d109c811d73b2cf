// JPEG encoding and thumbnails through OpenImageIO (already linked for the previews).
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>

#include "box_filter.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe {

std::vector<unsigned char> encode_rgb8_jpeg(const std::vector<unsigned char>& rgb8, int width_px, int height_px,
                                            int quality) {
    if (width_px <= 0 || height_px <= 0 ||
        rgb8.size() != static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px) * 3)
        throw StorageError("jpeg: image data does not match " + std::to_string(width_px) + "x" +
                           std::to_string(height_px));
    std::vector<unsigned char> jpeg;
    OIIO::Filesystem::IOVecOutput proxy(jpeg);
    auto output = OIIO::ImageOutput::create("image.jpg", &proxy);
    if (!output) throw StorageError("jpeg: OpenImageIO has no JPEG writer: " + OIIO::geterror());
    OIIO::ImageSpec spec(width_px, height_px, 3, OIIO::TypeDesc::UINT8);
    spec.attribute("Compression", "jpeg:" + std::to_string(std::clamp(quality, 1, 100)));
    spec.attribute("oiio:ColorSpace", "sRGB");
    if (!output->open("image.jpg", spec) || !output->write_image(OIIO::TypeDesc::UINT8, rgb8.data()) ||
        !output->close())
        throw StorageError("jpeg: encoding failed: " + output->geterror());
    return jpeg;
}

std::vector<unsigned char> thumbnail_jpeg(const std::string& jpeg, int width_px, int quality) {
    OIIO::Filesystem::IOMemReader reader(jpeg.data(), jpeg.size());
    auto input = OIIO::ImageInput::open("image.jpg", nullptr, &reader);
    if (!input) throw StorageError("thumbnail: not a readable JPEG: " + OIIO::geterror());
    const OIIO::ImageSpec spec = input->spec();
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels < 3)
        throw StorageError("thumbnail: the JPEG has no RGB image");
    std::vector<unsigned char> pixels(static_cast<std::size_t>(spec.width) * static_cast<std::size_t>(spec.height) *
                                      static_cast<std::size_t>(spec.nchannels));
    if (!input->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT8, pixels.data()))
        throw StorageError("thumbnail: decoding failed: " + input->geterror());
    const BoxScale box = box_scale(spec.width, spec.height, width_px);
    std::vector<unsigned char> out(static_cast<std::size_t>(box.out_width_px) *
                                   static_cast<std::size_t>(box.out_height_px) * 3);
    const auto channels = static_cast<std::size_t>(spec.nchannels);
    for_each_box(box, spec.width, spec.height, [&](int ox, int oy, int x0, int x1, int y0, int y1) {
        double sum[3] = {0, 0, 0};
        for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x)
                for (std::size_t c = 0; c < 3; ++c)
                    sum[c] += pixels[(static_cast<std::size_t>(y) * static_cast<std::size_t>(spec.width) +
                                      static_cast<std::size_t>(x)) *
                                         channels +
                                     c];
        const double n = static_cast<double>((y1 - y0) * (x1 - x0));
        for (std::size_t c = 0; c < 3; ++c)
            out[(static_cast<std::size_t>(oy) * static_cast<std::size_t>(box.out_width_px) +
                 static_cast<std::size_t>(ox)) *
                    3 +
                c] = static_cast<unsigned char>(std::lround(sum[c] / n));
    });
    return encode_rgb8_jpeg(out, box.out_width_px, box.out_height_px, quality);
}

}  // namespace skyprobe
