// The catalog's SQLite helpers: a prepared statement that throws the catalog's errors (naming the
// file) and a transaction rolled back unless committed. Internal to skyprobe_storage.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "skyprobe/storage/catalog.hpp"

namespace skyprobe::catalog_sql {

inline std::int64_t to_ns(UtcTime t) { return t.time_since_epoch().count(); }
inline UtcTime from_ns(std::int64_t ns) { return UtcTime(Duration(ns)); }

class Statement {
public:
    Statement(sqlite3* db, const char* sql, const std::filesystem::path& path) : db_(db), path_(path) {
        if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) fail("preparing a statement");
    }
    ~Statement() { sqlite3_finalize(stmt_); }
    Statement(const Statement&) = delete;
    Statement& operator=(const Statement&) = delete;

    Statement& bind(int i, std::int64_t v) {
        check(sqlite3_bind_int64(stmt_, i, v));
        return *this;
    }
    Statement& bind(int i, double v) {
        check(sqlite3_bind_double(stmt_, i, v));
        return *this;
    }
    Statement& bind(int i, const std::string& v) {
        check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
        return *this;
    }
    Statement& bind_null(int i) {
        check(sqlite3_bind_null(stmt_, i));
        return *this;
    }
    template <typename T>
    Statement& bind_optional(int i, const std::optional<T>& v) {
        return v ? bind(i, *v) : bind_null(i);
    }

    // True while there is a row.
    bool step() {
        const int rc = sqlite3_step(stmt_);
        if (rc == SQLITE_ROW) return true;
        if (rc == SQLITE_DONE) return false;
        fail("running a statement");
    }
    void run() {
        while (step()) {
        }
    }

    std::int64_t int64(int col) const { return sqlite3_column_int64(stmt_, col); }
    double real(int col) const { return sqlite3_column_double(stmt_, col); }
    bool is_null(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
    std::string text(int col) const {
        const auto* p = sqlite3_column_text(stmt_, col);
        return p ? std::string(reinterpret_cast<const char*>(p),
                               static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)))
                 : std::string();
    }

private:
    void check(int rc) {
        if (rc != SQLITE_OK) fail("binding a parameter");
    }
    [[noreturn]] void fail(const char* what) {
        const int code = sqlite3_extended_errcode(db_);
        const std::string message = "catalog " + path_.string() + ": " + what + ": " + sqlite3_errmsg(db_);
        const int primary = code & 0xff;
        if (primary == SQLITE_FULL) throw StorageFullError(message);
        if (primary == SQLITE_CORRUPT || primary == SQLITE_NOTADB) throw CatalogCorruptError(message);
        throw StorageError(message);
    }
    sqlite3* db_;
    sqlite3_stmt* stmt_ = nullptr;
    const std::filesystem::path& path_;
};

// BEGIN IMMEDIATE ... COMMIT, rolled back when an exception leaves the scope.
class Transaction {
public:
    Transaction(sqlite3* db, const std::filesystem::path& path) : db_(db), path_(path) {
        Statement(db_, "BEGIN IMMEDIATE", path_).run();
    }
    ~Transaction() {
        if (!committed_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    void commit() {
        Statement(db_, "COMMIT", path_).run();
        committed_ = true;
    }

private:
    sqlite3* db_;
    const std::filesystem::path& path_;
    bool committed_ = false;
};

}  // namespace skyprobe::catalog_sql
