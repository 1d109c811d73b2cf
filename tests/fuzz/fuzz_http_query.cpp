// A request's query string as the API reads it: split into parameters by cpp-httplib, checked
// against the route's allowed keys, then each value through the parser its key names (probe id,
// local date, ISO-8601 time, pagination cursor against a real catalog). Every value is
// accepted or refused with the API's 400 error, whose JSON body always serialises.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>

#include <httplib.h>

#include "http_support.hpp"
#include "skyprobe/base/clock.hpp"
#include "skyprobe/base/percent_encoding.hpp"
#include "skyprobe/storage/catalog.hpp"

namespace {

using namespace skyprobe;

// An empty catalog of this process's own, for the cursor and the time window.
const Catalog& catalog() {
    static const Catalog instance(std::filesystem::temp_directory_path() /
                                  ("skyprobe-fuzz-query-" + std::to_string(::getpid()) + ".sqlite"));
    return instance;
}

void parse_value(const std::string& key, const std::string& value) {
    if (key == "id") {
        if (daemon::parse_id(value) <= 0) std::abort();
    } else if (key == "date") {
        if (!daemon::parse_date_param(value).ok()) std::abort();
    } else if (key == "from" || key == "to") {
        ProbeQuery q;
        q.from = parse_iso8601(value);
        (void)catalog().list(q);
    } else if (key == "cursor") {
        ProbeQuery q;
        q.cursor = value;
        (void)catalog().list(q);
    }
    (void)percent_decode(value);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    httplib::Request req;
    httplib::detail::parse_query_text(std::string(reinterpret_cast<const char*>(data), size), req.params);
    httplib::Response res;
    try {
        daemon::check_params(req, {"id", "date", "from", "to", "cursor"});
        for (const auto& [key, value] : req.params) parse_value(key, value);
    } catch (const daemon::ApiError& e) {
        if (e.status != 400) std::abort();
        daemon::send_error(res, e);
    } catch (const std::invalid_argument& e) {  // CursorError and the time parsers' refusals
        daemon::send_error(res, {400, "bad_request", e.what()});
    }
    return 0;
}
