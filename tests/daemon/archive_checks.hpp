// The archive's consistency after a crash, as the tests that kill the daemon check it.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>

#include "skyprobe/base/atomic_file.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe::daemon::testing_support {

// Opens the archive as a restart would (recovery included) and checks: SQLite is happy, every
// row's file exists and matches its checksum, every EXR on disk has a row, no temporary file
// is left. `probes` receives the number of rows.
inline void expect_consistent_archive(const std::filesystem::path& data_dir, std::int64_t* probes = nullptr) {
    namespace fs = std::filesystem;
    ArchiveOptions options;
    options.data_dir = data_dir;
    options.min_free_bytes = 1;
    Archive archive(options);
    EXPECT_EQ(archive.recovery_report().quick_check, "ok");
    EXPECT_FALSE(archive.recovery_report().catalog_was_corrupt);
    EXPECT_EQ(archive.catalog().quick_check(), "ok");
    const auto rows = archive.catalog().all_probes();
    for (const auto& row : rows) {
        if (row.status != ProbeStatus::ok) continue;
        EXPECT_TRUE(fs::exists(archive.absolute_path(row.exr_path))) << row.exr_path;
        EXPECT_TRUE(archive.verify_checksum(row)) << row.exr_path;
    }
    for (const auto& entry : fs::recursive_directory_iterator(data_dir)) {
        const std::string name = entry.path().filename().string();
        EXPECT_EQ(name.find(kTempMarker), std::string::npos) << entry.path();
        if (entry.is_regular_file() && entry.path().extension() == ".exr") {
            EXPECT_TRUE(archive.catalog().by_exr_path(entry.path().lexically_relative(data_dir).generic_string()))
                << "no row for " << entry.path();
        }
    }
    if (probes) *probes = static_cast<std::int64_t>(rows.size());
}

}  // namespace skyprobe::daemon::testing_support
