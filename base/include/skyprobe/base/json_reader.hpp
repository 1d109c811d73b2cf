// The one strict reader of JSON documents the project reads from files (the daemon's config, a
// camera's calibration): syntax errors and numbers beyond a double with their line and column,
// a key given twice, a value of the wrong type or range, a missing key and a key nobody reads
// are each a problem naming the key's path ("schedule.interval_s", "vignetting[1].f_number").
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace skyprobe {

struct JsonProblem {
    std::string key_path;  // e.g. "schedule.interval_s"; "" for the document itself
    std::string message;   // what is wrong and what is allowed
};

// A document that is not JSON: what() is "invalid JSON at line L, column C: CAUSE" (or names a
// number too large for a double and where it is).
class JsonSyntaxError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

// Parses `text`; throws JsonSyntaxError.
nlohmann::json parse_json_text(const std::string& text);
// JSON allows a key twice in one object and nlohmann keeps the last silently; each repeat is a
// problem ("appears more than once") at its key path. Syntax errors are left to parse_json_text.
std::vector<JsonProblem> find_duplicate_keys(const std::string& text);
// A byte offset of `text` (nlohmann's, one past the character) as "line L, column C".
std::string line_column(const std::string& text, std::size_t byte_position);

// "a string", "an integer", ... for messages.
const char* json_type_name(const nlohmann::json& v);

// Reads one JSON object strictly: every key read is remembered, and finish() reports the rest as
// unknown, listing the keys allowed there. A value of the wrong type is a problem and leaves the
// output as it was; an absent key leaves it too, unless require() made it a problem.
class JsonObjectReader {
public:
    // `object` null: nothing to read (an absent block); not an object: a problem at `path`.
    JsonObjectReader(const nlohmann::json* object, std::string path, std::vector<JsonProblem>& problems);

    JsonObjectReader child(const std::string& key);
    void number(const std::string& key, double& out);
    template <typename Int>
    void integer(const std::string& key, Int& out);
    void boolean(const std::string& key, bool& out);
    void string(const std::string& key, std::string& out);
    // null clears `out`, an absent key leaves it as it is.
    template <typename Int>
    void optional_integer(const std::string& key, std::optional<Int>& out);
    void optional_number(const std::string& key, std::optional<double>& out);
    void optional_string(const std::string& key, std::optional<std::string>& out);
    // An array of numbers, each element's problem at "key[i]".
    void numbers(const std::string& key, std::vector<double>& out);
    // Exactly N numbers.
    template <std::size_t N>
    void fixed_numbers(const std::string& key, std::array<double, N>& out);
    // The elements of an array (each read by the caller, at "key[i]"); empty when it is absent or
    // not an array (a problem naming `what` it should hold).
    std::vector<const nlohmann::json*> array(const std::string& key, const std::string& what);

    // Marks `key` as allowed and tells whether it is present with a null value.
    bool is_null(const std::string& key);
    bool present(const std::string& key) const;
    void require(const std::string& key);
    void require(std::initializer_list<const char*> keys);
    void finish();

    std::string key_path(const std::string& key) const;
    void problem(const std::string& path, const std::string& message);
    std::vector<JsonProblem>& problems() { return problems_; }

private:
    const nlohmann::json* find(const std::string& key) const;
    const nlohmann::json* take(const std::string& key);
    void wrong_type(const std::string& key, const nlohmann::json& v, const char* expected);
    template <typename T, typename Read>
    void optional_value(const std::string& key, std::optional<T>& out, Read read);

    const nlohmann::json* object_;
    std::string path_;
    std::vector<JsonProblem>& problems_;
    std::vector<std::string> allowed_;
};

template <typename Int>
void JsonObjectReader::integer(const std::string& key, Int& out) {
    const nlohmann::json* v = take(key);
    if (v == nullptr) return;
    if (!v->is_number_integer() && !v->is_number_unsigned()) return wrong_type(key, *v, "an integer");
    if (v->is_number_unsigned()) {
        const auto u = v->get<std::uint64_t>();
        if (u > static_cast<std::uint64_t>(std::numeric_limits<Int>::max()))
            return problem(key_path(key), "must be at most " + std::to_string(std::numeric_limits<Int>::max()));
        out = static_cast<Int>(u);
        return;
    }
    const auto s = v->get<std::int64_t>();
    if (s < static_cast<std::int64_t>(std::numeric_limits<Int>::min()) ||
        (s > 0 && static_cast<std::uint64_t>(s) > static_cast<std::uint64_t>(std::numeric_limits<Int>::max())))
        return problem(key_path(key), "must be between " + std::to_string(std::numeric_limits<Int>::min()) + " and " +
                                          std::to_string(std::numeric_limits<Int>::max()));
    out = static_cast<Int>(s);
}

// null clears `out`, an absent key leaves it as it is, any other value is read by `read` and
// kept only when reading it raised no problem.
template <typename T, typename Read>
void JsonObjectReader::optional_value(const std::string& key, std::optional<T>& out, Read read) {
    if (is_null(key)) {
        out.reset();
        return;
    }
    if (find(key) == nullptr) {
        allowed_.push_back(key);
        return;
    }
    T value{};
    const auto before = problems_.size();
    read(value);
    if (problems_.size() == before) out = value;
}

template <typename Int>
void JsonObjectReader::optional_integer(const std::string& key, std::optional<Int>& out) {
    optional_value(key, out, [&](Int& value) { integer(key, value); });
}

template <std::size_t N>
void JsonObjectReader::fixed_numbers(const std::string& key, std::array<double, N>& out) {
    if (find(key) == nullptr) {
        allowed_.push_back(key);
        return;
    }
    std::vector<double> values;
    const auto before = problems_.size();
    numbers(key, values);
    if (problems_.size() != before) return;
    if (values.size() != N) {
        return problem(key_path(key),
                       "must be " + std::to_string(N) + " numbers, not " + std::to_string(values.size()));
    }
    std::copy(values.begin(), values.end(), out.begin());
}

}  // namespace skyprobe
