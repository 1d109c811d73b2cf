// A real headless Chromium (Debian's `chromium`) driven over the DevTools protocol on a pipe
// (--remote-debugging-pipe: NUL-terminated JSON on fds 3 and 4), so a test loads the dashboard,
// runs script in it, reads its console and takes screenshots with no network beside loopback.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace skyprobe::daemon::testing_support {

class HeadlessChromium {
public:
    // Starts chromium with its profile in `profile_dir`; opens one page (a tab) and attaches to it.
    explicit HeadlessChromium(const std::filesystem::path& profile_dir) {
        int to_browser[2], from_browser[2];
        if (pipe(to_browser) != 0 || pipe(from_browser) != 0) throw std::runtime_error("chromium: pipe failed");
        pid_ = fork();
        if (pid_ == 0) {
            // The browser reads commands on fd 3 and writes answers on fd 4.
            dup2(to_browser[0], 3);
            dup2(from_browser[1], 4);
            const int null = open("/dev/null", O_WRONLY);
            dup2(null, STDOUT_FILENO);
            dup2(null, STDERR_FILENO);
            const std::string profile = "--user-data-dir=" + profile_dir.string();
            execlp("chromium", "chromium", "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
                   "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync", "--remote-debugging-pipe", profile.c_str(),
                   "about:blank", static_cast<char*>(nullptr));
            _exit(127);
        }
        close(to_browser[0]);
        close(from_browser[1]);
        out_ = to_browser[1];
        in_ = from_browser[0];
        const auto target = call("Target.createTarget", {{"url", "about:blank"}});
        const auto attached = call("Target.attachToTarget", {{"targetId", target["targetId"]}, {"flatten", true}});
        session_ = attached["sessionId"];
        page("Runtime.enable");
        page("Log.enable");
        page("Page.enable");
    }
    ~HeadlessChromium() {
        if (pid_ > 0) {
            kill(pid_, SIGKILL);
            waitpid(pid_, nullptr, 0);
        }
        if (in_ >= 0) close(in_);
        if (out_ >= 0) close(out_);
    }
    HeadlessChromium(const HeadlessChromium&) = delete;
    HeadlessChromium& operator=(const HeadlessChromium&) = delete;

