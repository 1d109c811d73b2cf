#include <algorithm>
#include <cmath>
#include <iterator>
#include <stdexcept>

#include "strategy_internal.hpp"

namespace skyprobe::strategy_detail {

double exposure_factor_of(const CaptureRequest& r) {
    return exposure_factor(ExposureSettings{r.f_number, r.shutter_s.value_or(0.0), r.iso});
}

namespace {

// The camera's shutter speeds up to `longest_s`, ascending. A hair of tolerance so a camera's "2"
// (stored as 2.0000001, say) still counts as 2 s.
std::vector<double> speeds_up_to(const std::vector<double>& listed_s, double longest_s) {
    std::vector<double> out;
    for (double s : listed_s) {
        if (s > 0.0 && s <= longest_s * (1.0 + 1e-6)) out.push_back(s);
    }
    std::sort(out.begin(), out.end());
    return out;
}

// Relative slack of a sixth of a stop: a snap to the end value is not a clamp.
constexpr double kSlack = 1.1225;  // 2^(1/6)

// The listed speed for `shutter_s` (within the list's range) by `rounding`; `speeds` lists them
// ascending.
double rounded_shutter_s(const CameraCapabilities& speeds, double shutter_s, ExposureLadder::Rounding rounding) {
    const double nearest_s = snap_shutter(speeds, shutter_s).value;
    const std::vector<double>& listed = speeds.shutter_speeds_s;
    // A hair of tolerance: a listed 1/125 stored as 0.008000001 still counts as 1/125.
    if (rounding == ExposureLadder::Rounding::no_longer && nearest_s > shutter_s * (1.0 + 1e-6)) {
        const auto above = std::upper_bound(listed.begin(), listed.end(), shutter_s * (1.0 + 1e-6));
        return above == listed.begin() ? nearest_s : *std::prev(above);
    }
    if (rounding == ExposureLadder::Rounding::no_shorter && nearest_s < shutter_s * (1.0 - 1e-6)) {
        const auto at_or_above = std::lower_bound(listed.begin(), listed.end(), shutter_s * (1.0 - 1e-6));
        return at_or_above == listed.end() ? nearest_s : *at_or_above;
    }
    return nearest_s;
}

}  // namespace

ExposureLadder::ExposureLadder(const CameraCapabilities& caps, const StrategyLimits& limits)
    : allowed_(caps), long_(caps), limits_(limits) {
    limits.validate();
    allowed_.shutter_speeds_s = speeds_up_to(caps.shutter_speeds_s, limits.max_exposure_s);
    long_.shutter_speeds_s =
        speeds_up_to(caps.shutter_speeds_s, std::max(limits.max_exposure_s, limits.long_exposure_cap_s));
    if (allowed_.shutter_speeds_s.empty()) {
        throw std::invalid_argument("exposure strategy: the camera lists no shutter speed up to max_exposure_s = " +
                                    std::to_string(limits.max_exposure_s) + " s");
    }
    if (caps.f_numbers.empty()) throw std::invalid_argument("exposure strategy: the camera lists no f-numbers");
    wide_f_ = snap_f_number(caps, limits.wide_f_number).value;
    narrow_f_ = snap_f_number(caps, limits.narrow_f_number).value;
    iso_ = nearest_listed_iso(caps.isos, limits.iso);
    isos_ = {iso_};
    const int ceiling = highest_listed_iso(caps.isos, iso_, limits.max_iso);
    std::vector<int> listed = caps.isos;
    std::sort(listed.begin(), listed.end());
    for (int iso : listed) {
        if (iso > isos_.back() && iso <= ceiling) isos_.push_back(iso);
    }
}

ExposureLadder::Step ExposureLadder::at(double f_number, double ideal_exposure_factor, Rounding rounding) const {
    const double lo = shortest_shutter_s(), hi = longest_shutter_s();
    auto shutter_at = [&](int iso) { return ideal_exposure_factor * f_number * f_number * 100.0 / iso; };
    // The lowest ISO whose shutter fits the motion budget; beyond the highest, a long exposure.
    int iso = isos_.front();
    for (int candidate : isos_) {
        iso = candidate;
        if (shutter_at(candidate) <= hi * kSlack) break;
    }
    const double ideal_shutter_s = shutter_at(iso);
    const bool long_exposure = ideal_shutter_s > hi * kSlack && long_.shutter_speeds_s.back() > hi;
    const CameraCapabilities& speeds = long_exposure ? long_ : allowed_;
    const double longest = speeds.shutter_speeds_s.back();
    Step step;
    step.clamped = ideal_shutter_s < lo / kSlack || ideal_shutter_s > longest * kSlack;
    const double t = std::clamp(ideal_shutter_s, lo, longest);
    step.request.f_number = f_number;
    step.request.iso = iso;
    step.request.shutter_s = rounded_shutter_s(speeds, t, rounding);
    step.exposure_factor = exposure_factor_of(step.request);
    return step;
}

double ExposureLadder::aperture_for(double ideal_exposure_factor) const {
    const double iso_gain = static_cast<double>(iso_) / 100.0;
    const double t_wide = ideal_exposure_factor * wide_f_ * wide_f_ / iso_gain;
    const double t_narrow = ideal_exposure_factor * narrow_f_ * narrow_f_ / iso_gain;
    if (t_wide >= limits_.shortest_wide_shutter_s) return wide_f_;
    return t_narrow <= longest_shutter_s() ? narrow_f_ : wide_f_;
}

double ExposureLadder::min_exposure_factor() const {
    return exposure_factor(ExposureSettings{narrow_f_, shortest_shutter_s(), iso_});
}

double ExposureLadder::max_exposure_factor() const {
    return exposure_factor(ExposureSettings{wide_f_, longest_shutter_s(), iso_});
}

double ExposureLadder::max_gained_exposure_factor() const {
    return exposure_factor(ExposureSettings{wide_f_, longest_shutter_s(), isos_.back()});
}

double ExposureLadder::max_long_exposure_factor() const {
    return exposure_factor(ExposureSettings{wide_f_, long_.shutter_speeds_s.back(), isos_.back()});
}

void SequenceRecord::add(const RawFrame& frame, const FrameAnalysis& analysis) {
    const double f = exposure_factor(frame.settings);
    if (frames_ == 0 || f < shortest_factor_) {
        shortest_factor_ = f;
        shortest_saturated_ = analysis.saturated;
    }
    if (frames_ == 0 || f > longest_factor_) {
        longest_factor_ = f;
        longest_underexposed_ = analysis.underexposed;
    }
    ++frames_;
}

double SequenceRecord::stops_beyond_longest(double factor) const {
    return frames_ == 0 ? INFINITY : std::log2(factor / longest_factor_);
}

double SequenceRecord::stops_below_shortest(double factor) const {
    return frames_ == 0 ? INFINITY : std::log2(shortest_factor_ / factor);
}


SoftwareMeter::SoftwareMeter(const ExposureLadder& ladder, int max_trials) : ladder_(ladder), max_trials_(max_trials) {
    // First guess: 1/60 s at f/4, the order of a daylight sky through a 3.0 ND filter.
    trial_shutter_s_ = ladder_.at(ladder_.wide_f_number(), 1.0 / 60.0 / 16.0).request.shutter_s.value();
}

std::optional<CaptureRequest> SoftwareMeter::next_trial() const {
    if (done()) return std::nullopt;
    CaptureRequest r;
    r.f_number = ladder_.wide_f_number();
    r.shutter_s = trial_shutter_s_;
    r.iso = ladder_.iso();
    return r;
}

void SoftwareMeter::observe(const RawFrame& frame) {
    ++trials_;
    const double range_dn = std::max(1, frame.white_level_dn - std::max(0, frame.black_level_dn));
    const double mean_dn = centre_weighted_mean_dn(frame);
    const double t = frame.settings.shutter_s;
    const double n = frame.settings.f_number;
    // A mean near clipping or lost in the noise says little about the right exposure: jump six
    // stops and look again while trials remain.
    const bool too_bright = mean_dn > 0.7 * range_dn;
    const bool too_dark = mean_dn < 0.002 * range_dn;
    if ((too_bright || too_dark) && trials_ < max_trials_) {
        const double jumped =
            ladder_.at(n, exposure_factor(frame.settings) * (too_bright ? 1.0 / 64 : 64.0)).request.shutter_s.value();
        if (jumped != t) {
            trial_shutter_s_ = jumped;
            return;
        }
    }
    // The mean scales with exposure (clipping aside), so one division finds the metered shutter.
    const double scale = mean_dn > 0.0 ? kSoftwareMeterTargetFraction * range_dn / mean_dn : 64.0;
    const double next_t = ladder_.at(n, exposure_factor(frame.settings) * scale).request.shutter_s.value();
    metered_shutter_s_ = next_t;
    reuses_trial_ = next_t == t;
}

}  // namespace skyprobe::strategy_detail

namespace skyprobe {

int nearest_listed_iso(const std::vector<int>& isos, int wanted) {
    if (isos.empty()) return wanted;
    int best = isos.front();
    for (int iso : isos) {
        if (std::abs(std::log2(static_cast<double>(iso) / wanted)) <
            std::abs(std::log2(static_cast<double>(best) / wanted))) {
            best = iso;
        }
    }
    return best;
}

int highest_listed_iso(const std::vector<int>& isos, int base, int ceiling) {
    int best = base;
    for (int iso : isos) {
        if (iso > best && iso <= ceiling) best = iso;
    }
    return best;
}

FrameAnalysis analyze_frame_at_site(const RawFrame& frame, const SkyMask& mask, const ExposureThresholds& thresholds,
                                    const Calibration& calibration, const std::optional<Site>& site) {
    const UtcTime middle = frame.exposure_start + (frame.exposure_end - frame.exposure_start) / 2;
    const std::optional<SunRegion> sun =
        site ? sun_region(calibration, *site, middle, frame.width_px, frame.height_px) : std::nullopt;
    return analyze_frame(frame, mask, thresholds.scaled_to(frame.white_level_dn), sun);
}

}  // namespace skyprobe
