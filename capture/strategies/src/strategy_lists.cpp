// Strategies that shoot a list decided up front: `fixed` (the paper's Table 3.1) and `bracket1`
// (every stop of the camera's useful range, the error reference for the bench).
#include "strategy_lists.hpp"

#include <cmath>

namespace skyprobe::strategy_detail {

ListStrategy::ListStrategy(std::string name, std::vector<PlannedFrame> frames)
    : name_(std::move(name)), frames_(std::move(frames)) {}

std::optional<PlannedFrame> ListStrategy::next() {
    if (next_index_ >= frames_.size()) return std::nullopt;
    return frames_[next_index_];
}

void ListStrategy::observe(const RawFrame& frame, const FrameAnalysis& analysis) {
    record_.add(frame, analysis);
    ++next_index_;
}

std::vector<std::string> ListStrategy::flags() const {
    std::vector<std::string> flags;
    if (record_.frames() == 0) return flags;
    if (record_.shortest_saturated()) add_flag(flags, ProbeFlag::sun_clipped);
    if (record_.longest_underexposed()) add_flag(flags, ProbeFlag::shadows_underexposed);
    return flags;
}

namespace {

// Appends unless the camera's snapping made it a repeat of a frame already listed.
void append_unique(std::vector<PlannedFrame>& frames, const CaptureRequest& r, const std::string& reason) {
    for (const auto& f : frames) {
        if (f.request.f_number == r.f_number && f.request.shutter_s == r.shutter_s && f.request.iso == r.iso) return;
    }
    frames.push_back({r, reason});
}

}  // namespace

std::unique_ptr<ExposureStrategy> make_fixed_strategy(const CameraCapabilities& caps, const StrategyLimits& limits) {
    const ExposureLadder ladder(caps, limits);
    struct Entry {
        bool wide;
        double shutter_s;
    };
    // Table 3.1 / Figure 2 of the paper: 17 stops in 7 frames, 3 stops apart (1/32 s is a computed
    // value; cameras list 1/30).
    static constexpr Entry kTable[] = {{true, 1.0},          {true, 1.0 / 4},      {true, 1.0 / 32},
                                       {false, 1.0 / 16},    {false, 1.0 / 125},   {false, 1.0 / 1000},
                                       {false, 1.0 / 8000}};
    std::vector<PlannedFrame> frames;
    for (const auto& e : kTable) {
        const double n = e.wide ? ladder.wide_f_number() : ladder.narrow_f_number();
        const double ideal_factor = exposure_factor(ExposureSettings{n, e.shutter_s, ladder.iso()});
        append_unique(frames, ladder.at(n, ideal_factor).request, "table_3_1");
    }
    return std::make_unique<ListStrategy>("fixed", std::move(frames));
}

std::unique_ptr<ExposureStrategy> make_bracket1_strategy(const CameraCapabilities& caps,
                                                         const StrategyLimits& limits) {
    const ExposureLadder ladder(caps, limits);
    const double lo = ladder.min_exposure_factor(), hi = ladder.max_exposure_factor();
    const int steps = static_cast<int>(std::floor(std::log2(hi / lo) + 1.0 / 6.0));
    std::vector<PlannedFrame> frames;
    for (int k = 0; k <= steps; ++k) {
        const double factor = lo * std::exp2(k);
        append_unique(frames, ladder.at(ladder.aperture_for(factor), factor).request, "bracket");
    }
    return std::make_unique<ListStrategy>("bracket1", std::move(frames));
}

}  // namespace skyprobe::strategy_detail