    // A browser-level command; throws on a protocol error or after `timeout`.
    nlohmann::json call(const std::string& method, const nlohmann::json& params = nlohmann::json::object(),
                        std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
        return send(method, params, "", timeout);
    }
    // A command to the page.
    nlohmann::json page(const std::string& method, const nlohmann::json& params = nlohmann::json::object(),
                        std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
        return send(method, params, session_, timeout);
    }
    void navigate(const std::string& url) { page("Page.navigate", {{"url", url}}); }
    // The value of a script expression (a promise is awaited).
    nlohmann::json evaluate(const std::string& expression) {
        const auto r =
            page("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}});
        if (r.contains("exceptionDetails"))
            throw std::runtime_error("chromium: script threw: " + r["exceptionDetails"].dump());
        return r["result"].value("value", nlohmann::json());
    }
    // Polls `expression` until it is true or `timeout` passes; reads events meanwhile.
    bool wait_until(const std::string& expression, std::chrono::milliseconds timeout) {
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        while (std::chrono::steady_clock::now() < deadline) {
            if (holds(expression)) return true;
            pump(std::chrono::milliseconds(200));
        }
        return holds(expression);
    }
    // The expression is true; false also while it throws (the page, or its element, is not there yet).
    bool holds(const std::string& expression) {
        try {
            return evaluate("Boolean(" + expression + ")") == true;
        } catch (const std::runtime_error& e) {
            if (std::string(e.what()).find("script threw") == std::string::npos) throw;
            return false;
        }
    }
    void set_viewport(int width_px, int height_px, bool mobile) {
        page("Emulation.setDeviceMetricsOverride",
             {{"width", width_px}, {"height", height_px}, {"deviceScaleFactor", 1}, {"mobile", mobile}});
    }
    void screenshot(const std::filesystem::path& png, bool full_page = false) {
        nlohmann::json params{{"format", "png"}};
        if (full_page) params["captureBeyondViewport"] = true;
        const auto r = page("Page.captureScreenshot", params);
        std::ofstream out(png, std::ios::binary);
        const auto bytes = base64_decode(r["data"].get<std::string>());
        out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
    }
    // Console messages, uncaught exceptions and log entries (failed loads) the page produced.
    const std::vector<std::string>& console() const { return console_; }

private:
    nlohmann::json send(const std::string& method, const nlohmann::json& params, const std::string& session,
                        std::chrono::milliseconds timeout) {
        const int id = ++next_id_;
        nlohmann::json msg{{"id", id}, {"method", method}, {"params", params}};
        if (!session.empty()) msg["sessionId"] = session;
        std::string text = msg.dump();
        text.push_back('\0');
        for (std::size_t sent = 0; sent < text.size();) {
            const ssize_t n = ::write(out_, text.data() + sent, text.size() - sent);
            if (n <= 0) throw std::runtime_error("chromium: the browser's pipe is closed");
            sent += static_cast<std::size_t>(n);
        }
        const auto deadline = std::chrono::steady_clock::now() + timeout;
        while (true) {
            for (auto it = pending_.begin(); it != pending_.end(); ++it) {
                if (it->value("id", -1) != id) continue;
                nlohmann::json answer = std::move(*it);
                pending_.erase(it);
                if (answer.contains("error"))
                    throw std::runtime_error("chromium: " + method + ": " + answer["error"].dump());
                return answer["result"];
            }
            const auto left =
                std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
            if (left.count() <= 0) throw std::runtime_error("chromium: no answer to " + method);
            pump(left);
        }
    }
    // Reads what the browser sent within `wait`: answers are kept, events recorded.
    void pump(std::chrono::milliseconds wait) {
        pollfd p{in_, POLLIN, 0};
        if (::poll(&p, 1, static_cast<int>(wait.count())) <= 0) return;
        char buf[65536];
        const ssize_t n = ::read(in_, buf, sizeof buf);
        if (n <= 0) throw std::runtime_error("chromium: the browser exited");
        buffer_.append(buf, static_cast<std::size_t>(n));
        for (std::size_t end; (end = buffer_.find('\0')) != std::string::npos;) {
            auto msg = nlohmann::json::parse(buffer_.substr(0, end));
            buffer_.erase(0, end + 1);
            if (msg.contains("id")) {
                pending_.push_back(std::move(msg));
            } else {
                record_event(msg);
            }
        }
    }
    void record_event(const nlohmann::json& msg) {
        const std::string method = msg.value("method", "");
        const auto& params = msg.contains("params") ? msg["params"] : nlohmann::json::object();
        if (method == "Runtime.consoleAPICalled") {
            console_.push_back("console." + params.value("type", "") + ": " + params["args"].dump());
        } else if (method == "Runtime.exceptionThrown") {
            console_.push_back("exception: " + params["exceptionDetails"].dump());
        } else if (method == "Log.entryAdded") {
            console_.push_back("log." + params["entry"].value("level", "") + ": " + params["entry"].value("text", "") +
                               " " + params["entry"].value("url", ""));
        }
    }
    static std::vector<unsigned char> base64_decode(const std::string& text) {
        std::vector<unsigned char> out;
        unsigned value = 0;
        int bits = 0;
        for (const char ch : text) {
            int d = -1;
            if (ch >= 'A' && ch <= 'Z')
                d = ch - 'A';
            else if (ch >= 'a' && ch <= 'z')
                d = ch - 'a' + 26;
            else if (ch >= '0' && ch <= '9')
                d = ch - '0' + 52;
            else if (ch == '+')
                d = 62;
            else if (ch == '/')
                d = 63;
            if (d < 0) continue;  // '=' padding
            value = (value << 6) | static_cast<unsigned>(d);
            bits += 6;
            if (bits >= 8) {
                bits -= 8;
                out.push_back(static_cast<unsigned char>((value >> bits) & 0xff));
            }
        }
        return out;
    }

    pid_t pid_ = -1;
    int in_ = -1, out_ = -1;
    int next_id_ = 0;
    std::string session_;
    std::string buffer_;
    std::vector<nlohmann::json> pending_;
    std::vector<std::string> console_;
};

}  // namespace skyprobe::daemon::testing_support
