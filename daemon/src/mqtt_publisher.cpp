#include "skyprobe/daemon/mqtt_publisher.hpp"

#include <mosquitto.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <mutex>

#include <spdlog/spdlog.h>

namespace skyprobe::daemon {

namespace {

// mosquitto_lib_init is not thread-safe and must run once per process before any client.
void init_libmosquitto() {
    static std::once_flag once;
    std::call_once(once, [] { mosquitto_lib_init(); });
}

std::string read_password(const std::filesystem::path& file) {
    std::ifstream in(file);
    std::string line;
    if (!in || !std::getline(in, line)) throw std::runtime_error("mqtt: cannot read password_file " + file.string());
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return line;
}

struct ConnectResult {
    bool done = false;
    int code = 0;
};

}  // namespace

MqttPublisher::MqttPublisher(MqttConfig config, std::function<void(MqttPublisher&)> on_connect, MqttTiming timing)
    : config_(std::move(config)), on_connect_(std::move(on_connect)), timing_(timing) {
    init_libmosquitto();
    thread_ = std::thread([this] { run(); });
}

MqttPublisher::~MqttPublisher() {
    {
        std::lock_guard lock(mutex_);
        stopping_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
}

void MqttPublisher::publish(std::string topic, std::string payload, bool retain) {
    {
        std::lock_guard lock(mutex_);
        queue_.push_back(Message{std::move(topic), std::move(payload), retain});
        while (queue_.size() > timing_.max_queued) {
            queue_.pop_front();
            ++stats_.dropped;
        }
        stats_.queued = queue_.size();
    }
    wake_.notify_all();
}

MqttStats MqttPublisher::stats() const {
    std::lock_guard lock(mutex_);
    return stats_;
}

bool MqttPublisher::wait_or_stop(std::chrono::milliseconds d) {
    std::unique_lock lock(mutex_);
    wake_.wait_for(lock, d, [this] { return stopping_; });
    return !stopping_;
}

bool MqttPublisher::connect(mosquitto* mosq) {
    ConnectResult result;
    mosquitto_user_data_set(mosq, &result);
    mosquitto_connect_callback_set(mosq, [](mosquitto*, void* data, int rc) {
        auto* r = static_cast<ConnectResult*>(data);
        r->done = true;
        r->code = rc;
    });
    int rc = mosquitto_connect(mosq, config_.host.c_str(), config_.port, 30);
    if (rc != MOSQ_ERR_SUCCESS) {
        spdlog::warn("event=mqtt_connect_failed host={} port={} reason=\"{}\"", config_.host, config_.port,
                     rc == MOSQ_ERR_ERRNO ? std::strerror(errno) : mosquitto_strerror(rc));
        return false;
    }
    // The broker's CONNACK, within ten seconds.
    for (int i = 0; i < 100 && !result.done; ++i) {
        rc = mosquitto_loop(mosq, 100, 1);
        if (rc != MOSQ_ERR_SUCCESS) break;
    }
    if (!result.done || result.code != 0) {
        spdlog::warn("event=mqtt_connect_failed host={} port={} reason=\"{}\"", config_.host, config_.port,
                     result.done ? mosquitto_connack_string(result.code) : "no answer from the broker");
        mosquitto_disconnect(mosq);
        return false;
    }
    return true;
}

void MqttPublisher::run() {
    const std::string availability = config_.base_topic + "/availability";
    const std::string client_id = "skyprobed-" + std::to_string(::getpid());
    mosquitto* mosq = mosquitto_new(client_id.c_str(), true, nullptr);
    if (!mosq) {
        spdlog::error("event=mqtt_disabled reason=\"mosquitto_new failed\"");
        return;
    }
    bool usable = true;
    try {
        if (config_.username) {
            const std::string password = config_.password_file ? read_password(*config_.password_file) : "";
            mosquitto_username_pw_set(mosq, config_.username->c_str(),
                                      config_.password_file ? password.c_str() : nullptr);
        }
        if (config_.tls) {
            const auto& t = *config_.tls;
            const int rc =
                mosquitto_tls_set(mosq, t.ca_file.c_str(), nullptr, t.cert_file ? t.cert_file->c_str() : nullptr,
                                  t.key_file ? t.key_file->c_str() : nullptr, nullptr);
            if (rc != MOSQ_ERR_SUCCESS)
                throw std::runtime_error(std::string("mqtt: TLS setup: ") + mosquitto_strerror(rc));
        }
    } catch (const std::exception& e) {
        spdlog::error("event=mqtt_disabled reason=\"{}\"", e.what());
        usable = false;
    }
    // The broker says "offline" for us when the connection drops without a goodbye.
    mosquitto_will_set(mosq, availability.c_str(), 7, "offline", 1, true);
    auto backoff = timing_.min_backoff;
    while (usable) {
        {
            std::lock_guard lock(mutex_);
            if (stopping_) break;
        }
        if (!connect(mosq)) {
            {
                std::lock_guard lock(mutex_);
                ++stats_.connect_failures;
            }
            if (!wait_or_stop(backoff)) break;
            backoff = std::min(backoff * 2, timing_.max_backoff);
            continue;
        }
        backoff = timing_.min_backoff;
        {
            std::lock_guard lock(mutex_);
            ++stats_.connects;
            stats_.connected = true;
        }
        spdlog::info("event=mqtt_connected host={} port={} base_topic={}", config_.host, config_.port,
                     config_.base_topic);
        mosquitto_publish(mosq, nullptr, availability.c_str(), 6, "online", 1, true);
        if (on_connect_) on_connect_(*this);
        int rc = MOSQ_ERR_SUCCESS;
        while (rc == MOSQ_ERR_SUCCESS) {
            std::deque<Message> batch;
            {
                std::unique_lock lock(mutex_);
                if (stopping_) break;
                batch.swap(queue_);
                stats_.queued = 0;
            }
            while (!batch.empty()) {
                const Message& m = batch.front();
                rc = mosquitto_publish(mosq, nullptr, m.topic.c_str(), static_cast<int>(m.payload.size()),
                                       m.payload.data(), 1, m.retain);
                if (rc != MOSQ_ERR_SUCCESS) {
                    // Not sent: back to the queue's front, in order, for the next connection.
                    std::lock_guard lock(mutex_);
                    queue_.insert(queue_.begin(), std::make_move_iterator(batch.begin()),
                                  std::make_move_iterator(batch.end()));
                    while (queue_.size() > timing_.max_queued) {
                        queue_.pop_front();
                        ++stats_.dropped;
                    }
                    stats_.queued = queue_.size();
                    break;
                }
                batch.pop_front();
                std::lock_guard lock(mutex_);
                ++stats_.published;
            }
            if (rc == MOSQ_ERR_SUCCESS) rc = mosquitto_loop(mosq, 100, 1);
        }
        {
            std::lock_guard lock(mutex_);
            stats_.connected = false;
            if (rc != MOSQ_ERR_SUCCESS) ++stats_.connect_failures;
        }
        if (rc != MOSQ_ERR_SUCCESS) {
            spdlog::warn("event=mqtt_disconnected reason=\"{}\"", mosquitto_strerror(rc));
            if (!wait_or_stop(backoff)) break;
            continue;
        }
        // Stopping: say goodbye so the broker keeps "offline" from us, not the will.
        mosquitto_publish(mosq, nullptr, availability.c_str(), 7, "offline", 1, true);
        for (int i = 0; i < 5; ++i) mosquitto_loop(mosq, 50, 1);
        mosquitto_disconnect(mosq);
        break;
    }
    mosquitto_destroy(mosq);
}

}  // namespace skyprobe::daemon
