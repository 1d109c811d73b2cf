#include "skyprobe/daemon/archive_writer.hpp"

#include <stdexcept>

#include <spdlog/spdlog.h>

namespace skyprobe::daemon {

const char* to_string(Handoff h) {
    switch (h) {
        case Handoff::queued:
            return "queued";
        case Handoff::queued_after_backlog:
            return "queued_after_backlog";
        case Handoff::refused_closing:
            return "refused_closing";
    }
    return "unknown";
}

ArchiveWriter::ArchiveWriter(Store store, Done done, const Clock& clock, std::size_t max_waiting)
    : store_(std::move(store)), done_(std::move(done)), clock_(clock), max_waiting_(max_waiting) {
    if (max_waiting_ == 0) throw std::invalid_argument("archive writer: max_waiting must be at least 1");
    if (!store_) throw std::invalid_argument("archive writer: no store function");
    counters_.max_waiting = max_waiting_;
    thread_ = std::thread([this] { run(); });
}

ArchiveWriter::~ArchiveWriter() { close(std::chrono::milliseconds(0)); }

Handoff ArchiveWriter::submit(ArchiveJob job) {
    std::unique_lock lock(mutex_);
    if (closing_) {
        ++counters_.abandoned;
        spdlog::warn("event=probe_abandoned reason=stopping capture_start={} note=\"the archive writer is closing\"",
                     format_iso8601_utc(job.probe.metadata.capture_start));
        return Handoff::refused_closing;
    }
    const bool backlog = waiting_.size() >= max_waiting_;
    if (backlog) {
        ++counters_.backlog_waits;
        spdlog::warn(
            "event=archive_backlog capture_start={} waiting={} writing={} max_waiting={} "
            "note=\"the capture loop waits for the archive writer\"",
            format_iso8601_utc(job.probe.metadata.capture_start), waiting_.size(), writing_, max_waiting_);
        room_.wait(lock, [this] { return closing_ || waiting_.size() < max_waiting_; });
        if (closing_) {
            ++counters_.abandoned;
            spdlog::warn("event=probe_abandoned reason=stopping capture_start={} note=\"stopped during a backlog\"",
                         format_iso8601_utc(job.probe.metadata.capture_start));
            return Handoff::refused_closing;
        }
    }
    waiting_.push_back(std::move(job));
    ++counters_.handed_off;
    work_.notify_one();
    return backlog ? Handoff::queued_after_backlog : Handoff::queued;
}

void ArchiveWriter::abandon_waiting_locked(const char* reason) {
    for (const ArchiveJob& job : waiting_) {
        ++counters_.abandoned;
        ++drain_.abandoned;
        spdlog::warn("event=probe_abandoned reason={} capture_start={} note=\"never written: nothing recorded\"",
                     reason, format_iso8601_utc(job.probe.metadata.capture_start));
    }
    waiting_.clear();
    room_.notify_all();
}

void ArchiveWriter::run() {
    std::unique_lock lock(mutex_);
    while (true) {
        work_.wait(lock, [this] { return closing_ || !waiting_.empty(); });
        if (waiting_.empty()) return;  // closing, nothing left
        if (closing_ && std::chrono::steady_clock::now() >= drain_deadline_) {
            abandon_waiting_locked("stopping_drain_budget");
            return;
        }
        ArchiveJob job = std::move(waiting_.front());
        waiting_.pop_front();
        writing_ = true;
        writing_since_ = clock_.now();
        room_.notify_all();
        lock.unlock();

        const auto begin = std::chrono::steady_clock::now();
        StoreOutcome outcome = store_(job.probe);
        const double write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
        if (done_) {
            try {
                done_(job, outcome, write_s);
            } catch (const std::exception& e) {
                spdlog::error("event=archive_done_failed reason=\"{}\"", e.what());
            }
        }

        lock.lock();
        writing_ = false;
        writing_since_.reset();
        ++counters_.written;
        counters_.last_write_s = write_s;
        if (closing_) ++drain_.written;
        room_.notify_all();
    }
}

DrainReport ArchiveWriter::close(std::chrono::milliseconds budget) {
    {
        std::lock_guard lock(mutex_);
        if (closing_) return {};
        closing_ = true;
        drain_deadline_ = std::chrono::steady_clock::now() + budget;
        spdlog::info("event=archive_draining writing={} waiting={} budget_ms={}", writing_, waiting_.size(),
                     budget.count());
    }
    work_.notify_all();
    room_.notify_all();
    if (thread_.joinable()) thread_.join();
    std::lock_guard lock(mutex_);
    spdlog::info("event=archive_drained written={} abandoned={}", drain_.written, drain_.abandoned);
    return drain_;
}

ArchiveQueueStats ArchiveWriter::stats() const {
    std::lock_guard lock(mutex_);
    ArchiveQueueStats s = counters_;
    s.closing = closing_;
    s.writing = writing_;
    s.writing_since = writing_since_;
    s.waiting = waiting_.size();
    return s;
}

bool ArchiveWriter::wait_until_idle(std::chrono::milliseconds timeout) const {
    std::unique_lock lock(mutex_);
    return room_.wait_for(lock, timeout, [this] { return waiting_.empty() && !writing_; });
}

}  // namespace skyprobe::daemon
