// `skyprobe backfill` on a real archive: simulated probes stored by the archive's own code without
// their products (as older builds stored them), a real SQLite catalog, the EXRs read back. Also the
// rewrite's crash safety: a process killed before or after the rename, and failures injected at the
// rename and at the read-back, leave a valid file whose checksum the catalog has.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <system_error>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "cli/run_skyprobe.hpp"
#include "products/sim_probe.hpp"
#include "skyprobe/capture/calibration.hpp"
#include "skyprobe/storage/archive.hpp"
#include "skyprobe/storage/archive_lock.hpp"
#include "skyprobe/storage/exr_rewrite.hpp"
#include "skyprobe/storage/probe_products.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path fresh_dir(const std::string& tag) {
    std::random_device rd;
    const fs::path dir = fs::temp_directory_path() /
                         ("skyprobe-backfill-" + tag + "-" + std::to_string(getpid()) + "-" + std::to_string(rd()));
    fs::create_directories(dir);
    return dir;
}

// Three simulated probes (one per hour of a clear afternoon in Los Angeles), small frames.
const std::vector<test::SimProbe>& sim_probes() {
    static const std::vector<test::SimProbe> probes = [] {
        std::vector<test::SimProbe> out;
        for (const char* time : {"2004-02-19T19:00:00Z", "2004-02-19T20:00:00Z", "2004-02-19T21:00:00Z"}) {
            test::SimSpec spec;
            spec.time = time;
            spec.width_px = 300;
            spec.height_px = 200;
            out.push_back(test::simulate_probe(spec));
        }
        return out;
    }();
    return probes;
}

// Passes through to the real file system, running `at_replace` in place of the rename (or around
// it) and optionally corrupting what write_exr writes.
class SeamIo final : public StorageIo {
public:
    std::function<void(const fs::path& from, const fs::path& to)> at_replace;
    bool corrupt_written_pixels = false;

    void write_exr(const Probe& probe, const fs::path& path) override {
        if (!corrupt_written_pixels) return real_->write_exr(probe, path);
        Probe changed = probe;
        changed.rgb_cd_m2[changed.rgb_cd_m2.size() / 2] += 1.0f;
        real_->write_exr(changed, path);
    }
    void write_file_atomic(const fs::path& path, const std::vector<unsigned char>& bytes) override {
        real_->write_file_atomic(path, bytes);
    }
    void remove_file(const fs::path& path) override { real_->remove_file(path); }
    void replace_file(const fs::path& from, const fs::path& to) override {
        if (at_replace) return at_replace(from, to);
        real_->replace_file(from, to);
    }

private:
    std::shared_ptr<StorageIo> real_ = make_posix_storage_io();
};

class BackfillCommand : public ::testing::Test {
protected:
    void SetUp() override {
        Archive archive(archive_options());
        // The first probe was stored by a build that computed products: its header and the catalog
        // have them. The others are old: neither has.
        for (std::size_t k = 0; k < sim_probes().size(); ++k) {
            Probe probe = sim_probes()[k].probe;
            ComputedProducts computed;
            if (k == 0) {
                ProbeProductsMaker maker;
                computed = maker.compute(probe, sim_probes()[k].calibration, {});
                ASSERT_TRUE(computed.products) << computed.error;
                set_products_in_metadata(probe.metadata, *computed.products);
            }
            const ProbeRow row = archive.store_probe(probe);
            if (k == 0) {
                ASSERT_TRUE(record_products(archive.catalog(), row.id, computed, probe.metadata.capture_end));
            }
            rows_.push_back(row);
        }
        save_calibration(sim_probes()[0].calibration, calibration_file_);
    }
    void TearDown() override {
        std::error_code ec;
        fs::remove_all(dir_, ec);
    }

