// A small, strict option parser shared by the subcommands: `--key value` and `--flag`; any
// option not declared is an error naming it, so a typo never silently falls back to a default.
#pragma once

#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace skyprobe::cli {

class UsageError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class Options {
public:
    // `valued` take one value; `flags` take none. Positional arguments are collected in order.
    Options(const std::vector<std::string>& args, std::set<std::string> valued, std::set<std::string> flags);

    bool has(const std::string& key) const;
    bool flag(const std::string& key) const { return has(key); }
    std::optional<std::string> get(const std::string& key) const;
    std::string require(const std::string& key) const;
    std::string get_or(const std::string& key, const std::string& fallback) const;
    // Parses a number; errors name the option and the bad text.
    double number(const std::string& key, double fallback) const;
    double require_number(const std::string& key) const;
    long long integer(const std::string& key, long long fallback) const;
    const std::vector<std::string>& positional() const { return positional_; }

private:
    std::map<std::string, std::string> values_;
    std::set<std::string> flags_set_;
    std::vector<std::string> positional_;
};

double parse_number(const std::string& text, const std::string& what);  // throws UsageError

enum class PositionalArguments { refused, allowed };

// A subcommand's prologue: parses `args` with `--help` added to `flags`. With --help, prints
// `usage` to stdout and returns nothing (the command exits 0); otherwise refuses positional
// arguments unless they are allowed (UsageError naming the first one) and returns the options.
std::optional<Options> parse_command_line(const std::vector<std::string>& args, std::set<std::string> valued,
                                          std::set<std::string> flags, const std::string& usage,
                                          PositionalArguments positional = PositionalArguments::refused);

}  // namespace skyprobe::cli
