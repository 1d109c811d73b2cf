// Every OpenEXR/Iex exception is caught here and rethrown naming the file.
#include "skyprobe/base/exr_rgb.hpp"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfStandardAttributes.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfTestFile.h>

#include <exception>
#include <stdexcept>

namespace skyprobe {

namespace {

constexpr std::size_t kRgbBytesPerPixel = 3 * sizeof(float);

std::vector<std::string> channel_names(const Imf::Header& header) {
    std::vector<std::string> names;
    for (auto it = header.channels().begin(); it != header.channels().end(); ++it) names.emplace_back(it.name());
    return names;
}

std::string joined(const std::vector<std::string>& names) {
    std::string s;
    for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
    return s.empty() ? "none" : s;
}

// Which file channel feeds R, G and B: the RGB triple, else a luminance or lone channel as grey.
std::vector<std::string> source_channels(const Imf::Header& header, const std::string& name) {
    const Imf::ChannelList& ch = header.channels();
    if (ch.findChannel("R") && ch.findChannel("G") && ch.findChannel("B")) return {"R", "G", "B"};
    if (ch.findChannel("Y")) return {"Y", "Y", "Y"};
    const std::vector<std::string> names = channel_names(header);
    if (names.size() == 1) return {names[0], names[0], names[0]};
    throw std::runtime_error("OpenEXR file '" + name + "' has no R, G, B or Y channels (it has " + joined(names) + ")");
}

}  // namespace

bool is_openexr_file(const std::filesystem::path& path) {
    try {
        return Imf::isOpenExrFile(path.string().c_str());
    } catch (const std::exception&) {
        return false;
    }
}

std::vector<std::string> exr_channel_names(const std::filesystem::path& path) {
    const std::string name = path.string();
    try {
        Imf::InputFile in(name.c_str());
        return channel_names(in.header());
    } catch (const std::exception& e) {
        throw std::runtime_error("cannot read OpenEXR file '" + name + "': " + e.what());
    }
}

ExrRgbImage read_exr_rgb(const std::filesystem::path& path) {
    const std::string name = path.string();
    try {
        Imf::InputFile in(name.c_str());
        const std::vector<std::string> sources = source_channels(in.header(), name);
        const Imath::Box2i dw = in.header().dataWindow();
        ExrRgbImage image;
        image.width_px = dw.max.x - dw.min.x + 1;
        image.height_px = dw.max.y - dw.min.y + 1;
        image.rgb.resize(static_cast<std::size_t>(image.width_px) * static_cast<std::size_t>(image.height_px) * 3);
        Imf::FrameBuffer fb;
        for (std::size_t c = 0; c < 3; ++c) {
            // A grey file's one channel goes to R only here; G and B are copied from it below
            // (OpenEXR cannot fill two slices from one channel).
            if (c > 0 && sources[c] == sources[0]) continue;
            fb.insert(sources[c], Imf::Slice::Make(Imf::FLOAT, image.rgb.data() + c, dw, kRgbBytesPerPixel,
                                                   kRgbBytesPerPixel * static_cast<std::size_t>(image.width_px)));
        }
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
        if (sources[1] == sources[0]) {
            for (std::size_t i = 0; i < image.rgb.size(); i += 3) image.rgb[i + 1] = image.rgb[i + 2] = image.rgb[i];
        }
        return image;
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        if (what.find(name) != std::string::npos) throw;
        throw std::runtime_error("cannot read OpenEXR file '" + name + "': " + what);
    } catch (const std::exception& e) {
        throw std::runtime_error("cannot read OpenEXR file '" + name + "': " + e.what());
    }
}

void write_exr_rgb(const std::filesystem::path& path, int width_px, int height_px, std::span<const float> rgb,
                   const std::vector<std::pair<std::string, std::string>>& string_attributes, ExrEnvmap envmap) {
    const std::string name = path.string();
    if (width_px <= 0 || height_px <= 0 ||
        rgb.size() != static_cast<std::size_t>(width_px) * static_cast<std::size_t>(height_px) * 3) {
        throw std::invalid_argument("RGB image for '" + name + "' is " + std::to_string(width_px) + "x" +
                                    std::to_string(height_px) + " but holds " + std::to_string(rgb.size()) + " floats");
    }
    try {
        Imf::Header header(width_px, height_px);
        header.compression() = Imf::ZIP_COMPRESSION;
        for (const auto& [key, value] : string_attributes) header.insert(key, Imf::StringAttribute(value));
        if (envmap == ExrEnvmap::latlong) Imf::addEnvmap(header, Imf::ENVMAP_LATLONG);
        Imf::FrameBuffer fb;
        const std::size_t row_bytes = kRgbBytesPerPixel * static_cast<std::size_t>(width_px);
        for (std::size_t c = 0; c < 3; ++c) {
            const char* channel = c == 0 ? "R" : c == 1 ? "G" : "B";
            header.channels().insert(channel, Imf::Channel(Imf::FLOAT));
            fb.insert(channel,
                      Imf::Slice::Make(Imf::FLOAT, rgb.data() + c, header.dataWindow(), kRgbBytesPerPixel, row_bytes));
        }
        Imf::OutputFile out(name.c_str(), header);
        out.setFrameBuffer(fb);
        out.writePixels(height_px);
    } catch (const std::exception& e) {
        throw std::runtime_error("cannot write OpenEXR file '" + name + "': " + e.what());
    }
}

}  // namespace skyprobe
