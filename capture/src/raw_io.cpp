#include "skyprobe/capture/raw_io.hpp"

#include <libraw/libraw.h>
#include <tiffio.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/base/percent_encoding.hpp"

namespace skyprobe {

namespace {

// Our DNGs carry what EXIF cannot say exactly (the exposure end, the capture backend) in the
// ImageDescription, which every reader (LibRaw included) passes through untouched.
constexpr const char* kDescriptionMagic = "skyprobe-raw/1";

// ---------------------------------------------------------------- description key=value text

// A description word is KEY=VALUE and words are separated by spaces, so a value keeps as itself
// only the printable ASCII bytes that are neither '=' nor the escape '%'.
bool plain_in_description(unsigned char c) { return c > ' ' && c < 0x7f && c != '%' && c != '='; }

std::string description_value(const std::string& value) { return percent_encode(value, plain_in_description); }

std::string make_description(const RawFrame& frame) {
    std::string d = kDescriptionMagic;
    d += " exposure_start=" + format_iso8601_utc(frame.exposure_start);
    d += " exposure_end=" + format_iso8601_utc(frame.exposure_end);
    // The ISO forms are for people; these are exact (EXIF itself stops at SubSecTime).
    d += " exposure_start_ns=" + std::to_string(frame.exposure_start.time_since_epoch().count());
    d += " exposure_end_ns=" + std::to_string(frame.exposure_end.time_since_epoch().count());
    d += " backend=" + description_value(frame.camera.backend);
    d += " serial=" + description_value(frame.camera.serial);
    d += std::string(" simulated=") + (frame.camera.simulated ? "1" : "0");
    // dcraw (and LibRaw) fread() a fixed 512 bytes at the description's offset; libtiff may put
    // it near the end of the file, so pad it to exactly 512 bytes with its NUL.
    constexpr std::size_t kDcrawDescriptionBytes = 512;
    if (d.size() >= kDcrawDescriptionBytes) {
        throw RawFileError("cannot write DNG: camera identity too long for the description (" +
                           std::to_string(d.size()) + " bytes)");
    }
    d.resize(kDcrawDescriptionBytes - 1, ' ');
    return d;
}

std::map<std::string, std::string> parse_description(const std::string& text) {
    std::map<std::string, std::string> fields;
    std::istringstream in(text);
    std::string word;
    if (!(in >> word) || word != kDescriptionMagic) {
        return fields;
    }
    while (in >> word) {
        const auto eq = word.find('=');
        if (eq != std::string::npos) {
            fields[word.substr(0, eq)] = percent_decode(word.substr(eq + 1));
        }
    }
    return fields;
}

// ---------------------------------------------------------------- libtiff in memory

struct MemoryStream {
    std::vector<unsigned char> bytes;
    std::uint64_t position = 0;
};

tmsize_t stream_read(thandle_t handle, void* buffer, tmsize_t size) {
    auto* s = static_cast<MemoryStream*>(handle);
    if (s->position >= s->bytes.size() || size <= 0) {
        return 0;
    }
    const auto n = std::min<std::uint64_t>(static_cast<std::uint64_t>(size), s->bytes.size() - s->position);
    std::memcpy(buffer, s->bytes.data() + s->position, n);
    s->position += n;
    return static_cast<tmsize_t>(n);
}

tmsize_t stream_write(thandle_t handle, void* buffer, tmsize_t size) {
    auto* s = static_cast<MemoryStream*>(handle);
    if (size <= 0) {
        return 0;
    }
    const auto end = s->position + static_cast<std::uint64_t>(size);
    if (end > s->bytes.size()) {
        s->bytes.resize(end);
    }
    std::memcpy(s->bytes.data() + s->position, buffer, static_cast<std::size_t>(size));
    s->position = end;
    return size;
}

toff_t stream_seek(thandle_t handle, toff_t offset, int whence) {
    auto* s = static_cast<MemoryStream*>(handle);
    std::uint64_t base = 0;
    if (whence == SEEK_CUR) {
        base = s->position;
    } else if (whence == SEEK_END) {
        base = s->bytes.size();
    }
    s->position = base + offset;
    return s->position;
}

int stream_close(thandle_t) { return 0; }
toff_t stream_size(thandle_t handle) { return static_cast<MemoryStream*>(handle)->bytes.size(); }
int stream_map(thandle_t, void**, toff_t*) { return 0; }
void stream_unmap(thandle_t, void*, toff_t) {}

struct TiffCloser {
    void operator()(TIFF* tif) const { TIFFClose(tif); }
};

void validate_frame(const RawFrame& f) {
    const auto fail = [](const std::string& why) { throw RawFileError("cannot write DNG: " + why); };
    // dcraw and LibRaw refuse raws narrower or shorter than 22 px.
    if (f.width_px < 22 || f.height_px < 22 || f.width_px > 65535 || f.height_px > 65535) {
        fail("frame size " + std::to_string(f.width_px) + "x" + std::to_string(f.height_px) +
             " is out of range (22 to 65535 px each way; raw decoders reject smaller frames)");
    }
    if (f.cfa_dn.size() != static_cast<std::size_t>(f.width_px) * static_cast<std::size_t>(f.height_px)) {
        fail("frame has " + std::to_string(f.cfa_dn.size()) + " samples for " + std::to_string(f.width_px) + "x" +
             std::to_string(f.height_px));
    }
    if (f.black_level_dn < 0 || f.white_level_dn <= f.black_level_dn || f.white_level_dn > 65535) {
        fail("black level " + std::to_string(f.black_level_dn) + " / white level " + std::to_string(f.white_level_dn) +
             " are inconsistent");
    }
    if (!(f.settings.shutter_s > 0.0) || !(f.settings.f_number > 0.0) || f.settings.iso <= 0 ||
        f.settings.iso > 65535) {
        fail("exposure settings must be positive (shutter " + std::to_string(f.settings.shutter_s) + " s, f/" +
             std::to_string(f.settings.f_number) + ", ISO " + std::to_string(f.settings.iso) + ")");
    }
    if (f.exposure_end < f.exposure_start) {
        fail("exposure ends before it starts");
    }
}

// EXIF wants local wall-clock fields; ours are UTC, and OffsetTimeOriginal says so.
std::string exif_datetime(UtcTime t) {
    const std::string iso = format_iso8601_utc(t);  // 2026-12-13T10:15:00.000Z
    std::string out = iso.substr(0, 19);
    out[4] = ':';
    out[7] = ':';
    out[10] = ' ';
    return out;
}

std::string exif_subsec(UtcTime t) { return format_iso8601_utc(t).substr(20, 3); }

void set_or_throw(bool ok, const char* tag) {
    if (!ok) {
        throw RawFileError(std::string("cannot write DNG: libtiff rejected tag ") + tag);
    }
}

}  // namespace

std::vector<unsigned char> encode_dng(const RawFrame& frame) {
    validate_frame(frame);
    MemoryStream stream;
    // The strip plus a few kB of tags: one allocation instead of repeated growth of ~40 MB.
    stream.bytes.reserve(frame.cfa_dn.size() * sizeof(std::uint16_t) + 64 * 1024);
    std::unique_ptr<TIFF, TiffCloser> tif(TIFFClientOpen("skyprobe.dng", "w", &stream, stream_read, stream_write,
                                                         stream_seek, stream_close, stream_size, stream_map,
                                                         stream_unmap));
    if (!tif) {
        throw RawFileError("cannot write DNG: libtiff could not open a memory stream");
    }
    TIFF* t = tif.get();

    // The EXIF directory goes first so IFD0 can point at it when it is written.
    set_or_throw(TIFFCreateEXIFDirectory(t) == 0, "EXIF directory");
    const std::uint16_t iso = static_cast<std::uint16_t>(frame.settings.iso);
    const std::uint8_t exif_version[4] = {'0', '2', '3', '1'};
    const std::string start = exif_datetime(frame.exposure_start);
    const std::string subsec = exif_subsec(frame.exposure_start);
    set_or_throw(TIFFSetField(t, EXIFTAG_EXIFVERSION, exif_version), "ExifVersion");
    set_or_throw(TIFFSetField(t, EXIFTAG_EXPOSURETIME, frame.settings.shutter_s), "ExposureTime");
    set_or_throw(TIFFSetField(t, EXIFTAG_FNUMBER, frame.settings.f_number), "FNumber");
    set_or_throw(TIFFSetField(t, EXIFTAG_ISOSPEEDRATINGS, std::uint16_t{1}, &iso), "ISOSpeedRatings");
    set_or_throw(TIFFSetField(t, EXIFTAG_DATETIMEORIGINAL, start.c_str()), "DateTimeOriginal");
    set_or_throw(TIFFSetField(t, EXIFTAG_SUBSECTIMEORIGINAL, subsec.c_str()), "SubSecTimeOriginal");
    set_or_throw(TIFFSetField(t, EXIFTAG_OFFSETTIMEORIGINAL, "+00:00"), "OffsetTimeOriginal");
    std::uint64_t exif_offset = 0;
    set_or_throw(TIFFWriteCustomDirectory(t, &exif_offset) != 0, "EXIF directory");
    // TIFFCreateDirectory does not release a custom directory's values; free them first.
    TIFFFreeDirectory(t);
    set_or_throw(TIFFCreateDirectory(t) == 0, "IFD0");

    const auto width = static_cast<std::uint32_t>(frame.width_px);
    const auto height = static_cast<std::uint32_t>(frame.height_px);
    set_or_throw(TIFFSetField(t, TIFFTAG_SUBFILETYPE, 0), "NewSubFileType");
    set_or_throw(TIFFSetField(t, TIFFTAG_IMAGEWIDTH, width), "ImageWidth");
    set_or_throw(TIFFSetField(t, TIFFTAG_IMAGELENGTH, height), "ImageLength");
    set_or_throw(TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 16), "BitsPerSample");
    set_or_throw(TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 1), "SamplesPerPixel");
    set_or_throw(TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_NONE), "Compression");
    set_or_throw(TIFFSetField(t, TIFFTAG_PHOTOMETRIC, 32803), "PhotometricInterpretation");
    set_or_throw(TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG), "PlanarConfiguration");
    set_or_throw(TIFFSetField(t, TIFFTAG_ORIENTATION, ORIENTATION_TOPLEFT), "Orientation");
    set_or_throw(TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, height), "RowsPerStrip");
    set_or_throw(TIFFSetField(t, TIFFTAG_MAKE, frame.camera.make.c_str()), "Make");
    set_or_throw(TIFFSetField(t, TIFFTAG_MODEL, frame.camera.model.c_str()), "Model");
    set_or_throw(TIFFSetField(t, TIFFTAG_SOFTWARE, "skyprobe"), "Software");
    set_or_throw(TIFFSetField(t, TIFFTAG_DATETIME, start.c_str()), "DateTime");
    const std::string description = make_description(frame);
    set_or_throw(TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, description.c_str()), "ImageDescription");

    const std::uint8_t dng_version[4] = {1, 4, 0, 0};
    const std::uint8_t dng_backward[4] = {1, 1, 0, 0};
    set_or_throw(TIFFSetField(t, TIFFTAG_DNGVERSION, dng_version), "DNGVersion");
    set_or_throw(TIFFSetField(t, TIFFTAG_DNGBACKWARDVERSION, dng_backward), "DNGBackwardVersion");
    const std::string unique_model = frame.camera.make + " " + frame.camera.model;
    set_or_throw(TIFFSetField(t, TIFFTAG_UNIQUECAMERAMODEL, unique_model.c_str()), "UniqueCameraModel");
    if (!frame.camera.serial.empty()) {
        set_or_throw(TIFFSetField(t, TIFFTAG_CAMERASERIALNUMBER, frame.camera.serial.c_str()), "CameraSerialNumber");
    }
    const std::uint16_t repeat[2] = {2, 2};
    std::uint8_t pattern[4];
    for (std::size_t i = 0; i < 4; ++i) {
        pattern[i] = static_cast<std::uint8_t>(frame.cfa.at[i]);  // 0 red, 1 green, 2 blue, as DNG
    }
    const std::uint8_t plane_colors[3] = {0, 1, 2};
    set_or_throw(TIFFSetField(t, TIFFTAG_CFAREPEATPATTERNDIM, repeat), "CFARepeatPatternDim");
    set_or_throw(TIFFSetField(t, TIFFTAG_CFAPATTERN, std::uint16_t{4}, pattern), "CFAPattern");
    set_or_throw(TIFFSetField(t, TIFFTAG_CFAPLANECOLOR, std::uint16_t{3}, plane_colors), "CFAPlaneColor");
    set_or_throw(TIFFSetField(t, TIFFTAG_CFALAYOUT, 1), "CFALayout");
    const float black = static_cast<float>(frame.black_level_dn);
    const std::uint32_t white = static_cast<std::uint32_t>(frame.white_level_dn);
    set_or_throw(TIFFSetField(t, TIFFTAG_BLACKLEVEL, std::uint16_t{1}, &black), "BlackLevel");
    set_or_throw(TIFFSetField(t, TIFFTAG_WHITELEVEL, std::uint16_t{1}, &white), "WhiteLevel");
    // DNG requires a colour matrix for a colour CFA. The project never uses it (colour comes from
    // the rig calibration), so an identity XYZ->camera matrix under D65 is declared.
    const float color_matrix[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const float neutral[3] = {1, 1, 1};
    set_or_throw(TIFFSetField(t, TIFFTAG_COLORMATRIX1, std::uint16_t{9}, color_matrix), "ColorMatrix1");
    set_or_throw(TIFFSetField(t, TIFFTAG_CALIBRATIONILLUMINANT1, 21), "CalibrationIlluminant1");
    set_or_throw(TIFFSetField(t, TIFFTAG_ASSHOTNEUTRAL, std::uint16_t{3}, neutral), "AsShotNeutral");
    set_or_throw(TIFFSetField(t, TIFFTAG_EXIFIFD, exif_offset), "ExifIFD");

    const auto bytes = static_cast<tmsize_t>(frame.cfa_dn.size() * sizeof(std::uint16_t));
    // libtiff takes a non-const buffer but only reads it for uncompressed data.
    if (TIFFWriteEncodedStrip(t, 0, const_cast<std::uint16_t*>(frame.cfa_dn.data()), bytes) != bytes) {
        throw RawFileError("cannot write DNG: libtiff failed to write the image strip");
    }
    if (!TIFFWriteDirectory(t)) {
        throw RawFileError("cannot write DNG: libtiff failed to write IFD0");
    }
    tif.reset();
    return std::move(stream.bytes);
}

