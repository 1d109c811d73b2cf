// The data directory refuses to follow symlinks that leave it: a probe is never written, read or
// deleted through a day directory that is a link out of the archive; links that stay inside it
// keep working.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "skyprobe/storage/archive.hpp"
#include "storage/probe_fixture.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;
using test::make_probe;
using test::SimulatedDisk;
using test::TempDir;
using test::utc;

ArchiveOptions options_in(const fs::path& data_dir) {
    ArchiveOptions o;
    o.data_dir = data_dir;
    o.min_free_bytes = 0;
    o.free_space = std::make_shared<SimulatedDisk>();
    return o;
}

bool empty_dir(const fs::path& dir) { return fs::is_empty(dir); }

TEST(ArchiveSymlinks, ResolvesBeneathFollowsLinksAndNonExistentTails) {
    TempDir dir;
    const fs::path root = dir.path() / "data";
    fs::create_directories(root / "probes" / "kept");
    fs::create_directories(dir.path() / "outside");
    fs::create_symlink(dir.path() / "outside", root / "probes" / "out");
    fs::create_symlink(root / "probes" / "kept", root / "probes" / "in");
    fs::create_symlink(dir.path() / "nowhere", root / "probes" / "dangling");
    EXPECT_TRUE(resolves_beneath(root, root / "probes" / "kept" / "x.exr"));
    EXPECT_TRUE(resolves_beneath(root, root / "probes" / "new" / "day" / "x.exr"));
    EXPECT_TRUE(resolves_beneath(root, root / "probes" / "in" / "2026" / "x.exr"));
    EXPECT_FALSE(resolves_beneath(root, root / "probes" / "out" / "x.exr"));
    EXPECT_FALSE(resolves_beneath(root, root / "probes" / "out" / "new" / "x.exr"));
    EXPECT_FALSE(resolves_beneath(root, root / "probes" / "dangling" / "x.exr"));
    EXPECT_FALSE(resolves_beneath(root, root / ".." / "outside" / "x.exr"));
}

TEST(ArchiveSymlinks, RefusesToStoreAProbeThroughALinkOutOfTheDataDirectory) {
    TempDir dir;
    const fs::path root = dir.path() / "data";
    const fs::path outside = dir.path() / "outside";
    fs::create_directories(root / "probes");
    fs::create_directories(outside);
    fs::create_symlink(outside, root / "probes" / "2026");  // the year directory leads out
    Archive archive(options_in(root));
    try {
        archive.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
        FAIL() << "stored a probe through a symlink out of the data directory";
    } catch (const StorageError& e) {
        EXPECT_NE(std::string(e.what()).find("outside the data directory"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(empty_dir(outside));  // nothing created or written out there
    EXPECT_EQ(archive.catalog().totals().probes, 0);
    // A probe of another year, whose path stays inside, is stored as usual.
    const ProbeRow row = archive.store_probe(make_probe(utc("2027-01-02T10:15:00Z")));
    EXPECT_TRUE(fs::is_regular_file(root / row.exr_path));
}

TEST(ArchiveSymlinks, StoresThroughALinkThatStaysInside) {
    TempDir dir;
    const fs::path root = dir.path() / "data";
    fs::create_directories(root / "probes" / "year-2026");
    fs::create_symlink(root / "probes" / "year-2026", root / "probes" / "2026");
    Archive archive(options_in(root));
    const ProbeRow row = archive.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
    EXPECT_TRUE(fs::is_regular_file(root / "probes" / "year-2026" / fs::path(row.exr_path).lexically_relative("probes/2026")));
    EXPECT_TRUE(archive.verify_checksum(row));
}

TEST(ArchiveSymlinks, RefusesToReadOrDeleteThroughALinkOutOfTheDataDirectory) {
    TempDir dir;
    const fs::path root = dir.path() / "data";
    ProbeRow row;
    {
        Archive archive(options_in(root));
        row = archive.store_probe(make_probe(utc("2026-12-13T10:15:00Z")));
    }
    // Someone moves the year out and links it back: the files now live outside the archive.
    const fs::path outside = dir.path() / "outside-2026";
    fs::rename(root / "probes" / "2026", outside);
    fs::create_symlink(outside, root / "probes" / "2026");
    ArchiveOptions options = options_in(root);
    options.max_age_days = 1;
    Archive archive(options);
    EXPECT_THROW((void)archive.absolute_path(row.exr_path), StorageError);
    EXPECT_FALSE(archive.verify_checksum(row));
    archive.enforce_retention(utc("2027-06-01T00:00:00Z"));
    const fs::path moved_exr = outside / fs::path(row.exr_path).lexically_relative("probes/2026");
    EXPECT_TRUE(fs::is_regular_file(moved_exr)) << "retention deleted a file outside the data directory";
}

}  // namespace
}  // namespace skyprobe
