#include "skyprobe/storage/exr_rewrite.hpp"

#include <cstring>
#include <exception>
#include <fstream>
#include <sstream>
#include <vector>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/storage/paths.hpp"

namespace skyprobe {

namespace fs = std::filesystem;

namespace {

struct Journal {
    std::int64_t probe_id = 0;
    std::string exr_path;  // relative to the data directory
    std::string staging_path;
    std::string old_sha256;
    std::string new_sha256;
    std::uint64_t new_byte_size = 0;
};

NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE(Journal, probe_id, exr_path, staging_path, old_sha256, new_sha256, new_byte_size)

fs::path journal_path(const fs::path& data_dir) { return data_dir / kExrRewriteJournalFileName; }

void write_journal(const fs::path& data_dir, const Journal& journal) {
    const std::string text = nlohmann::json(journal).dump();
    write_file_atomically(journal_path(data_dir), {reinterpret_cast<const unsigned char*>(text.data()), text.size()});
}

fs::path archive_file(const fs::path& data_dir, const std::string& relative) {
    if (!is_safe_relative_path(relative))
        throw StorageError("not an archive path: \"" + relative.substr(0, 200) + "\"");
    return data_dir / relative;
}

// Beside the target, with kTempMarker in its name (start-up recovery removes a leftover) and the
// target's extension kept.
std::string staging_relative_path(const std::string& exr_relative) {
    const fs::path p(exr_relative);
    return (p.parent_path() / ("." + p.stem().string() + kTempMarker + ".rewrite" + p.extension().string()))
        .generic_string();
}

template <class T>
bool same_bits(const std::vector<T>& a, const std::vector<T>& b) {
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

// Why the file read back is not `expected` with its header; empty when it is.
std::string read_back_difference(const Probe& back, const Probe& expected) {
    if (back.width_px != expected.width_px || back.height_px != expected.height_px) return "its size differs";
    if (!same_bits(back.rgb_cd_m2, expected.rgb_cd_m2)) return "its RGB pixels differ";
    if (!same_bits(back.validity, expected.validity)) return "its validity channel differs";
    if (back.metadata.products_json != expected.metadata.products_json) return "its skyprobe:products differs";
    if (back.metadata.capture_start != expected.metadata.capture_start ||
        back.metadata.calibration_id != expected.metadata.calibration_id)
        return "its header differs";
    return {};
}

void remove_if_present(StorageIo& io, const fs::path& p) {
    try {
        io.remove_file(p);
    } catch (const std::exception& e) {
        spdlog::warn("event=archive_remove_failed path={} error=\"{}\"", p.string(), e.what());
    }
}

}  // namespace

const char* to_string(RewriteResolution r) {
    switch (r) {
        case RewriteResolution::none:
            return "none";
        case RewriteResolution::completed:
            return "completed";
        case RewriteResolution::rolled_back:
            return "rolled_back";
        case RewriteResolution::unresolved:
            return "unresolved";
    }
    return "unresolved";
}

ProbeRow rewrite_probe_exr(Catalog& catalog, const fs::path& data_dir, const ProbeRow& row, const Probe& probe,
                           StorageIo& io) {
    // One journal at a time: an earlier rewrite the catalog refused to finish is finished first.
    if (fs::exists(journal_path(data_dir))) resolve_exr_rewrite_journal(catalog, data_dir, io);
    const fs::path target = archive_file(data_dir, row.exr_path);
    const std::string old_sha256 = sha256_file_hex(target);
    if (old_sha256 != row.exr_sha256)
        throw StorageError("archive: " + row.exr_path + " does not have the catalog's checksum (file " + old_sha256 +
                           ", catalog " + row.exr_sha256 + "); it is not rewritten");
    Journal journal{row.id, row.exr_path, staging_relative_path(row.exr_path), old_sha256, "", 0};
    const fs::path staging = data_dir / journal.staging_path;
    try {
        io.write_exr(probe, staging);
        const std::string difference = read_back_difference(read_probe_exr(staging), probe);
        if (!difference.empty())
            throw StorageError("archive: the rewritten " + row.exr_path + " read back wrong (" + difference + ")");
        journal.new_sha256 = sha256_file_hex(staging);
        journal.new_byte_size = static_cast<std::uint64_t>(fs::file_size(staging));
    } catch (...) {
        remove_if_present(io, staging);
        throw;
    }
    write_journal(data_dir, journal);
    try {
        io.replace_file(staging, target);
    } catch (const std::exception& e) {
        const RewriteResolution r = resolve_exr_rewrite_journal(catalog, data_dir, io);
        throw StorageError("archive: replacing " + row.exr_path + " failed (" + e.what() + "); " + to_string(r));
    }
    catalog.set_exr_file(row.id, journal.new_byte_size, journal.new_sha256);
    io.remove_file(journal_path(data_dir));
    ProbeRow out = row;
    out.exr_byte_size = journal.new_byte_size;
    out.exr_sha256 = journal.new_sha256;
    spdlog::info("event=probe_exr_rewritten id={} path={} exr_bytes={}", row.id, row.exr_path, out.exr_byte_size);
    return out;
}

RewriteResolution resolve_exr_rewrite_journal(Catalog& catalog, const fs::path& data_dir, StorageIo& io) {
    const fs::path path = journal_path(data_dir);
    if (!fs::exists(path)) return RewriteResolution::none;
    std::ifstream in(path, std::ios::binary);
    std::stringstream text;
    text << in.rdbuf();
    const auto j = nlohmann::json::parse(text.str(), nullptr, false);
    RewriteResolution resolution = RewriteResolution::unresolved;
    Journal journal;
    std::string in_place;
    try {
        if (j.is_discarded()) throw std::invalid_argument("the journal is not JSON");
        journal = j.get<Journal>();
        in_place = sha256_file_hex(archive_file(data_dir, journal.exr_path));
        if (in_place == journal.new_sha256) {
            catalog.set_exr_file(journal.probe_id, journal.new_byte_size, journal.new_sha256);
            resolution = RewriteResolution::completed;
        } else if (in_place == journal.old_sha256) {
            resolution = RewriteResolution::rolled_back;
        }
        remove_if_present(io, archive_file(data_dir, journal.staging_path));
    } catch (const StorageError& e) {
        if (in_place == journal.new_sha256 && !in_place.empty()) throw;  // the catalog refused: try again later
        spdlog::error("event=exr_rewrite_unresolved journal={} error=\"{}\"", path.string(), e.what());
    } catch (const std::exception& e) {
        spdlog::error("event=exr_rewrite_unresolved journal={} error=\"{}\"", path.string(), e.what());
    }
    if (resolution == RewriteResolution::unresolved)
        spdlog::error(
            "event=exr_rewrite_unresolved id={} path={} file_sha256={} note=\"neither the old nor the new "
            "file is in place; the catalog's checksum is left as it was\"",
            journal.probe_id, journal.exr_path, in_place);
    else
        spdlog::warn("event=exr_rewrite_resolved id={} path={} outcome={}", journal.probe_id, journal.exr_path,
                     to_string(resolution));
    io.remove_file(path);
    fsync_directory(data_dir);
    return resolution;
}

}  // namespace skyprobe
