#include "http_support.hpp"

#include "skyprobe/base/time_zone.hpp"
#include "skyprobe/daemon/service.hpp"

#include <algorithm>
#include <charconv>

namespace skyprobe::daemon {

using nlohmann::json;

void send_json(httplib::Response& res, int status, const json& body) {
    res.status = status;
    res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}

void send_error(httplib::Response& res, const ApiError& e) {
    send_json(res, e.status, json{{"error", {{"code", e.code}, {"message", e.message}}}});
}

std::int64_t parse_id(const std::string& text) {
    if (text.empty() || text.size() > 18 ||
        !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
        throw ApiError{400, "bad_id", "probe id '" + text.substr(0, 40) + "' is not a positive integer"};
    }
    std::int64_t id = 0;
    std::from_chars(text.data(), text.data() + text.size(), id);
    if (id <= 0) throw ApiError{400, "bad_id", "probe id must be positive"};
    return id;
}

void check_params(const httplib::Request& req, const std::set<std::string>& allowed) {
    for (const auto& [key, value] : req.params) {
        if (!allowed.count(key)) {
            std::string list;
            for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
            throw ApiError{400, "unknown_parameter",
                           "unknown query parameter '" + key.substr(0, 40) +
                               "' (allowed: " + (list.empty() ? "none" : list) + ")"};
        }
        if (value.size() > kMaxParamBytes) {
            throw ApiError{400, "parameter_too_long",
                           "query parameter '" + key + "' is longer than " + std::to_string(kMaxParamBytes) + " bytes"};
        }
        if (req.get_param_value_count(key) > 1) {
            throw ApiError{400, "repeated_parameter", "query parameter '" + key + "' given more than once"};
        }
    }
}

std::chrono::year_month_day parse_date_param(const std::string& text) {
    try {
        return parse_date(text);
    } catch (const std::invalid_argument& e) {
        throw ApiError{400, "bad_date", std::string("date: ") + e.what()};
    }
}

ProbeRow archived_row(Service& svc, const std::string& id_text) {
    const std::int64_t id = parse_id(id_text);
    auto row = svc.catalog().by_id(id);
    if (!row) throw ApiError{404, "unknown_probe", "no probe with id " + std::to_string(id)};
    if (row->status == ProbeStatus::missing)
        throw ApiError{410, "file_missing", "probe " + std::to_string(id) + "'s file is missing from the archive"};
    return *row;
}

}  // namespace skyprobe::daemon
