#include "skyprobe/storage/paths.hpp"

#include <fcntl.h>
#include <linux/openat2.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>

#include <algorithm>
#include <chrono>
#include <cstdio>

namespace skyprobe {

namespace {

std::string date_directories(UtcTime t) {
    const std::chrono::year_month_day date{std::chrono::floor<std::chrono::days>(t)};
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%04d/%02u/%02u", static_cast<int>(date.year()),
                  static_cast<unsigned>(date.month()), static_cast<unsigned>(date.day()));
    return buffer;
}

std::string stem(UtcTime t, int duplicate) {
    std::string s = format_compact_utc(t);
    if (duplicate > 0) s += "-" + std::to_string(duplicate);
    return s;
}

bool safe_char(char ch) {
    return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' ||
           ch == '_' || ch == '-';
}

}  // namespace

std::string probe_relative_stem(UtcTime capture_start, int duplicate) {
    return "probes/" + date_directories(capture_start) + "/" + stem(capture_start, duplicate);
}

std::string probe_exr_relative_path(UtcTime capture_start, int duplicate) {
    return probe_relative_stem(capture_start, duplicate) + ".exr";
}

std::string preview_relative_path(const std::string& exr_relative_path) {
    const std::string ext = ".exr";
    if (exr_relative_path.size() > ext.size() &&
        exr_relative_path.compare(exr_relative_path.size() - ext.size(), ext.size(), ext) == 0)
        return exr_relative_path.substr(0, exr_relative_path.size() - ext.size()) + ".jpg";
    return exr_relative_path + ".jpg";
}

std::string raw_relative_path(UtcTime capture_start, int frame_index, int duplicate) {
    return "raws/" + date_directories(capture_start) + "/" + stem(capture_start, duplicate) + "-f" +
           std::to_string(frame_index) + ".dng";
}

std::string raw_relative_path_for(const std::string& exr_relative_path, int frame_index) {
    std::string stem = exr_relative_path;
    if (stem.rfind("probes/", 0) == 0) stem = "raws/" + stem.substr(7);
    if (stem.size() > 4 && stem.compare(stem.size() - 4, 4, ".exr") == 0) stem.resize(stem.size() - 4);
    return stem + "-f" + std::to_string(frame_index) + ".dng";
}

bool is_safe_relative_path(const std::string& relative_path) {
    if (relative_path.empty() || relative_path.size() > 512 || relative_path.front() == '/') return false;
    std::size_t begin = 0;
    while (begin <= relative_path.size()) {
        const std::size_t end = std::min(relative_path.find('/', begin), relative_path.size());
        const std::string segment = relative_path.substr(begin, end - begin);
        if (segment.empty() || segment == "." || segment == "..") return false;
        for (char ch : segment)
            if (!safe_char(ch)) return false;
        begin = end + 1;
    }
    return true;
}

int open_beneath(const std::filesystem::path& root, const std::string& relative_path) {
    const int dir = ::open(root.c_str(), O_PATH | O_DIRECTORY | O_CLOEXEC);
    if (dir < 0) return -1;
    open_how how{};
    how.flags = O_RDONLY | O_CLOEXEC;
    how.resolve = RESOLVE_BENEATH | RESOLVE_NO_MAGICLINKS;
    int fd = static_cast<int>(::syscall(SYS_openat2, dir, relative_path.c_str(), &how, sizeof how));
    if (fd < 0 && errno == ENOSYS) {
        // Kernels before 5.6: resolve the path and check it is still under the root.
        std::error_code ec;
        const auto real_root = std::filesystem::canonical(root, ec);
        const auto real = std::filesystem::canonical(root / relative_path, ec);
        const auto rel = real.lexically_relative(real_root);
        if (ec || rel.empty() || *rel.begin() == "..") {
            errno = EXDEV;
        } else {
            fd = ::open(real.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
        }
    }
    const int saved = errno;
    ::close(dir);
    errno = saved;
    return fd;
}

bool resolves_beneath(const std::filesystem::path& root, const std::filesystem::path& path) {
    std::error_code ec;
    const auto real_root = std::filesystem::canonical(root, ec);
    if (ec) return false;
    std::filesystem::path existing = path;
    std::filesystem::path rest;
    // The nearest ancestor that exists (a symlink counts as existing, whatever it points at).
    while (!existing.empty() && !std::filesystem::exists(std::filesystem::symlink_status(existing, ec))) {
        rest = existing.filename() / rest;
        existing = existing.parent_path();
    }
    const auto real = std::filesystem::canonical(existing, ec);
    if (ec) return false;  // a dangling symlink, a loop: not followed
    const auto rel = (real / rest).lexically_normal().lexically_relative(real_root);
    return !rel.empty() && *rel.begin() != "..";
}

}  // namespace skyprobe
