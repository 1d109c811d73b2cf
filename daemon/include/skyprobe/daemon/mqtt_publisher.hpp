// Publishing to an MQTT broker (libmosquitto) from a thread of its own, so a broker that is slow,
// down or unreachable never holds up the capture loop or the archive writer: publish() only
// appends to a bounded queue (the oldest message is dropped when it is full, and counted), and the
// thread connects, reconnects with a doubling backoff and drains the queue.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "skyprobe/config/config.hpp"

struct mosquitto;

namespace skyprobe::daemon {

struct MqttStats {
    bool connected = false;
    std::uint64_t queued = 0;
    std::uint64_t published = 0;         // handed to the broker's connection
    std::uint64_t dropped = 0;           // pushed out of the full queue before they could be sent
    std::uint64_t connects = 0;          // connections accepted by the broker
    std::uint64_t connect_failures = 0;  // refused, unreachable, or lost
};

struct MqttTiming {
    std::size_t max_queued = 256;
    // Real time (a network's, not the observatory clock's): the first retry waits min_backoff,
    // each failure doubles it up to max_backoff.
    std::chrono::milliseconds min_backoff{500};
    std::chrono::milliseconds max_backoff{60000};
};

class MqttPublisher {
public:
    // Starts the thread. `on_connect` runs on it after every accepted connection (discovery and
    // the retained topics are sent again then); it may call publish().
    MqttPublisher(MqttConfig config, std::function<void(MqttPublisher&)> on_connect, MqttTiming timing = {});
    ~MqttPublisher();  // stops the thread and disconnects
    MqttPublisher(const MqttPublisher&) = delete;
    MqttPublisher& operator=(const MqttPublisher&) = delete;

    // Never blocks on the network.
    void publish(std::string topic, std::string payload, bool retain = true);
    MqttStats stats() const;
    const MqttConfig& config() const { return config_; }

private:
    struct Message {
        std::string topic;
        std::string payload;
        bool retain = true;
    };
    void run();
    bool connect(mosquitto* mosq);
    bool wait_or_stop(std::chrono::milliseconds d);  // false: stopping

    MqttConfig config_;
    std::function<void(MqttPublisher&)> on_connect_;
    MqttTiming timing_;
    mutable std::mutex mutex_;
    std::condition_variable wake_;
    std::deque<Message> queue_;
    MqttStats stats_;
    bool stopping_ = false;
    std::thread thread_;
};

}  // namespace skyprobe::daemon