    ArchiveOptions archive_options() const {
        ArchiveOptions options;
        options.data_dir = data_;
        options.min_free_bytes = 0;
        return options;
    }
    Result backfill(const std::string& extra = "") {
        return skyprobe("backfill --data-dir " + quote(data_.string()) + " --calibration " +
                            quote(calibration_file_.string()) + " " + extra,
                        dir_);
    }
    fs::path exr(std::size_t k) const { return data_ / rows_[k].exr_path; }
    // The catalog and the files as one consistent archive: each ok row's checksum and size are its file's.
    void expect_consistent() {
        Archive archive(archive_options());
        for (const ProbeRow& row : archive.catalog().all_probes()) {
            EXPECT_TRUE(archive.verify_checksum(row)) << row.exr_path;
            EXPECT_EQ(row.exr_byte_size, fs::file_size(data_ / row.exr_path)) << row.exr_path;
        }
        EXPECT_FALSE(fs::exists(data_ / kExrRewriteJournalFileName));
    }
    static void expect_same_pixels(const Probe& a, const Probe& b) {
        ASSERT_EQ(a.rgb_cd_m2.size(), b.rgb_cd_m2.size());
        EXPECT_EQ(std::memcmp(a.rgb_cd_m2.data(), b.rgb_cd_m2.data(), a.rgb_cd_m2.size() * sizeof(float)), 0);
        EXPECT_EQ(a.validity, b.validity);
    }
    // Rewrites probe `k` with its products in a child process whose io runs `at_replace`.
    int rewrite_in_child(std::size_t k, const std::function<void(const fs::path&, const fs::path&)>& at_replace) {
        const pid_t pid = fork();
        if (pid == 0) {
            try {
                const ArchiveLock lock(data_);
                Catalog catalog(data_ / kCatalogFileName);
                SeamIo io;
                io.at_replace = at_replace;
                Probe probe = read_probe_exr(exr(k));
                ProbeProductsMaker maker;
                set_products_in_metadata(probe.metadata,
                                         *maker.compute(probe, sim_probes()[k].calibration, {}).products);
                rewrite_probe_exr(catalog, data_, *catalog.by_id(rows_[k].id), probe, io);
            } catch (...) {
                _exit(3);
            }
            _exit(0);
        }
        int status = 0;
        waitpid(pid, &status, 0);
        return WIFSIGNALED(status) ? -WTERMSIG(status) : WEXITSTATUS(status);
    }

    fs::path dir_ = fresh_dir("cmd");
    fs::path data_ = dir_ / "data";
    fs::path calibration_file_ = dir_ / "calibration.json";
    std::vector<ProbeRow> rows_;
};

TEST_F(BackfillCommand, OldProbesGetTheirProductsInTheHeaderAndTheCatalogWithBitIdenticalPixels) {
    const Result r = backfill();
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json report = json::parse(r.out);
    EXPECT_EQ(report["rewritten"], 2);
    EXPECT_EQ(report["already_had"], 1);
    EXPECT_EQ(report["failed"], 0);
    EXPECT_EQ(report["interrupted_rewrite"], "none");
    {
        Catalog catalog(data_ / kCatalogFileName);
        for (std::size_t k = 0; k < rows_.size(); ++k) {
            const Probe probe = read_probe_exr(exr(k));
            expect_same_pixels(probe, sim_probes()[k].probe);
            const auto in_header = products_from_metadata(probe.metadata);
            const auto record = catalog.products_of(rows_[k].id);
            ASSERT_TRUE(in_header && record && record->products) << k;
            EXPECT_EQ(*in_header, *record->products) << k;
            EXPECT_TRUE(in_header->illuminance.ghi_lx.value) << k;
            EXPECT_EQ(probe.metadata.capture_start, sim_probes()[k].probe.metadata.capture_start);
            // The old files were replaced; the one that had its products was left alone.
            EXPECT_EQ(catalog.by_id(rows_[k].id)->exr_sha256 == rows_[k].exr_sha256, k == 0) << k;
        }
    }
    expect_consistent();

    const Result again = backfill();
    ASSERT_EQ(again.exit_code, 0) << again.err;
    EXPECT_EQ(json::parse(again.out)["rewritten"], 0);
    EXPECT_EQ(json::parse(again.out)["already_had"], 3);
}

