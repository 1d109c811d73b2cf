// `skyprobe backfill --data-dir DIR [--calibration FILE] [--dry-run] [--force]`: gives the probes of
// an archive that lack their sky products the products everywhere they live, the EXR header
// (skyprobe:products) and the catalog, once. Each file is rewritten with bit-identical pixels and
// put in place atomically, its catalog checksum and size following it (storage/exr_rewrite.hpp).
// Takes the archive's lock: it refuses to run beside a daemon on the same data directory.
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "log_to_stderr.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/base/options.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/storage/archive_lock.hpp"
#include "skyprobe/storage/catalog.hpp"
#include "skyprobe/storage/exr_rewrite.hpp"
#include "skyprobe/storage/io.hpp"
#include "skyprobe/storage/paths.hpp"
#include "skyprobe/storage/probe_products.hpp"

namespace skyprobe::cli {
namespace {

constexpr const char* kUsage =
    "usage: skyprobe backfill --data-dir DIR [--calibration FILE] [--dry-run] [--force]\n"
    "  writes the sky products of every archived probe that lacks them into its EXR header and the\n"
    "  catalog; probes whose header has them only get their catalog record. The daemon must not be\n"
    "  running on DIR (the archive's lock is taken). Without --calibration the probes' own fisheye\n"
    "  is used. --dry-run only says what would be done; --force recomputes and rewrites every probe.\n"
    "  Prints counts and failures as JSON; exits 1 when any probe failed.\n";

struct Settings {
    std::filesystem::path data_dir;
    std::optional<Calibration> calibration;
    bool dry_run = false;
    bool force = false;
};

struct Counts {
    int rewritten = 0;    // with --dry-run: would be rewritten
    int already_had = 0;  // the header had products (the catalog was given them when it lacked them)
    nlohmann::json failures = nlohmann::json::array();
};

enum class Outcome { rewritten, already_had };

ComputedProducts compute_for(const Probe& probe, const Settings& s, ProbeProductsMaker& maker) {
    const ProductOptions options;  // no stored figure depends on the ground albedo (facades: the sky part)
    return s.calibration ? maker.compute(probe, *s.calibration, options) : maker.compute(probe, options);
}

// Throws std::runtime_error with the reason the probe did not get its products.
Outcome backfill_probe(Catalog& catalog, StorageIo& io, const ProbeRow& row, const Settings& s,
                       ProbeProductsMaker& maker, const Clock& clock) {
    const std::filesystem::path exr = s.data_dir / row.exr_path;
    const ProbeMetadata metadata = read_probe_metadata(exr);
    if (!s.force) {
        if (const auto in_header = products_from_metadata(metadata)) {
            const auto record = catalog.products_of(row.id);
            if (!s.dry_run && !(record && record->products)) {
                const ComputedProducts from_header{*in_header, "", metadata.sun.apparent_elevation_deg};
                if (!record_products(catalog, row.id, from_header, clock.now()))
                    throw std::runtime_error("the catalog refused the header's products");
            }
            return Outcome::already_had;
        }
    }
    if (s.calibration && metadata.calibration_id != s.calibration->id)
        throw std::runtime_error("the probe was taken with calibration '" + metadata.calibration_id + "', not '" +
                                 s.calibration->id + "'");
    if (s.dry_run) return Outcome::rewritten;
    Probe probe = read_probe_exr(exr);
    const ComputedProducts computed = compute_for(probe, s, maker);
    if (!computed.products) throw std::runtime_error(computed.error);
    set_products_in_metadata(probe.metadata, *computed.products);
    rewrite_probe_exr(catalog, s.data_dir, row, probe, io);
    if (!record_products(catalog, row.id, computed, clock.now()))
        throw std::runtime_error("the file has its products but the catalog refused them (run again)");
    return Outcome::rewritten;
}

Settings settings_from(const Options& o) {
    Settings s;
    const auto dir = o.get("--data-dir");
    if (!dir) throw UsageError("backfill needs --data-dir DIR");
    s.data_dir = *dir;
    if (!std::filesystem::exists(s.data_dir / kCatalogFileName))
        throw std::invalid_argument("no archive at " + s.data_dir.string() + " (it has no " + kCatalogFileName + ")");
    if (const auto file = o.get("--calibration")) s.calibration = load_calibration(*file);
    s.dry_run = o.flag("--dry-run");
    s.force = o.flag("--force");
    return s;
}

}  // namespace

int cmd_backfill(const Args& args) {
    const auto o = parse_command_line(args, {"--data-dir", "--calibration"}, {"--dry-run", "--force"}, kUsage);
    if (!o) return 0;
    log_to_stderr("skyprobe-backfill");
    const Settings s = settings_from(*o);
    const ArchiveLock lock(s.data_dir);
    Catalog catalog(s.data_dir / kCatalogFileName);
    const auto io = make_posix_storage_io();
    const RewriteResolution interrupted = resolve_exr_rewrite_journal(catalog, s.data_dir, *io);
    const auto clock = make_system_clock();
    ProbeProductsMaker maker;
    Counts counts;
    for (const ProbeRow& row : catalog.all_probes()) {
        if (row.status != ProbeStatus::ok) continue;
        try {
            const Outcome outcome = backfill_probe(catalog, *io, row, s, maker, *clock);
            ++(outcome == Outcome::rewritten ? counts.rewritten : counts.already_had);
        } catch (const std::exception& e) {
            counts.failures.push_back({{"id", row.id}, {"exr_path", row.exr_path}, {"reason", e.what()}});
            std::cerr << "skyprobe backfill: probe " << row.id << " (" << row.exr_path << "): " << e.what() << "\n";
        }
    }
    const nlohmann::json report{{"data_dir", s.data_dir.string()},
                                {"dry_run", s.dry_run},
                                {"force", s.force},
                                {"interrupted_rewrite", to_string(interrupted)},
                                {"rewritten", counts.rewritten},
                                {"already_had", counts.already_had},
                                {"failed", counts.failures.size()},
                                {"failures", counts.failures}};
    std::cout << report.dump(2) << "\n";
    return counts.failures.empty() ? 0 : 1;
}

}  // namespace skyprobe::cli