void write_dng(const RawFrame& frame, const std::filesystem::path& path) {
    std::vector<unsigned char> bytes;
    try {
        bytes = encode_dng(frame);
    } catch (const RawFileError& e) {
        throw RawFileError(std::string(e.what()) + " (file '" + path.string() + "')");
    }
    try {
        write_file_atomically(path, bytes);
    } catch (const std::runtime_error& e) {
        throw RawFileError(e.what());
    }
}

namespace {

// ---------------------------------------------------------------- LibRaw

[[noreturn]] void raw_error(const std::string& name, const std::string& why) {
    throw RawFileError("raw file '" + name + "': " + why);
}

// Snap a float-precision EXIF value back onto the nominal scale it came from, so 1/8000 stays
// 0.000125 exactly; values off the scale are kept as read.
double nominal_or_read(double value, const std::vector<double>& scale) {
    for (const double nominal : scale) {
        if (std::abs(value - nominal) <= 1e-5 * nominal) {
            return nominal;
        }
    }
    return value;
}

CfaColor cfa_color_of(int libraw_color, const std::string& name) {
    switch (libraw_color) {
        case 0:
            return CfaColor::red;
        case 1:
        case 3:
            return CfaColor::green;
        case 2:
            return CfaColor::blue;
        default:
            raw_error(name, "unexpected CFA colour index " + std::to_string(libraw_color));
    }
}

// LibRaw hands back the EXIF wall-clock fields through mktime; undo that to get the fields,
// then read them as UTC (the rig's cameras are set to UTC; our DNGs say +00:00).
UtcTime timestamp_as_utc(std::time_t stamp) {
    std::tm fields{};
    localtime_r(&stamp, &fields);
    return UtcTime{std::chrono::seconds{timegm(&fields)}};
}

int uniform_black_level(LibRaw& raw) {
    const auto& c = raw.imgdata.color;
    double sum = 0.0;
    int count = 0;
    // Per-position black over a 2x2 tile: base + per-channel + the repeating pattern.
    for (int row = 0; row < 2; ++row) {
        for (int col = 0; col < 2; ++col) {
            double black = c.black;
            const int ch = raw.COLOR(row, col);
            black += c.cblack[ch];
            if (c.cblack[4] > 0 && c.cblack[5] > 0) {
                black += c.cblack[6 + (row % c.cblack[4]) * c.cblack[5] + (col % c.cblack[5])];
            }
            sum += black;
            ++count;
        }
    }
    // A camera with channel-wise black levels a few DN apart gets their mean: the frame model
    // carries one black level.
    return static_cast<int>(std::lround(sum / count));
}

// Everything a file's tags say, checked as read_raw checks it, from a LibRaw that has opened the
// file but not unpacked its pixels.
RawFileInfo info_from_tags(LibRaw& raw, const std::string& name) {
    const libraw_data_t& d = raw.imgdata;
    if (d.idata.filters == 0) {
        raw_error(name, "has no colour filter array (not a Bayer raw)");
    }
    if (d.idata.filters < 1000) {
        raw_error(name, "has a non-Bayer colour filter array (filters code " + std::to_string(d.idata.filters) + ")");
    }
    // LibRaw's colour indices mean R, G, B, G only for an RGB sensor (not CMYG and the like).
    const std::string colours(d.idata.cdesc, strnlen(d.idata.cdesc, sizeof d.idata.cdesc));
    if (colours.substr(0, 3) != "RGB" || d.idata.colors != 3) {
        raw_error(name, "is not an RGB Bayer raw (colours '" + colours + "')");
    }
    if (!(d.other.shutter > 0.0f) || !(d.other.aperture > 0.0f) || !(d.other.iso_speed > 0.0f)) {
        raw_error(name, "is missing exposure tags (ExposureTime " + std::to_string(d.other.shutter) + ", FNumber " +
                            std::to_string(d.other.aperture) + ", ISO " + std::to_string(d.other.iso_speed) + ")");
    }

    RawFileInfo info;
    const auto& s = d.sizes;
    info.width_px = s.width;
    info.height_px = s.height;
    if (info.width_px < 2 || info.height_px < 2 || s.left_margin + s.width > s.raw_width ||
        s.top_margin + s.height > s.raw_height) {
        raw_error(name, "has an inconsistent raw geometry");
    }
    for (int y = 0; y < 2; ++y) {
        for (int x = 0; x < 2; ++x) {
            info.cfa.at[static_cast<std::size_t>(y * 2 + x)] = cfa_color_of(raw.COLOR(y, x), name);
        }
    }
    // The 2x2 tile must repeat: LibRaw's filter code can describe longer (8x2) patterns.
    for (int y = 0; y < 8; ++y) {
        for (int x = 0; x < 8; ++x) {
            if (cfa_color_of(raw.COLOR(y, x), name) != info.cfa.color(x, y)) {
                raw_error(name, "has a CFA pattern that does not repeat every 2x2 pixels");
            }
        }
    }

    info.settings.shutter_s = nominal_or_read(d.other.shutter, standard_shutter_speeds_s(1.0 / 8000, 30.0));
    info.settings.f_number = nominal_or_read(d.other.aperture, standard_f_numbers(1.0, 64.0));
    info.settings.iso = static_cast<int>(std::lround(d.other.iso_speed));

    info.camera.make = d.idata.make;
    info.camera.model = d.idata.model;
    info.camera.serial = d.shootinginfo.BodySerial;
    info.camera.backend = "file";

    const auto ours = parse_description(d.other.desc);
    if (!ours.empty()) {
        try {
            info.exposure_start = UtcTime{Duration{std::stoll(ours.at("exposure_start_ns"))}};
            info.exposure_end = UtcTime{Duration{std::stoll(ours.at("exposure_end_ns"))}};
            info.camera.backend = ours.at("backend");
            info.camera.serial = ours.at("serial");
            info.camera.simulated = ours.at("simulated") == "1";
        } catch (const std::exception& e) {
            raw_error(name, std::string("has a malformed skyprobe description: ") + e.what());
        }
    } else {
        if (d.other.timestamp == 0) {
            raw_error(name, "has no DateTimeOriginal");
        }
        info.exposure_start = timestamp_as_utc(d.other.timestamp);
        info.exposure_end = info.exposure_start + seconds_to_duration(info.settings.shutter_s);
    }
    return info;
}

RawFrame decode_with(LibRaw& raw, const std::string& name) {
    const RawFileInfo info = info_from_tags(raw, name);
    const libraw_data_t& d = raw.imgdata;
    const int status = raw.unpack();
    if (status != LIBRAW_SUCCESS) {
        raw_error(name, std::string("LibRaw cannot unpack it: ") + libraw_strerror(status));
    }
    if (d.rawdata.raw_image == nullptr) {
        raw_error(name, "has no single-channel CFA raw data");
    }

    RawFrame frame;
    frame.width_px = info.width_px;
    frame.height_px = info.height_px;
    const auto& s = d.sizes;
    const std::size_t pitch = s.raw_pitch / sizeof(std::uint16_t);
    // Appended row by row rather than resized then overwritten: no zero-fill of a frame-sized buffer.
    frame.cfa_dn.reserve(static_cast<std::size_t>(frame.width_px) * static_cast<std::size_t>(frame.height_px));
    for (int y = 0; y < frame.height_px; ++y) {
        const std::uint16_t* src =
            d.rawdata.raw_image + (static_cast<std::size_t>(y) + s.top_margin) * pitch + s.left_margin;
        frame.cfa_dn.insert(frame.cfa_dn.end(), src, src + frame.width_px);
    }
    frame.cfa = info.cfa;

    // Black and white levels after unpack: LibRaw may refine them from the pixel data.
    frame.black_level_dn = uniform_black_level(raw);
    frame.white_level_dn = static_cast<int>(d.color.maximum);
    if (frame.white_level_dn <= frame.black_level_dn) {
        raw_error(name, "has a white level (" + std::to_string(frame.white_level_dn) + ") not above its black level (" +
                            std::to_string(frame.black_level_dn) + ")");
    }
    frame.settings = info.settings;
    frame.camera = info.camera;
    frame.exposure_start = info.exposure_start;
    frame.exposure_end = info.exposure_end;
    return frame;
}

// LibRaw's state is large (hundreds of kB): keep it off the stack.
std::unique_ptr<LibRaw> make_processor() { return std::make_unique<LibRaw>(LIBRAW_OPTIONS_NONE); }

// open_file reads the tags (and, for a DNG, where the pixels are) but decodes no pixels.
std::unique_ptr<LibRaw> open_raw_file(const std::filesystem::path& path) {
    const std::string name = path.string();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
        raw_error(name, "does not exist or is not a regular file");
    }
    auto raw = make_processor();
    const int status = raw->open_file(name.c_str());
    if (status != LIBRAW_SUCCESS) {
        raw_error(name, std::string("LibRaw cannot open it: ") + libraw_strerror(status));
    }
    return raw;
}

}  // namespace

RawFrame read_raw(const std::filesystem::path& path) { return decode_with(*open_raw_file(path), path.string()); }

RawFileInfo read_raw_info(const std::filesystem::path& path) {
    return info_from_tags(*open_raw_file(path), path.string());
}

RawFrame decode_raw(const std::vector<unsigned char>& bytes, const std::string& name_for_errors) {
    if (bytes.empty()) {
        raw_error(name_for_errors, "is empty");
    }
    auto raw = make_processor();
    // LibRaw's buffer stream only reads, despite the non-const pointer.
    const int status = raw->open_buffer(const_cast<unsigned char*>(bytes.data()), bytes.size());
    if (status != LIBRAW_SUCCESS) {
        raw_error(name_for_errors, std::string("LibRaw cannot open it: ") + libraw_strerror(status));
    }
    return decode_with(*raw, name_for_errors);
}

}  // namespace skyprobe
