// The capture loop's hand-off to the archive. Archiving a probe (EXR, JPEG preview, fsyncs,
// SHA-256, catalog row) takes about a second at full size; on the capture loop that is time the
// camera waits. A writer thread does it instead, fed by a bounded queue: at most `max_waiting`
// probes wait while one is being written. When the queue is full the loop waits for room (logged
// as event=archive_backlog and counted) — a probe is never dropped to make room.
//
// Durability is the archive's own (temporary file, fsync, rename, fsync the directory, and only
// then the catalog row): the writer only moves that work to another thread. A kill -9 loses at
// most the probe being written and the ones waiting; neither leaves a half-recorded probe.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>

#include "skyprobe/base/clock.hpp"
#include "skyprobe/hdr/probe.hpp"
#include "skyprobe/storage/archive.hpp"

namespace skyprobe::daemon {

// One complete probe and what the loop knew when it handed it over.
struct ArchiveJob {
    Probe probe;
    UtcTime capture_started{};  // clock time the probe's capture began
    double camera_s = 0.0;
};

enum class Handoff {
    queued,                // there was room: the loop did not wait
    queued_after_backlog,  // the queue was full: the loop waited for the writer
    refused_closing        // the writer is shutting down: the probe is abandoned, not recorded
};
const char* to_string(Handoff h);

struct ArchiveQueueStats {
    std::size_t max_waiting = 1;
    bool closing = false;  // close() was called: no more probes are taken
    bool writing = false;
    std::optional<UtcTime> writing_since;  // clock time the current write began
    std::size_t waiting = 0;
    std::uint64_t handed_off = 0;     // probes accepted by submit()
    std::uint64_t written = 0;        // probes the writer finished (stored or failed: see the catalog)
    std::uint64_t backlog_waits = 0;  // submits that found the queue full and waited
    std::uint64_t abandoned = 0;      // probes never written: refused while closing, or left at the drain
    double last_write_s = 0.0;        // real seconds of the last write
};

struct DrainReport {
    int written = 0;    // finished after close() was called
    int abandoned = 0;  // waiting probes the budget did not reach
};

class ArchiveWriter {
public:
    // Stores one probe (the archive's try_store_probe); runs on the writer thread. It may add to
    // the probe's metadata before writing it (its products).
    using Store = std::function<StoreOutcome(Probe&)>;
    // Told about every write once its outcome is known (the row is committed when stored); runs on
    // the writer thread, outside the writer's lock.
    using Done = std::function<void(const ArchiveJob&, const StoreOutcome&, double write_real_s)>;

    // `clock` only timestamps writing_since. Throws std::invalid_argument for max_waiting 0.
    ArchiveWriter(Store store, Done done, const Clock& clock, std::size_t max_waiting = 1);
    ~ArchiveWriter();  // close(0 ms): finishes the write in progress, abandons the waiting ones
    ArchiveWriter(const ArchiveWriter&) = delete;
    ArchiveWriter& operator=(const ArchiveWriter&) = delete;

    // Hands a complete probe over. Returns at once while fewer than max_waiting probes wait;
    // otherwise blocks until the writer takes one (the bound) or until close() (then the probe
    // is refused and counted as abandoned).
    Handoff submit(ArchiveJob job);

    // Stops taking probes, wakes a blocked submit(), finishes the write in progress, writes the
    // waiting probes for as long as `budget` (real time) lasts and abandons the rest, each logged
    // as event=probe_abandoned. Joins the writer thread. Idempotent (later calls report nothing).
    DrainReport close(std::chrono::milliseconds budget);

    ArchiveQueueStats stats() const;
    // Blocks until nothing waits and nothing is being written, or `timeout` (real) passes.
    bool wait_until_idle(std::chrono::milliseconds timeout) const;

private:
    void run();
    void abandon_waiting_locked(const char* reason);

    Store store_;
    Done done_;
    const Clock& clock_;
    const std::size_t max_waiting_;

    mutable std::mutex mutex_;              // everything below
    std::condition_variable work_;          // a probe arrived, or closing
    mutable std::condition_variable room_;  // a waiting slot freed, a write finished, or closing
    std::deque<ArchiveJob> waiting_;
    bool writing_ = false;
    std::optional<UtcTime> writing_since_;
    bool closing_ = false;
    std::chrono::steady_clock::time_point drain_deadline_{};
    ArchiveQueueStats counters_;
    DrainReport drain_;
    std::thread thread_;
};

}  // namespace skyprobe::daemon