TEST_F(BackfillCommand, DryRunSaysWhatItWouldDoAndChangesNothing) {
    const Result r = backfill("--dry-run");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(json::parse(r.out)["rewritten"], 2);
    EXPECT_EQ(json::parse(r.out)["dry_run"], true);
    Catalog catalog(data_ / kCatalogFileName);
    for (std::size_t k = 1; k < rows_.size(); ++k) {
        EXPECT_EQ(sha256_file_hex(exr(k)), rows_[k].exr_sha256);
        EXPECT_FALSE(catalog.products_of(rows_[k].id));
    }
}

TEST_F(BackfillCommand, ForceRewritesEveryProbe) {
    const Result r = backfill("--force");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(json::parse(r.out)["rewritten"], 3);
    EXPECT_EQ(json::parse(r.out)["already_had"], 0);
    expect_consistent();
}

TEST_F(BackfillCommand, RefusesWhileAnotherProcessHoldsTheArchive) {
    Archive daemon_side(archive_options());
    const Result r = backfill();
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.err.find("in use by another process"), std::string::npos) << r.err;
    EXPECT_EQ(sha256_file_hex(exr(1)), rows_[1].exr_sha256);
}

TEST_F(BackfillCommand, CountsFailuresWithTheirReasonsAndDoesTheRest) {
    write_file_atomically(exr(1), std::vector<unsigned char>{'n', 'o', 't'});
    const Result bad_dir = skyprobe("backfill --data-dir " + quote((dir_ / "nowhere").string()), dir_);
    EXPECT_EQ(bad_dir.exit_code, 2);
    EXPECT_NE(bad_dir.err.find("no archive at"), std::string::npos) << bad_dir.err;

    const Result r = backfill();
    EXPECT_EQ(r.exit_code, 1) << r.err;
    const json report = json::parse(r.out);
    EXPECT_EQ(report["rewritten"], 1);
    EXPECT_EQ(report["already_had"], 1);
    ASSERT_EQ(report["failed"], 1);
    EXPECT_EQ(report["failures"][0]["id"], rows_[1].id);
    EXPECT_NE(report["failures"][0]["reason"].get<std::string>().find(rows_[1].exr_path), std::string::npos)
        << report.dump();
    EXPECT_NE(r.err.find(rows_[1].exr_path), std::string::npos);

    // A file that is not the one the catalog vouches for is not rewritten.
    Probe tampered = read_probe_exr(exr(2));
    tampered.metadata.products_json.clear();
    tampered.metadata.software_version = "tampered";
    write_probe_exr(tampered, exr(2));
    const Result r2 = backfill();
    const json report2 = json::parse(r2.out);
    EXPECT_EQ(report2["failed"], 2) << report2.dump();
    EXPECT_NE(report2["failures"][1]["reason"].get<std::string>().find("does not have the catalog's checksum"),
              std::string::npos)
        << report2.dump();
    EXPECT_EQ(read_probe_metadata(exr(2)).software_version, "tampered");
}

TEST_F(BackfillCommand, KilledBeforeTheRenameTheOldFileStaysAndRecoveryForgetsTheNewOne) {
    const int status = rewrite_in_child(1, [](const fs::path&, const fs::path&) { raise(SIGKILL); });
    ASSERT_EQ(status, -SIGKILL);
    ASSERT_TRUE(fs::exists(data_ / kExrRewriteJournalFileName));
    EXPECT_EQ(sha256_file_hex(exr(1)), rows_[1].exr_sha256);
    expect_same_pixels(read_probe_exr(exr(1)), sim_probes()[1].probe);
    {
        Archive archive(archive_options());
        EXPECT_EQ(archive.recovery_report().exr_rewrite, RewriteResolution::rolled_back);
    }
    expect_consistent();
    for (const auto& e : fs::recursive_directory_iterator(data_))
        EXPECT_EQ(e.path().filename().string().find(kTempMarker), std::string::npos) << e.path();
    const Result r = backfill();
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(json::parse(r.out)["rewritten"], 2);
    expect_consistent();
}

