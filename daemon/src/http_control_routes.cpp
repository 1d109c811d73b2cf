#include <string>

#include "http_routes.hpp"
#include "http_support.hpp"
#include "skyprobe/daemon/http_api.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {

void install_control_routes(httplib::Server& s, Service& svc) {
    const auto guarded = [](auto handler) { return guard_api_errors(std::move(handler)); };
    // Control: a bearer token from the config; refused outright when none is configured.
    auto control = [&svc, guarded](auto action) {
        return guarded([&svc, action](const httplib::Request& req, httplib::Response& res) {
            check_params(req, {});
            const auto token = svc.config().http.control_token;
            if (!token || token->empty()) {
                throw ApiError{403, "control_disabled",
                               "control endpoints are disabled: set http.control_token_file (or http.control_token) "
                               "in the config"};
            }
            const std::string auth = req.get_header_value("Authorization");
            const std::string prefix = "Bearer ";
            if (auth.rfind(prefix, 0) != 0 || !tokens_equal(auth.substr(prefix.size()), *token)) {
                res.set_header("WWW-Authenticate", "Bearer realm=\"skyprobe\"");
                throw ApiError{401, "unauthorized", "missing or wrong bearer token"};
            }
            action(svc, res);
        });
    };
    s.Post("/api/v1/capture", control([](Service& service, httplib::Response& res) {
               service.request_capture();
               // Accepted, not done: the loop starts the probe as soon as it is between probes (a probe in
               // progress finishes first), hands it to the archive writer, and it shows in
               // /api/v1/probes/latest once its catalog row is committed.
               send_json(
                   res, 202,
                   {{"accepted", true},
                    {"message", "a probe will be captured now; it appears in /api/v1/probes/latest once archived"}});
           }));
    s.Post("/api/v1/pause", control([](Service& service, httplib::Response& res) {
               service.pause();
               send_json(res, 200, {{"paused", true}});
           }));
    s.Post("/api/v1/resume", control([](Service& service, httplib::Response& res) {
               service.resume();
               send_json(res, 200, {{"paused", false}});
           }));
}

}  // namespace skyprobe::daemon
