#include "http_routes.hpp"
#include "http_support.hpp"
#include "http_views.hpp"
#include "skyprobe/daemon/service.hpp"

namespace skyprobe::daemon {

void install_status_routes(httplib::Server& s, Service& svc) {
    const auto guarded = [](auto handler) { return guard_api_errors(std::move(handler)); };
    s.Get("/healthz", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              const auto st = svc.status();
              const bool ok = st.loop_alive;
              send_json(res, ok ? 200 : 503,
                        {{"status", ok ? "ok" : "capture loop not running"}, {"state", to_string(st.state)}});
          }));
    s.Get("/metrics", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              res.set_content(svc.metrics().render_prometheus(svc.gauges()),
                              "text/plain; version=0.0.4; charset=utf-8");
          }));
    s.Get("/api/v1/status", guarded([&svc](const httplib::Request& req, httplib::Response& res) {
              check_params(req, {});
              send_json(res, 200, status_json(svc.status(), svc));
          }));
}

}  // namespace skyprobe::daemon
