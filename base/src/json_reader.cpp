#include "skyprobe/base/json_reader.hpp"

#include <algorithm>
#include <set>

namespace skyprobe {

using nlohmann::json;

namespace {

std::string join(const std::vector<std::string>& items) {
    std::string out;
    for (const auto& item : items) {
        if (!out.empty()) out += ", ";
        out += item;
    }
    return out;
}

}  // namespace

std::string line_column(const std::string& text, std::size_t byte_position) {
    std::size_t line = 1;
    std::size_t column = 1;
    const std::size_t end = std::min(byte_position > 0 ? byte_position - 1 : 0, text.size());
    for (std::size_t i = 0; i < end; ++i) {
        if (text[i] == '\n') {
            ++line;
            column = 1;
        } else {
            ++column;
        }
    }
    return "line " + std::to_string(line) + ", column " + std::to_string(column);
}

json parse_json_text(const std::string& text) {
    try {
        return json::parse(text);
    } catch (const json::parse_error& e) {
        std::string what = e.what();
        // "[json.exception.parse_error.101] parse error at line 3, column 5: syntax error ..." -> keep the cause.
        const auto colon = what.find(": ");
        const std::string cause = colon == std::string::npos ? what : what.substr(colon + 2);
        throw JsonSyntaxError("invalid JSON at " + line_column(text, e.byte) + ": " + cause);
    } catch (const json::out_of_range& e) {
        // "number overflow parsing '1e400'": a number beyond a double; say where it is.
        const std::string what = e.what();
        const auto open = what.find('\'');
        const auto close = what.rfind('\'');
        const std::string number =
            open != std::string::npos && close > open ? what.substr(open + 1, close - open - 1) : "";
        const auto at = number.empty() ? std::string::npos : text.find(number);
        throw JsonSyntaxError("number " + (number.empty() ? std::string("") : number + " ") +
                              (at == std::string::npos ? "" : "at " + line_column(text, at + 1) + " ") +
                              "is too large for a double");
    }
}

std::vector<JsonProblem> find_duplicate_keys(const std::string& text) {
    std::vector<JsonProblem> problems;
    struct Level {
        std::set<std::string> keys;
        std::string path;
        std::string pending_key;
        bool is_object;
    };
    std::vector<Level> stack;
    std::string last_key;
    auto child_path = [&](const std::string& key) {
        if (stack.empty() || stack.back().path.empty()) return key;
        return stack.back().path + "." + key;
    };
    json::parser_callback_t cb = [&](int, json::parse_event_t event, json& parsed) {
        switch (event) {
            case json::parse_event_t::object_start:
            case json::parse_event_t::array_start: {
                std::string path = stack.empty()            ? std::string()
                                   : stack.back().is_object ? child_path(last_key)
                                                            : stack.back().path + "[]";
                stack.push_back({{}, path, {}, event == json::parse_event_t::object_start});
                break;
            }
            case json::parse_event_t::object_end:
            case json::parse_event_t::array_end:
                if (!stack.empty()) stack.pop_back();
                break;
            case json::parse_event_t::key:
                last_key = parsed.get<std::string>();
                if (!stack.empty() && !stack.back().keys.insert(last_key).second)
                    problems.push_back({child_path(last_key), "appears more than once"});
                break;
            case json::parse_event_t::value:
                break;
        }
        return true;
    };
    try {
        const json discarded = json::parse(text, cb);
        (void)discarded;
    } catch (const json::exception&) {
        // Syntax errors are parse_json_text's to report.
    }
    return problems;
}

const char* json_type_name(const json& v) {
    if (v.is_null()) return "null";
    if (v.is_boolean()) return "a boolean";
    if (v.is_number_integer() || v.is_number_unsigned()) return "an integer";
    if (v.is_number_float()) return "a number";
    if (v.is_string()) return "a string";
    if (v.is_array()) return "an array";
    return "an object";
}

JsonObjectReader::JsonObjectReader(const json* object, std::string path, std::vector<JsonProblem>& problems)
    : object_(object), path_(std::move(path)), problems_(problems) {
    if (object_ != nullptr && !object_->is_object()) {
        problem(path_, std::string("must be an object, not ") + json_type_name(*object_));
        object_ = nullptr;
    }
}

JsonObjectReader JsonObjectReader::child(const std::string& key) {
    allowed_.push_back(key);
    return JsonObjectReader(find(key), key_path(key), problems_);
}

void JsonObjectReader::number(const std::string& key, double& out) {
    const json* v = take(key);
    if (v == nullptr) return;
    if (!v->is_number()) return wrong_type(key, *v, "a number");
    out = v->get<double>();
}

void JsonObjectReader::optional_number(const std::string& key, std::optional<double>& out) {
    optional_value(key, out, [&](double& value) { number(key, value); });
}

void JsonObjectReader::boolean(const std::string& key, bool& out) {
    const json* v = take(key);
    if (v == nullptr) return;
    if (!v->is_boolean()) return wrong_type(key, *v, "true or false");
    out = v->get<bool>();
}

void JsonObjectReader::string(const std::string& key, std::string& out) {
    const json* v = take(key);
    if (v == nullptr) return;
    if (!v->is_string()) return wrong_type(key, *v, "a string");
    out = v->get<std::string>();
}

void JsonObjectReader::optional_string(const std::string& key, std::optional<std::string>& out) {
    optional_value(key, out, [&](std::string& value) { string(key, value); });
}

void JsonObjectReader::numbers(const std::string& key, std::vector<double>& out) {
    const json* v = take(key);
    if (v == nullptr) return;
    if (!v->is_array()) return wrong_type(key, *v, "an array of numbers");
    std::vector<double> values;
    const auto before = problems_.size();
    for (std::size_t i = 0; i < v->size(); ++i) {
        const json& element = (*v)[i];
        if (!element.is_number()) {
            problem(key_path(key) + "[" + std::to_string(i) + "]",
                    std::string("must be a number, not ") + json_type_name(element));
            continue;
        }
        values.push_back(element.get<double>());
    }
    if (problems_.size() == before) out = std::move(values);
}

std::vector<const json*> JsonObjectReader::array(const std::string& key, const std::string& what) {
    const json* v = take(key);
    std::vector<const json*> out;
    if (v == nullptr) return out;
    if (!v->is_array()) {
        problem(key_path(key), "must be an array of " + what + ", not " + json_type_name(*v));
        return out;
    }
    for (const json& element : *v) out.push_back(&element);
    return out;
}

bool JsonObjectReader::is_null(const std::string& key) {
    const json* v = find(key);
    if (v == nullptr || !v->is_null()) return false;
    allowed_.push_back(key);
    return true;
}

bool JsonObjectReader::present(const std::string& key) const { return find(key) != nullptr; }

void JsonObjectReader::require(const std::string& key) {
    if (object_ != nullptr && find(key) == nullptr) problem(key_path(key), "is required");
}

void JsonObjectReader::require(std::initializer_list<const char*> keys) {
    for (const char* key : keys) require(key);
}

void JsonObjectReader::finish() {
    if (object_ == nullptr) return;
    for (const auto& [key, value] : object_->items()) {
        if (std::find(allowed_.begin(), allowed_.end(), key) == allowed_.end()) {
            std::vector<std::string> sorted = allowed_;
            std::sort(sorted.begin(), sorted.end());
            sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
            problem(key_path(key), "unknown key (allowed here: " + join(sorted) + ")");
        }
    }
}

std::string JsonObjectReader::key_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

void JsonObjectReader::problem(const std::string& path, const std::string& message) {
    problems_.push_back({path, message});
}

const json* JsonObjectReader::find(const std::string& key) const {
    if (object_ == nullptr) return nullptr;
    auto it = object_->find(key);
    return it == object_->end() ? nullptr : &*it;
}

const json* JsonObjectReader::take(const std::string& key) {
    allowed_.push_back(key);
    return find(key);
}

void JsonObjectReader::wrong_type(const std::string& key, const json& v, const char* expected) {
    problem(key_path(key), std::string("must be ") + expected + ", not " + json_type_name(v));
}

}  // namespace skyprobe
