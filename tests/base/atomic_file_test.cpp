// The one crash-safe writer every file in the archive goes through.
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include "skyprobe/base/atomic_file.hpp"

namespace skyprobe {
namespace {

namespace fs = std::filesystem;

class AtomicFile : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               ("skyprobe-atomic-" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    static std::string read(const fs::path& p) {
        std::ifstream in(p, std::ios::binary);
        return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    }
    std::vector<std::string> entries() const {
        std::vector<std::string> names;
        for (const auto& e : fs::directory_iterator(dir_)) names.push_back(e.path().filename().string());
        return names;
    }
    static std::span<const unsigned char> bytes(const std::string& s) {
        return {reinterpret_cast<const unsigned char*>(s.data()), s.size()};
    }

    fs::path dir_;
};

TEST_F(AtomicFile, WritesAndReplacesLeavingOnlyTheTarget) {
    const fs::path target = dir_ / "probe.json";
    write_file_atomically(target, bytes("first"));
    write_file_atomically(target, bytes("second, longer"));
    EXPECT_EQ(read(target), "second, longer");
    EXPECT_EQ(entries(), std::vector<std::string>{"probe.json"});
    struct stat st {};
    ASSERT_EQ(::stat(target.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0777, 0644U);
}

// The mode is the process umask's (systemd's UMask=), for both writers: nothing widens it.
TEST_F(AtomicFile, FilesTakeTheProcessUmask) {
    const mode_t previous = ::umask(027);
    write_file_atomically(dir_ / "preview.jpg", bytes("jpeg"));
    replace_file_atomically(dir_ / "probe.exr", [](const fs::path& temporary) {
        std::ofstream(temporary, std::ios::binary) << "exr";
    });
    ::umask(previous);
    for (const char* name : {"preview.jpg", "probe.exr"}) {
        struct stat st {};
        ASSERT_EQ(::stat((dir_ / name).c_str(), &st), 0);
        EXPECT_EQ(st.st_mode & 0777, 0640U) << name;
    }
}

TEST_F(AtomicFile, MissingDirectoryIsASystemErrorNamingThePath) {
    const fs::path target = dir_ / "no-such-day" / "probe.exr";
    try {
        write_file_atomically(target, bytes("x"));
        FAIL() << "expected std::system_error";
    } catch (const std::system_error& e) {
        EXPECT_EQ(e.code().value(), ENOENT);
        EXPECT_NE(std::string(e.what()).find(target.string()), std::string::npos) << e.what();
    }
}

TEST_F(AtomicFile, ReplaceKeepsTheExtensionAndMarksTheTemporaryName) {
    const fs::path target = dir_ / "truth.exr";
    fs::path seen;
    replace_file_atomically(target, [&](const fs::path& temporary) {
        seen = temporary;
        std::ofstream(temporary, std::ios::binary) << "pixels";
    });
    EXPECT_EQ(seen.parent_path(), dir_);
    EXPECT_EQ(seen.extension(), ".exr");
    EXPECT_NE(seen.filename().string().find(kTempMarker), std::string::npos);
    EXPECT_EQ(read(target), "pixels");
    EXPECT_EQ(entries(), std::vector<std::string>{"truth.exr"});
}

TEST_F(AtomicFile, AWriterThatFailsLeavesTheOldFileAndNoTemporary) {
    const fs::path target = dir_ / "probe.exr";
    write_file_atomically(target, bytes("old"));
    EXPECT_THROW(replace_file_atomically(target,
                                         [](const fs::path& temporary) {
                                             std::ofstream(temporary, std::ios::binary) << "half";
                                             throw std::runtime_error("encoder failed");
                                         }),
                 std::runtime_error);
    EXPECT_EQ(read(target), "old");
    EXPECT_EQ(entries(), std::vector<std::string>{"probe.exr"});
}

TEST_F(AtomicFile, AWriterThatReplacesTheInodeIsStillSyncedAndRenamed) {
    const fs::path target = dir_ / "preview.jpg";
    replace_file_atomically(target, [](const fs::path& temporary) {
        fs::remove(temporary);
        std::ofstream(temporary, std::ios::binary) << "jpeg";
    });
    EXPECT_EQ(read(target), "jpeg");
}

TEST_F(AtomicFile, NotAFileNameIsRefused) {
    EXPECT_THROW(write_file_atomically(dir_ / "", bytes("x")), std::system_error);
}

}  // namespace
}  // namespace skyprobe
