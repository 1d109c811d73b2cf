#include "skyprobe/base/options.hpp"

#include <charconv>
#include <cmath>
#include <iostream>

namespace skyprobe::cli {

Options::Options(const std::vector<std::string>& args, std::set<std::string> valued, std::set<std::string> flags) {
    for (std::size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (a.rfind("--", 0) != 0 || a == "--") {
            positional_.push_back(a);
            continue;
        }
        std::string key = a;
        std::optional<std::string> inline_value;
        if (auto eq = a.find('='); eq != std::string::npos) {
            key = a.substr(0, eq);
            inline_value = a.substr(eq + 1);
        }
        if (valued.count(key)) {
            if (inline_value) {
                values_[key] = *inline_value;
            } else if (i + 1 < args.size()) {
                values_[key] = args[++i];
            } else {
                throw UsageError("option " + key + " needs a value");
            }
        } else if (flags.count(key) && !inline_value) {
            flags_set_.insert(key);
        } else {
            throw UsageError("unknown option " + key);
        }
    }
}

bool Options::has(const std::string& key) const { return values_.count(key) || flags_set_.count(key); }

std::optional<std::string> Options::get(const std::string& key) const {
    auto it = values_.find(key);
    if (it == values_.end()) return std::nullopt;
    return it->second;
}

std::string Options::require(const std::string& key) const {
    auto v = get(key);
    if (!v) throw UsageError("missing required option " + key);
    return *v;
}

std::string Options::get_or(const std::string& key, const std::string& fallback) const {
    return get(key).value_or(fallback);
}

double parse_number(const std::string& text, const std::string& what) {
    double v = 0.0;
    const char* begin = text.data();
    const char* end = begin + text.size();
    auto [ptr, ec] = std::from_chars(begin, end, v);
    if (ec != std::errc() || ptr != end || !std::isfinite(v)) {
        throw UsageError(what + ": '" + text + "' is not a finite number");
    }
    return v;
}

double Options::number(const std::string& key, double fallback) const {
    auto v = get(key);
    return v ? parse_number(*v, key) : fallback;
}

double Options::require_number(const std::string& key) const { return parse_number(require(key), key); }

long long Options::integer(const std::string& key, long long fallback) const {
    auto v = get(key);
    if (!v) return fallback;
    long long out = 0;
    auto [ptr, ec] = std::from_chars(v->data(), v->data() + v->size(), out);
    if (ec != std::errc() || ptr != v->data() + v->size()) {
        throw UsageError(key + ": '" + *v + "' is not a whole number");
    }
    return out;
}

std::optional<Options> parse_command_line(const std::vector<std::string>& args, std::set<std::string> valued,
                                          std::set<std::string> flags, const std::string& usage,
                                          PositionalArguments positional) {
    flags.insert("--help");
    Options o(args, std::move(valued), std::move(flags));
    if (o.flag("--help")) {
        std::cout << usage;
        return std::nullopt;
    }
    if (positional == PositionalArguments::refused && !o.positional().empty())
        throw UsageError("unexpected argument '" + o.positional().front() + "'");
    return o;
}

}  // namespace skyprobe::cli