TEST_F(BackfillCommand, KilledAfterTheRenameTheNextRunGivesTheCatalogTheNewChecksum) {
    SeamIo real;
    const int status = rewrite_in_child(1, [&real](const fs::path& from, const fs::path& to) {
        real.replace_file(from, to);
        raise(SIGKILL);
    });
    ASSERT_EQ(status, -SIGKILL);
    ASSERT_NE(sha256_file_hex(exr(1)), rows_[1].exr_sha256);  // the new file is in place, the catalog is behind
    const Result r = backfill();
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const json report = json::parse(r.out);
    EXPECT_EQ(report["interrupted_rewrite"], "completed");
    EXPECT_EQ(report["rewritten"], 1);    // the third probe
    EXPECT_EQ(report["already_had"], 2);  // the first, and the second from its new header
    expect_consistent();
    Catalog catalog(data_ / kCatalogFileName);
    const auto record = catalog.products_of(rows_[1].id);
    ASSERT_TRUE(record && record->products);
    EXPECT_EQ(*record->products, *products_from_metadata(read_probe_metadata(exr(1))));
    expect_same_pixels(read_probe_exr(exr(1)), sim_probes()[1].probe);
}

TEST_F(BackfillCommand, ARewriteFirstFinishesTheOneAnEarlierProcessLeft) {
    SeamIo real;
    ASSERT_EQ(rewrite_in_child(1,
                               [&real](const fs::path& from, const fs::path& to) {
                                   real.replace_file(from, to);
                                   raise(SIGKILL);
                               }),
              -SIGKILL);
    const ArchiveLock lock(data_);
    Catalog catalog(data_ / kCatalogFileName);
    Probe probe = read_probe_exr(exr(2));
    ProbeProductsMaker maker;
    set_products_in_metadata(probe.metadata, *maker.compute(probe, sim_probes()[2].calibration, {}).products);
    const ProbeRow rewritten = rewrite_probe_exr(catalog, data_, rows_[2], probe, real);
    EXPECT_EQ(rewritten.exr_sha256, sha256_file_hex(exr(2)));
    EXPECT_EQ(catalog.by_id(rows_[2].id)->exr_sha256, rewritten.exr_sha256);
    // The interrupted rewrite of the other probe was finished, not overwritten by the new journal.
    EXPECT_EQ(catalog.by_id(rows_[1].id)->exr_sha256, sha256_file_hex(exr(1)));
    EXPECT_NE(catalog.by_id(rows_[1].id)->exr_sha256, rows_[1].exr_sha256);
    EXPECT_FALSE(fs::exists(data_ / kExrRewriteJournalFileName));
}

TEST_F(BackfillCommand, AFailedRenameOrAWrongReadBackLeavesTheOldFileAndTheCatalogAsTheyWere) {
    const ArchiveLock lock(data_);
    Catalog catalog(data_ / kCatalogFileName);
    Probe probe = read_probe_exr(exr(1));
    ProbeProductsMaker maker;
    set_products_in_metadata(probe.metadata, *maker.compute(probe, sim_probes()[1].calibration, {}).products);
    SeamIo io;
    io.at_replace = [](const fs::path& from, const fs::path&) {
        throw std::system_error(EIO, std::generic_category(), "renaming " + from.string());
    };
    try {
        rewrite_probe_exr(catalog, data_, rows_[1], probe, io);
        ADD_FAILURE() << "a failed rename must throw";
    } catch (const StorageError& e) {
        EXPECT_NE(std::string(e.what()).find("rolled_back"), std::string::npos) << e.what();
    }
    SeamIo corrupting;
    corrupting.corrupt_written_pixels = true;
    try {
        rewrite_probe_exr(catalog, data_, rows_[1], probe, corrupting);
        ADD_FAILURE() << "a wrong read-back must throw";
    } catch (const StorageError& e) {
        EXPECT_NE(std::string(e.what()).find("RGB pixels differ"), std::string::npos) << e.what();
    }
    EXPECT_EQ(sha256_file_hex(exr(1)), rows_[1].exr_sha256);
    EXPECT_EQ(catalog.by_id(rows_[1].id)->exr_sha256, rows_[1].exr_sha256);
    EXPECT_FALSE(fs::exists(data_ / kExrRewriteJournalFileName));
    for (const auto& e : fs::recursive_directory_iterator(data_))
        EXPECT_EQ(e.path().filename().string().find(kTempMarker), std::string::npos) << e.path();
}

}  // namespace
}  // namespace skyprobe
