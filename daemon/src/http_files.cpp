#include "http_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <vector>

#include "http_support.hpp"
#include "skyprobe/daemon/http_api.hpp"
#include "skyprobe/daemon/http_ranges.hpp"
#include "skyprobe/storage/paths.hpp"

namespace skyprobe::daemon {

namespace {

constexpr std::size_t kStreamChunkBytes = 64 * 1024;

// An open archive file, streamed with pread: HTTP threads never hold a lock while sending.
struct OpenFile {
    int fd = -1;
    std::uint64_t size = 0;
    std::int64_t mtime_s = 0;
    ~OpenFile() {
        if (fd >= 0) ::close(fd);
    }
};

// RFC 7232 §3.2: "*" matches any current file only as the whole field value.
bool etag_matches(const std::string& if_none_match, const std::string& etag) {
    std::size_t pos = 0;
    while (pos < if_none_match.size()) {
        auto comma = if_none_match.find(',', pos);
        if (comma == std::string::npos) comma = if_none_match.size();
        std::string tag = if_none_match.substr(pos, comma - pos);
        tag.erase(0, tag.find_first_not_of(" \t"));
        tag.erase(tag.find_last_not_of(" \t") + 1);
        if (tag == "*" && pos == 0 && comma == if_none_match.size()) return true;
        if (tag.rfind("W/", 0) == 0) tag = tag.substr(2);  // weak comparison, RFC 7232 §3.2
        if (tag == etag) return true;
        pos = comma + 1;
    }
    return false;
}

// Streams `pieces` (literal bytes and spans of the open file) as one body of known length.
void set_body_pieces(httplib::Response& res, const std::shared_ptr<OpenFile>& file, std::vector<BodyPiece> pieces,
                     const std::string& content_type, const std::shared_ptr<DownloadThrottle>& throttle) {
    const std::uint64_t length = total_length(pieces);
    auto shared = std::make_shared<const std::vector<BodyPiece>>(std::move(pieces));
    res.set_content_provider(
        static_cast<std::size_t>(length), content_type,
        [file, shared, throttle](std::size_t offset, std::size_t, httplib::DataSink& sink) {
            std::uint64_t at = 0;
            for (const BodyPiece& piece : *shared) {
                if (offset >= at + piece.length()) {
                    at += piece.length();
                    continue;
                }
                const std::uint64_t within = offset - at;
                if (!piece.file_length) return sink.write(piece.literal.data() + within, piece.literal.size() - within);
                std::vector<char> buf(
                    static_cast<std::size_t>(std::min<std::uint64_t>(piece.file_length - within, kStreamChunkBytes)));
                const ssize_t n =
                    ::pread(file->fd, buf.data(), buf.size(), static_cast<off_t>(piece.file_offset + within));
                if (n <= 0) return false;
                throttle->acquire(static_cast<std::size_t>(n));
                return sink.write(buf.data(), static_cast<std::size_t>(n));
            }
            return false;
        });
}

}  // namespace

void serve_file(const httplib::Request& req, httplib::Response& res, const Archive& archive,
                const std::string& relative_path, const std::string& content_type, const std::string& download_name,
                const std::string& etag_seed, bool immutable, const std::shared_ptr<DownloadThrottle>& throttle) {
    if (relative_path.empty() || !is_safe_relative_path(relative_path)) {
        throw ApiError{404, "file_not_found", "this probe has no such file"};
    }
    auto file = std::make_shared<OpenFile>();
    file->fd = open_beneath(archive.data_dir(), relative_path);
    struct stat st {};
    if (file->fd < 0 || ::fstat(file->fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        throw ApiError{404, "file_missing", "the file of this probe is missing from the archive"};
    }
    file->size = static_cast<std::uint64_t>(st.st_size);
    file->mtime_s = static_cast<std::int64_t>(st.st_mtime);
    const std::string etag = "\"" + etag_seed + "-" + std::to_string(file->size) + "\"";
    res.set_header("ETag", etag);
    res.set_header("Last-Modified", http_date(file->mtime_s));
    res.set_header("Accept-Ranges", "bytes");
    res.set_header("Cache-Control", immutable ? "public, max-age=31536000, immutable" : "no-cache");
    if (!download_name.empty()) res.set_header("Content-Disposition", "attachment; filename=\"" + download_name + "\"");
    if (req.has_header("If-None-Match") && etag_matches(req.get_header_value("If-None-Match"), etag)) {
        res.status = 304;
        return;
    }
    const RangeRequest range = parse_byte_ranges(req.get_header_value("Range"), file->size);
    switch (range.verdict) {
        case RangeVerdict::whole:
            res.status = 200;
            if (file->size == 0) {
                res.set_content("", content_type);
            } else {
                set_body_pieces(res, file, {{"", 0, file->size}}, content_type, throttle);
            }
            return;
        case RangeVerdict::partial:
            break;
        case RangeVerdict::too_many:
            res.set_header("Content-Range", "bytes */" + std::to_string(file->size));
            throw ApiError{416, "too_many_ranges",
                           "at most " + std::to_string(kMaxByteRanges) + " ranges may be asked for at once"};
        case RangeVerdict::malformed:
            throw ApiError{416, "range_not_satisfiable", "malformed Range header"};
        case RangeVerdict::unsatisfiable:
            res.set_header("Content-Range", "bytes */" + std::to_string(file->size));
            throw ApiError{416, "range_not_satisfiable",
                           "the requested range lies outside the file's " + std::to_string(file->size) + " bytes"};
    }
    res.status = 206;
    if (range.ranges.size() == 1) {
        const ByteRange& r = range.ranges.front();
        res.set_header("Content-Range", "bytes " + std::to_string(r.first) + "-" + std::to_string(r.last) + "/" +
                                            std::to_string(file->size));
        set_body_pieces(res, file, {{"", r.first, r.length()}}, content_type, throttle);
        return;
    }
    const std::string boundary = "skyprobe-" + etag_seed.substr(0, 24);
    set_body_pieces(res, file, multipart_byteranges(range.ranges, file->size, content_type, boundary),
                    "multipart/byteranges; boundary=" + boundary, throttle);
}

}  // namespace skyprobe::daemon
