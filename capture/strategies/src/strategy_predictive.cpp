// `predictive`: plan the bracket from the previous probe's radiance summary instead of metering.
//
// A frame at exposure factor E records radiance L (DN per unit exposure factor) as L·E DN, and is
// usable between the underexposure and saturation thresholds. The plan is the fewest frames in two
// blocks (place_blocks):
//  * the sky block holds the sky, from the longest factor that keeps the summary's high percentile
//    under saturated_dn/2^predictive_margin_stops (the sky moves between probes) up to the shadow
//    end: the low percentile above underexposed_dn·2^margin and up to the noise target
//    saturated_dn/2^predictive_shadow_target_stops_below_saturation (saturated_dn/8 by default, the
//    best sample 3-stop spacing guarantees every pixel between two frames), within max_exposure_s.
//    Its frames are 3 stops apart; rounding slack goes to the long end (the dim sky's noise).
//  * the sun block goes on down to the factor that keeps the sun's peak (the summary's prediction
//    of the brightest site the disc can give, hdr::summarize_for_planning) under the same margin.
//    Between the sky's high percentile and the sun lie only the disc and its aureole, a tiny share
//    of the sky: there frames need only overlap in their valid windows, so their gaps may reach the
//    window less the margin at both edges (3.92 stops with the defaults), evenly spread, the last
//    frame exactly at the sun's limit (the disc's energy is read in that frame alone, and its shot
//    noise is lowest nearest saturation).
//    Where the summary says what the sky holds beyond the disc's zone (the sites the next disc can
//    reach: SkyRadianceSummary::beyond_disc_dn_per_exposure, the aureole just outside it or the
//    brightest cloud), the sun block stops at the frame that keeps that under the margin and the
//    disc gets a frame of its own at the sun's limit, whenever that takes fewer frames: between the
//    two lie only the sites the disc covers, and the merge reads those from the shortest frame (its
//    sun region) whatever their level, so no valid window need cover them.
//  * where the sky block's 3-stop gaps reach beyond the noise target, the block may sit up to that
//    much lower when that spares a sun frame.
// Over max_frames the noise target gives way first, down to the underexposure rule.
//
// Why two blocks: 3-stop gaps from the sun up (as `paper` steps from its metering frame) need one
// frame more whenever the sun sits 12-15 stops above the sky's bright end, and between the two only
// the disc and its aureole need a sample. The sun's prediction bounds every sub-pixel position of the
// disc, so the sun block is seldom extended by the frame-by-frame verification. Why the disc's own
// frame: on a clear day the aureole beyond the disc's reach ends 6-10 stops below the disc's peak,
// and covering that empty span with overlapping windows costs one or two frames that sample nothing.
//
// Order: the first frame is the planned one whose usable window is centred nearest the sky's bulk
// (the geometric mean of the summary's low and high percentiles), then the longer frames toward
// the shadows, then the shorter ones toward the sun, as `paper` goes (meter, darker loop, brighter
// loop). Why: clouds move during a bracket, the merge keeps on a motion disagreement the sample of
// the frame nearest the first frame, and the probe's sky stands for that moment. A first frame
// that holds most of the sky (as `paper`'s metering frame does) keeps the sky from one instant,
// and the dim sky comes from the frames right after it; the sun's frames hold almost no sky and
// come last (the merge's sun region takes the disc from the shortest frame whenever it comes).
// A plan taken shortest first would leave the dim sky to the last, longest frame, tens of seconds
// after the first on a clear day, and every cloud that moved in between to the motion rule.
//
// Each frame is taken at the camera's nearest listed shutter, but the plan's shortest no longer than
// planned and its longest no shorter than the dim sky needs (planned_step): half a camera step is
// more than the margin.
//
// Frames are checked as they arrive, with the `paper` rules:
//  * a frame no longer underexposed where the summary expected underexposure → the sky is brighter
//    than planned and the longer frames planned after it are not needed (a frame that came out as
//    expected keeps them: they are there for the noise target, which the frame's analysis does
//    not measure);
//  * the longest frame still underexposed → extend longer in ×8 steps;
//  * a frame not saturated → the shorter frames planned after it are not needed;
//  * the shortest frame still saturated → extend shorter at the narrow aperture in steps of the sun
//    block's gap (what lies beyond the plan's shortest frame is the sun and what it lights, where
//    frames need only overlap in their valid windows; `paper`'s ÷8 takes a frame more over most of
//    the 9 to 12 stops a sun emerging from a cloud can need);
//  * the frame before a disc's own saturating more sites than the disc's zone holds (a cloud the sun
//    lights lies between them) → the gap down to the disc's frame is filled at the sun block's gap.
// Limits (camera range, max_exposure_s, max_frames) end an extension with the same flags as `paper`.
//
// The thresholds are scaled to the camera's white level (ExposureThresholds::scaled_to), taken
// from the summary; a summary that does not say is planned at the reference white level, and
// the frames still to come are re-planned as soon as the first frame tells the real one, by the
// same two-block rule and frame budget (PredictiveStrategy::replan_for_white_level).
#include "strategy_predictive.hpp"

#include <algorithm>
#include <cmath>
#include <optional>

#include <spdlog/spdlog.h>

namespace skyprobe::strategy_detail {

namespace {

// The DN the dim sky must clear for the underexposure rule, with the plan's headroom.
double underexposure_end_dn(const StrategyLimits& limits, const ExposureThresholds& scaled) {
    return scaled.underexposed_dn * std::exp2(limits.predictive_margin_stops);
}

// The exposure factor that puts the summary's low percentile at `dn`, within the camera's range.
double factor_lifting_low_to(const SkyRadianceSummary& summary, const ExposureLadder& ladder, double dn) {
    return std::clamp(dn / std::max(summary.low_dn_per_exposure, 1e-300), ladder.min_exposure_factor(),
                      ladder.max_gained_exposure_factor());
}

// Between the sky's bright end (the summary's high percentile) and the sun lie only the solar disc
// and its aureole, a tiny share of the sky: there frames need only overlap in their valid windows
// (underexposed_dn to saturated_dn, with the plan's margin at both edges: 3.92 stops with the
// defaults), not the 3 stops that hold the sky to its noise target.
double sun_block_max_gap_stops(const StrategyLimits& limits, const ExposureThresholds& scaled) {
    const double window_stops = std::log2(static_cast<double>(scaled.saturated_dn) / scaled.underexposed_dn);
    return std::max(kMinUsefulExtensionStops, window_stops - 2.0 * limits.predictive_margin_stops);
}

int gaps_needed(double hi, double lo, double max_gap_stops) {
    return hi <= lo ? 0 : static_cast<int>(std::ceil(std::log2(hi / lo) / max_gap_stops - 1e-9));
}

// A plan is two blocks of frames. The sky block holds the sky from its bright end (sky_end, the
// longest factor that keeps the high percentile under saturation) to the noise target (noise_end)
// in gaps of at most 3 stops; the sun block goes on from the sky block's shortest frame down to the
// sun (sun_end) in even gaps of at most sun_block_max_gap_stops, its last frame exactly at sun_end
// (the disc's energy is read in that frame alone, and its shot noise is lowest nearest saturation).
// Where the summary says what lies beyond the disc's zone (the aureole and the brightest clouds),
// the sun block may stop there (aureole_end) and the disc get a frame of its own at sun_end: between
// the two lie only the sites the disc itself reaches, which the merge reads from the shortest frame
// whatever their level (its sun region), so no window need cover them.
struct Blocks {
    double sky_shortest = 0.0;
    int sky_gaps = 0;
    double sky_gap_stops = 3.0;
    int sun_gaps = 0;
    double aureole_end = 0.0;  // with disc_frame: where the sun block's gaps end
    bool disc_frame = false;   // the sun's frame stands apart, below the sun block
    int sun_frames() const { return sun_gaps + (disc_frame ? 1 : 0); }
    int frames() const { return sky_gaps + 1 + sun_frames(); }
    // Ascending exposure factors: the sun block's gaps spread evenly down to sun_end (to aureole_end,
    // then the disc's frame at sun_end).
    std::vector<double> factors(double sun_end, double min_f) const {
        std::vector<double> f;
        const double block_end = disc_frame ? aureole_end : sun_end;
        const double sun_step_stops = sun_gaps > 0 ? std::log2(sky_shortest / block_end) / sun_gaps : 0.0;
        if (disc_frame) f.push_back(std::max(min_f, sun_end));
        for (int j = sun_gaps; j >= 1; --j) f.push_back(std::max(min_f, sky_shortest * std::exp2(-sun_step_stops * j)));
        for (int k = 0; k <= sky_gaps; ++k) f.push_back(sky_shortest * std::exp2(sky_gap_stops * k));
        return f;
    }
};

// The two blocks with the sun block's gaps reaching `block_end` (sun_end, or aureole_end before a
// frame of the disc's own).
Blocks place_blocks_to(double sky_end, double block_end, double noise_end, double max_f, double sun_gap_stops) {
    Blocks b;
    b.sky_gaps = gaps_needed(noise_end, sky_end, 3.0);
    // The sky block's frames may sit lower than sky_end (up to `room_below` stops) and still reach
    // the dim sky's target (or the cap, max_f, short of it): lower saves a sun frame at times, higher
    // gives the sky more light. The block goes only as low as the fewest sun frames need.
    const double room_below = std::max(0.0, 3.0 * b.sky_gaps - std::log2(std::min(noise_end, max_f) / sky_end));
    const double sun_span_stops = std::log2(sky_end / block_end);
    b.sun_gaps = gaps_needed(sky_end * std::exp2(-room_below), block_end, sun_gap_stops);
    const double shift = std::clamp(sun_span_stops - sun_gap_stops * b.sun_gaps, 0.0, room_below);
    b.sky_shortest = sky_end * std::exp2(-shift);
    if (b.sky_gaps > 0) b.sky_gap_stops = std::min(3.0, std::log2(max_f / b.sky_shortest) / b.sky_gaps);
    return b;
}

Blocks place_blocks(double sky_end, double sun_end, double aureole_end, double noise_end, double max_f,
                    double sun_gap_stops) {
    Blocks b = place_blocks_to(sky_end, sun_end, noise_end, max_f, sun_gap_stops);
    if (b.sun_gaps == 1 && std::log2(b.sky_shortest / sun_end) < kMinUsefulExtensionStops) {
        // The sun needs a hair more than the sky block's shortest frame leaves it: move the block down
        // (the sky loses under 0.3 stops of light) rather than add a near-duplicate frame.
        b.sky_shortest = sun_end;
        b.sun_gaps = 0;
    }
    if (aureole_end > sun_end) {
        Blocks split = place_blocks_to(sky_end, std::min(aureole_end, sky_end), noise_end, max_f, sun_gap_stops);
        split.aureole_end = std::min(aureole_end, split.sky_shortest);
        split.disc_frame = true;
        if (split.frames() < b.frames()) return split;
    }
    return b;
}

// Factors this close (2^1e-6) are the same frame: what rounding in the stops arithmetic leaves.
const double kFactorTolerance = std::exp2(1e-6);

// The camera's nearest listed shutter can lie up to half a step (1/6 stop) from the planned one,
// more than the plan's margin. The plan's shortest frame keeps the sun under saturation: it is
// taken no longer than planned. Its longest lifts the dim sky to where the plan puts it
// (`dim_sky_factor`): where the nearest shutter falls short of that, it is taken no shorter. Every
// other frame (and the longest where the nearest still reaches the dim sky's factor) the nearest.
// A plan of one frame is both ends, and the sun comes first: its saturation costs an extension
// frame, the dim sky a little noise.
ExposureLadder::Step planned_step(const ExposureLadder& ladder, double factor, bool shortest, bool longest,
                                  double dim_sky_factor) {
    const double f_number = ladder.aperture_for(factor);
    if (shortest) return ladder.at(f_number, factor, ExposureLadder::Rounding::no_longer);
    const ExposureLadder::Step nearest = ladder.at(f_number, factor);
    if (longest && nearest.exposure_factor * kFactorTolerance < dim_sky_factor) {
        return ladder.at(f_number, factor, ExposureLadder::Rounding::no_shorter);
    }
    return nearest;
}

// A plan with what a replan needs to know of it.
struct ExposurePlan {
    Blocks blocks;
    double sun_end = 0.0;  // the shortest frame: the sun's peak under saturation with the margin
    // The longest factor that keeps everything beyond the disc's zone under saturation with the
    // margin; sun_end when the summary does not say.
    double aureole_end = 0.0;
    double sky_end = 0.0;    // the longest factor that keeps the sky's high percentile under saturation
    double noise_end = 0.0;  // where the dim sky is planned: the noise target, or less over the budget
    double sun_gap_stops = 0.0;
    double min_f = 0.0;
    double max_f = 0.0;
    std::vector<double> factors() const { return blocks.factors(sun_end, min_f); }
    // Where the plan's longest frame puts the dim sky: the noise end, or the longest frame where
    // the camera's range stops it short of that.
    double dim_sky_factor() const { return std::min(noise_end, factors().back()); }
    // What the camera takes for one of the plan's frames (planned_step).
    ExposureLadder::Step step_for(const ExposureLadder& ladder, double factor) const {
        const std::vector<double> f = factors();
        return planned_step(ladder, factor, factor <= f.front() * kFactorTolerance,
                            factor * kFactorTolerance >= f.back(), dim_sky_factor());
    }
    // The widest gap the plan allows above a frame at `lower`: 3 stops in the sky block, the sun
    // block's gap below it, any above a disc's frame of its own (only the disc lies there).
    double allowed_gap_stops(double lower) const {
        if (lower * kFactorTolerance >= blocks.sky_shortest) return 3.0;
        return blocks.disc_frame && lower <= sun_end * kFactorTolerance ? INFINITY : sun_gap_stops;
    }
};

ExposurePlan plan_blocks(const SkyRadianceSummary& summary, const ExposureLadder& ladder, const StrategyLimits& limits,
                         int white_level_dn) {
    ExposurePlan plan;
    const double margin = std::exp2(limits.predictive_margin_stops);
    const ExposureThresholds thresholds = limits.thresholds.scaled_to(white_level_dn);
    const double sat_dn = thresholds.saturated_dn;
    plan.min_f = ladder.min_exposure_factor();
    // Gained ISO only as far as the noise target needs: the block's rounding slack at the long end
    // would otherwise climb to a higher ISO (more read noise) than the lowest that meets the target.
    plan.max_f = std::min(
        ladder.max_gained_exposure_factor(),
        std::max(ladder.max_exposure_factor(), longest_needed_factor(summary, ladder, limits, white_level_dn)));
    const double brightest = std::max(summary.high_dn_per_exposure, summary.peak_dn_per_exposure);
    plan.sun_end =
        summary.peak_is_lower_bound ? plan.min_f : std::clamp(sat_dn / margin / brightest, plan.min_f, plan.max_f);
    plan.sky_end =
        std::clamp(sat_dn / margin / std::max(summary.high_dn_per_exposure, 1e-300), plan.sun_end, plan.max_f);
    plan.aureole_end =
        summary.beyond_disc_dn_per_exposure > 0.0 && !summary.peak_is_lower_bound
            ? std::clamp(sat_dn / margin / summary.beyond_disc_dn_per_exposure, plan.sun_end, plan.sky_end)
            : plan.sun_end;
    plan.sun_gap_stops = sun_block_max_gap_stops(limits, thresholds);
    plan.noise_end = longest_needed_factor(summary, ladder, limits, white_level_dn);
    if (plan.noise_end <= plan.sun_end) {
        // The sun's frame already lifts the dim sky to its target: one frame.
        plan.noise_end = plan.sun_end;
        plan.blocks.sky_shortest = plan.sun_end;
        return plan;
    }
    plan.blocks =
        place_blocks(plan.sky_end, plan.sun_end, plan.aureole_end, plan.noise_end, plan.max_f, plan.sun_gap_stops);
    if (plan.blocks.frames() > limits.max_frames) {
        // Over the frame budget the noise target gives way first, down to the underexposure rule.
        const double cover = factor_lifting_low_to(summary, ladder, underexposure_end_dn(limits, thresholds));
        const int room = std::max(0, limits.max_frames - 1 - plan.blocks.sun_frames());
        plan.noise_end =
            std::max(std::min(plan.noise_end, plan.sky_end * std::exp2(3.0 * room)), std::min(cover, plan.noise_end));
        plan.blocks =
            place_blocks(plan.sky_end, plan.sun_end, plan.aureole_end, plan.noise_end, plan.max_f, plan.sun_gap_stops);
    }
    return plan;
}

// The frames a replan adds to those already taken.
struct Extension {
    std::vector<double> shorter;  // toward the sun, descending
    std::vector<double> longer;   // toward the shadows, ascending
    int frames() const { return static_cast<int>(shorter.size() + longer.size()); }
};

// The exposure factor the camera takes for one of the plan's.
double snapped(const ExposurePlan& plan, double planned_factor, const ExposureLadder& ladder) {
    return plan.step_for(ladder, planned_factor).exposure_factor;
}

// A planned frame that the camera would take within kMinUsefulExtensionStops of a frame already
// taken repeats it: the taken frame stands in for it.
bool repeats(const ExposurePlan& plan, double planned_factor, double taken_factor, const ExposureLadder& ladder) {
    return std::abs(std::log2(snapped(plan, planned_factor, ladder) / taken_factor)) < kMinUsefulExtensionStops;
}

// One side of a replan: the frames beyond a frame taken, ordered away from it, and whether the
// gap from the frame taken to the first of them stays within its block's.
struct Side {
    std::vector<double> frames;
    bool fits = true;
    std::optional<double> left_out;  // the planned frame a frame taken stands in for
};

bool first_gap_fits(double taken, const std::vector<double>& frames, double allowed_gap_stops) {
    return frames.empty() || std::abs(std::log2(frames.front() / taken)) <= allowed_gap_stops + 1e-9;
}

// The new plan's frames beyond `taken` (shorter ones when `toward_sun`), without the one that
// repeats it: the frame taken stands in for that one, in its block, and the gap beyond it widens.
Side planned_beyond(const ExposurePlan& plan, double taken, bool toward_sun, const ExposureLadder& ladder) {
    const std::vector<double> planned = plan.factors();
    Side side;
    if (toward_sun) {
        for (auto it = planned.rbegin(); it != planned.rend(); ++it) {
            if (*it * kFactorTolerance < taken) side.frames.push_back(*it);
        }
    } else {
        for (const double f : planned) {
            if (f > taken * kFactorTolerance) side.frames.push_back(f);
        }
    }
    if (side.frames.empty() || !repeats(plan, side.frames.front(), taken, ladder)) return side;
    side.left_out = side.frames.front();
    side.frames.erase(side.frames.begin());
    if (!side.frames.empty()) {
        // Measured as the plan measures its gaps, between ideal factors: the frame taken sits where
        // the left-out one would, moved by what separates it from that one as the camera takes it.
        // The camera's own snapping of a planned frame widens no gap the plan did not.
        const double in_plan = *side.left_out * (taken / snapped(plan, *side.left_out, ladder));
        const double lower = toward_sun ? side.frames.front() : *side.left_out;
        side.fits = first_gap_fits(in_plan, side.frames, plan.allowed_gap_stops(lower));
    }
    return side;
}

// The two blocks laid again below `shortest_taken` (place_blocks), with that frame as the sky
// block's top; at or below the sky's bright end (or standing in for the plan's frame there) as the
// frame the sun block spreads from.
Side relaid_toward_sun(const ExposurePlan& plan, double shortest_taken, const ExposureLadder& ladder) {
    const bool holds_bright_end = repeats(plan, plan.blocks.sky_shortest, shortest_taken, ladder);
    const double bright_end = holds_bright_end ? shortest_taken : std::min(plan.sky_end, shortest_taken);
    const Blocks b =
        place_blocks(bright_end, plan.sun_end, plan.aureole_end, shortest_taken, shortest_taken, plan.sun_gap_stops);
    const std::vector<double> f = b.factors(plan.sun_end, plan.min_f);
    Side side;
    for (auto it = f.rbegin(); it != f.rend(); ++it) {
        if (*it * kFactorTolerance < shortest_taken && !repeats(plan, *it, shortest_taken, ladder))
            side.frames.push_back(*it);
    }
    // By construction the first gap is the block's, except where place_blocks moved the block down
    // to the sun's limit to spare a repeat (under 0.3 stops): then it is checked.
    const bool only_the_disc = b.disc_frame && b.sun_gaps == 0;
    side.fits = first_gap_fits(shortest_taken, side.frames,
                               b.sky_gaps > 0 ? 3.0 : (only_the_disc ? INFINITY : plan.sun_gap_stops));
    return side;
}

// The sky block laid again from `longest_taken` up to where the plan puts the dim sky, 3 stops
// apart (evenly, where max_exposure_s caps it), as place_blocks lays it from the sky's bright end.
Side relaid_toward_shadows(const ExposurePlan& plan, double longest_taken) {
    Blocks b;
    b.sky_shortest = longest_taken;
    b.sky_gaps = gaps_needed(std::min(plan.noise_end, plan.max_f), longest_taken, 3.0);
    if (b.sky_gaps == 0) return {};
    b.sky_gap_stops = std::min(3.0, std::log2(plan.max_f / longest_taken) / b.sky_gaps);
    Side side;
    side.frames = b.factors(plan.sun_end, plan.min_f);
    side.frames.erase(side.frames.begin());  // the frame taken
    return side;
}

// The fewest frames that keep every gap: the new plan's without its repeat, the side laid again,
// or the new plan's with the repeat (which always fit), preferred in that order on a tie.
std::vector<double> choose(const Side& planned, const Side& relaid) {
    std::vector<double> best = planned.frames;
    if (planned.left_out) best.insert(best.begin(), *planned.left_out);
    if (relaid.fits && relaid.frames.size() <= best.size()) best = relaid.frames;
    if (planned.fits && planned.frames.size() <= best.size()) best = planned.frames;
    return best;
}

std::vector<double> toward_sun(const ExposurePlan& plan, double shortest_taken, const ExposureLadder& ladder) {
    if (shortest_taken <= plan.sun_end * kFactorTolerance) return {};
    return choose(planned_beyond(plan, shortest_taken, true, ladder), relaid_toward_sun(plan, shortest_taken, ladder));
}

std::vector<double> toward_shadows(const ExposurePlan& plan, double longest_taken, const ExposureLadder& ladder) {
    if (longest_taken * kFactorTolerance >= plan.noise_end) return {};
    return choose(planned_beyond(plan, longest_taken, false, ladder), relaid_toward_shadows(plan, longest_taken));
}

Extension frames_beyond(const ExposurePlan& plan, double shortest_taken, double longest_taken,
                        const ExposureLadder& ladder) {
    return {toward_sun(plan, shortest_taken, ladder), toward_shadows(plan, longest_taken, ladder)};
}

}  // namespace

double shadow_end_dn(const StrategyLimits& limits, const ExposureThresholds& scaled) {
    // The underexposure rule keeps its margin: missing it costs an extension frame. The noise target
    // does not: a sky dimmer than planned by the margin lands that much below it, no frame is added,
    // and the noise rises by half as many stops.
    const double noise_target_dn =
        scaled.saturated_dn * std::exp2(-limits.predictive_shadow_target_stops_below_saturation);
    return std::max(underexposure_end_dn(limits, scaled), noise_target_dn);
}

double longest_needed_factor(const SkyRadianceSummary& summary, const ExposureLadder& ladder,
                             const StrategyLimits& limits, int white_level_dn) {
    return factor_lifting_low_to(summary, ladder, shadow_end_dn(limits, limits.thresholds.scaled_to(white_level_dn)));
}

std::size_t first_frame_index(const SkyRadianceSummary& summary, const std::vector<double>& factors,
                              const ExposureThresholds& thresholds) {
    // A frame at factor E holds radiance in [under/E, sat/E]: its window is centred (in stops) at
    // sqrt(under·sat)/E. The sky's bulk sits between the low and high percentiles.
    const double window_centre_dn =
        std::sqrt(static_cast<double>(thresholds.underexposed_dn) * thresholds.saturated_dn);
    const double bulk = std::sqrt(std::max(summary.low_dn_per_exposure, 1e-300) *
                                  std::max(summary.high_dn_per_exposure, summary.low_dn_per_exposure));
    std::size_t best = 0;
    double best_stops = INFINITY;
    for (std::size_t i = 0; i < factors.size(); ++i) {
        const double off_stops = std::abs(std::log2(window_centre_dn / factors[i] / bulk));
        // Strictly nearer only: on a tie the shorter frame, which keeps more of the bright sky.
        if (off_stops < best_stops - 1e-9) {
            best = i;
            best_stops = off_stops;
        }
    }
    return best;
}

PredictiveStrategy::PredictiveStrategy(const CameraCapabilities& caps, const StrategyLimits& limits,
                                       const std::optional<SkyRadianceSummary>& previous, UtcTime now)
    : limits_(limits), ladder_(caps, limits) {
    const char* why = nullptr;
    if (!previous || !previous->valid()) {
        why = "no_previous_summary";
    } else {
        const auto age = now - previous->captured_at;
        if (age > limits.predictive_max_gap || age < -limits.predictive_max_gap) why = "previous_summary_stale";
    }
    if (why) {
        spdlog::info("event=strategy_fallback strategy=predictive to=paper reason={}", why);
        fallback_ = std::make_unique<PaperStrategy>(caps, limits);
        add_flag(flags_, ProbeFlag::fell_back_to_paper);
        return;
    }
    summary_ = *previous;
    planned_white_level_dn_ =
        previous->white_level_dn > 0 ? previous->white_level_dn : limits_.thresholds.reference_white_level_dn;
    const ExposurePlan planned = plan_blocks(*previous, ladder_, limits_, planned_white_level_dn_);
    const std::vector<double> plan = planned.factors();
    dim_sky_factor_ = planned.dim_sky_factor();
    const std::size_t first = first_frame_index(*previous, plan, limits_.thresholds.scaled_to(planned_white_level_dn_));
    first_factor_ = plan[first];
    shorter_.assign(plan.rbegin() + static_cast<std::ptrdiff_t>(plan.size() - first), plan.rend());
    longer_.assign(plan.begin() + static_cast<std::ptrdiff_t>(first) + 1, plan.end());
    spdlog::debug(
        "event=strategy_plan strategy=predictive frames={} shortest_factor={} longest_factor={} "
        "first_factor={}",
        plan.size(), plan.front(), plan.back(), first_factor_);
}

double PredictiveStrategy::sun_block_gap_stops() const {
    return sun_block_max_gap_stops(limits_, limits_.thresholds.scaled_to(planned_white_level_dn_));
}

PlannedFrame PredictiveStrategy::planned_frame(double ideal_factor, Pending kind) {
    pending_ = kind;
    pending_ideal_factor_ = ideal_factor;
    // The plan's shortest frame is the last planned toward the sun, its longest the last toward the
    // shadows (the first frame is either when no frame is planned beyond it on that side).
    const bool shortest = kind == Pending::shorter ? shorter_.size() == 1 : kind == Pending::first && shorter_.empty();
    const bool longest = kind == Pending::longer ? longer_.size() == 1 : kind == Pending::first && longer_.empty();
    return PlannedFrame{planned_step(ladder_, ideal_factor, shortest, longest, dim_sky_factor_).request, "plan"};
}

std::optional<PlannedFrame> PredictiveStrategy::next() {
    if (fallback_) return fallback_->next();
    if (done_) return std::nullopt;
    const bool sun_side_open = extending_short_ || !shorter_.empty();
    const bool shadow_side_open = extending_long_ || !longer_.empty();
    if ((!first_taken_ || sun_side_open || shadow_side_open) && record_.frames() >= limits_.max_frames) {
        add_flag(flags_, ProbeFlag::frame_limit_reached);
        if (record_.frames() > 0 && sun_side_open && record_.shortest_saturated())
            add_flag(flags_, ProbeFlag::sun_clipped);
        if (record_.frames() > 0 && shadow_side_open && record_.longest_underexposed()) {
            add_flag(flags_, ProbeFlag::shadows_underexposed);
        }
        done_ = true;
        return std::nullopt;
    }
    if (!first_taken_) return planned_frame(first_factor_, Pending::first);
    if (!longer_.empty()) return planned_frame(longer_.front(), Pending::longer);
    if (extending_long_) {
        const auto step = ladder_.at(ladder_.wide_f_number(), long_ideal_factor_);
        if (record_.stops_beyond_longest(step.exposure_factor) >= kMinUsefulExtensionStops) {
            pending_ = Pending::long_extension;
            return PlannedFrame{step.request, "underexposed"};
        }
        add_flag(flags_, ProbeFlag::shadows_underexposed);
        extending_long_ = false;
    }
    if (!shorter_.empty()) return planned_frame(shorter_.front(), Pending::shorter);
    if (extending_short_) {
        const auto step = ladder_.at(ladder_.narrow_f_number(), short_ideal_factor_);
        if (record_.stops_below_shortest(step.exposure_factor) >= kMinUsefulExtensionStops) {
            pending_ = Pending::short_extension;
            return PlannedFrame{step.request, "saturated"};
        }
        add_flag(flags_, ProbeFlag::sun_clipped);
        extending_short_ = false;
    }
    done_ = true;
    return std::nullopt;
}

void PredictiveStrategy::replan_for_white_level(int white_level_dn) {
    // The plan was made for another white level. The frames still to come follow the main plan's
    // rule at the new one: plan again (plan_blocks) and, on each side of the frames taken (they span
    // [shortest, longest]), shoot the new plan's frames beyond them (frames_beyond), shorter ones
    // descending, longer ones ascending, as now longer first. Why not more simply that:
    //  * A planned frame the camera would take within kMinUsefulExtensionStops of a frame taken
    //    repeats it: the frame taken stands in for it, in its block. That widens the gap beyond by
    //    up to the same amount, and the sky block's gaps are exactly 3 stops (the sun block's often
    //    near its limit), so the plan's frames can then break the gap rule. Shooting the repeat
    //    would keep the gaps at the cost of a frame that adds under a third of a stop; moving only
    //    the next frame closer passes the excess on to the one after it, down to the sun's limit.
    //  * A frame taken that is not one of the plan's sits between two of them (no gap is wider
    //    than the plan's), but the plan's blocks were spread without it: from the sky's bright end
    //    up, from the sky block's shortest frame down to the sun. A first frame already holding the
    //    sky's bright end (below the new sky block) can carry the sun block with a frame fewer.
    // So each side is also laid again from the frame taken by the block rule itself (toward the
    // sun place_blocks, the frame taken as the sky block's top, or where it holds the sky's bright
    // end as the frame the sun block spreads from; toward the shadows 3-stop gaps up to where the
    // plan puts the dim sky), and of the two the one whose gaps all hold with fewer frames is shot,
    // the new plan's on a tie: it is the sky block where the plan puts it, the bright end at its
    // limit. The new plan's frames with the repeat always hold, and stand where neither does (the
    // frame taken would widen a gap and place_blocks moved a block by under 0.3 stops to spare a
    // repeat) or have fewer frames. So every gap stays within its block's, the sun's frame at its
    // limit, and no side takes more frames than the new plan has beyond the frames taken.
    // The frame budget counts the frames taken: over it the noise target gives way first, as in
    // the main plan (plan_blocks with a smaller budget), down to the underexposure rule; what still
    // does not fit is cut by the frame limit in next(), with its flags.
    StrategyLimits budgeted = limits_;
    Extension extension;
    for (;; --budgeted.max_frames) {
        const ExposurePlan plan = plan_blocks(*summary_, ladder_, budgeted, white_level_dn);
        extension = frames_beyond(plan, record_.shortest_factor(), record_.longest_factor(), ladder_);
        dim_sky_factor_ = plan.dim_sky_factor();
        if (record_.frames() + extension.frames() <= limits_.max_frames || budgeted.max_frames <= 1) break;
    }
    spdlog::info(
        "event=strategy_replan strategy=predictive reason=white_level planned_for={} camera={} shorter={} "
        "longer={} frame_budget={}",
        planned_white_level_dn_, white_level_dn, extension.shorter.size(), extension.longer.size(),
        budgeted.max_frames);
    planned_white_level_dn_ = white_level_dn;
    shorter_.assign(extension.shorter.begin(), extension.shorter.end());
    longer_.assign(extension.longer.begin(), extension.longer.end());
}

void PredictiveStrategy::close_sun_side(bool saturated, double ideal_factor) {
    if (!saturated) {
        // No sky saturates here (the sun's region is never tolerated): shorter frames add nothing.
        if (!shorter_.empty()) {
            spdlog::debug("event=strategy_prune strategy=predictive side=short skipped={}", shorter_.size());
        }
        shorter_.clear();
    } else if (shorter_.empty()) {
        // The plan expected this, its shortest frame, to hold the brightest sky: brighter than planned.
        extending_short_ = true;
        short_ideal_factor_ = ideal_factor / std::exp2(sun_block_gap_stops());
        add_flag(flags_, ProbeFlag::plan_extended);
    }
}

void PredictiveStrategy::fill_the_discs_gap_unless_only_the_disc_saturates(const FrameAnalysis& analysis,
                                                                           double ideal_factor) {
    if (!analysis.saturated || shorter_.empty()) return;
    const double gap_stops = sun_block_gap_stops();
    const double disc_factor = shorter_.front();
    const double span_stops = std::log2(ideal_factor / disc_factor);
    // Only the gap above a disc's own frame is wider than the sun block's. A frame that saturated no
    // more sites than the disc's zone holds is taken to have saturated the disc alone (the frame's
    // analysis counts its saturated sites, not where they lie).
    if (span_stops <= gap_stops + 1e-6 ||
        (summary_->disc_zone_sites > 0 && analysis.saturated_pixels <= summary_->disc_zone_sites)) {
        return;
    }
    // Something besides the disc (a cloud the sun lights) lies between: the frames down to the disc's
    // are spread at the sun block's gap, as the plan would have them without a frame of the disc's own.
    const int gaps = gaps_needed(ideal_factor, disc_factor, gap_stops);
    std::deque<double> filled;
    for (int j = 1; j < gaps; ++j) filled.push_back(ideal_factor * std::exp2(-span_stops * j / gaps));
    spdlog::debug("event=strategy_fill strategy=predictive saturated_sites={} disc_zone_sites={} added={}",
                  analysis.saturated_pixels, summary_->disc_zone_sites, filled.size());
    shorter_.insert(shorter_.begin(), filled.begin(), filled.end());
}

bool PredictiveStrategy::plan_expected_underexposed(double exposure_factor) const {
    // Against the threshold itself, not with the plan's headroom: a frame whose dim sky the summary
    // puts just above underexposed_dn (592 DN at a clear noon, f/4 1/2 s) is expected to come out
    // as it does, and the noise target's longer frame after it must not be dropped.
    const ExposureThresholds scaled = limits_.thresholds.scaled_to(planned_white_level_dn_);
    return summary_->low_dn_per_exposure * exposure_factor < scaled.underexposed_dn;
}

void PredictiveStrategy::close_shadow_side(bool underexposed, double ideal_factor, bool expected_underexposed) {
    if (!underexposed) {
        // No sky underexposed. When the plan expected some, the sky is brighter than the summary said
        // and the longer frames were sized for a darker sky: they are dropped. When the plan expected
        // none, the longer frames are there for the noise target (the frame's analysis cannot tell
        // whether the dim sky already reaches it): the plan goes on.
        if (expected_underexposed) {
            if (!longer_.empty()) {
                spdlog::debug("event=strategy_prune strategy=predictive side=long skipped={}", longer_.size());
            }
            longer_.clear();
        }
    } else if (longer_.empty()) {
        extending_long_ = true;
        long_ideal_factor_ = ideal_factor * 8.0;
        add_flag(flags_, ProbeFlag::plan_extended);
    }
}

void PredictiveStrategy::observe(const RawFrame& frame, const FrameAnalysis& analysis) {
    if (fallback_) {
        fallback_->observe(frame, analysis);
        return;
    }
    record_.add(frame, analysis);
    const bool planned = pending_ == Pending::first || pending_ == Pending::shorter || pending_ == Pending::longer;
    if (pending_ == Pending::shorter) shorter_.pop_front();
    if (pending_ == Pending::longer) longer_.pop_front();
    // A white level within 1% of the planned one moves the thresholds by less than a camera's
    // snapping does (16383 against the reference 16380, say): not worth a new plan.
    if (planned && frame.white_level_dn > 0 &&
        std::abs(std::log2(static_cast<double>(frame.white_level_dn) / planned_white_level_dn_)) > 0.0144) {
        replan_for_white_level(frame.white_level_dn);
    }
    switch (pending_) {
        case Pending::first:
            first_taken_ = true;
            close_sun_side(analysis.saturated, pending_ideal_factor_);
            fill_the_discs_gap_unless_only_the_disc_saturates(analysis, pending_ideal_factor_);
            close_shadow_side(analysis.underexposed, pending_ideal_factor_,
                              plan_expected_underexposed(exposure_factor(frame.settings)));
            break;
        case Pending::shorter:
            // Toward the sun only: this frame's underexposure is the longer frames' business.
            close_sun_side(analysis.saturated, pending_ideal_factor_);
            fill_the_discs_gap_unless_only_the_disc_saturates(analysis, pending_ideal_factor_);
            break;
        case Pending::longer:
            // Away from the sun only: its saturation (the sun, bright clouds) the shorter frames hold.
            close_shadow_side(analysis.underexposed, pending_ideal_factor_,
                              plan_expected_underexposed(exposure_factor(frame.settings)));
            break;
        case Pending::short_extension:
            short_ideal_factor_ /= std::exp2(sun_block_gap_stops());
            extending_short_ = analysis.saturated;
            break;
        case Pending::long_extension:
            long_ideal_factor_ *= 8.0;
            extending_long_ = analysis.underexposed;
            break;
        case Pending::none:
            break;
    }
    pending_ = Pending::none;
}

std::vector<std::string> PredictiveStrategy::flags() const {
    if (!fallback_) return flags_;
    auto flags = flags_;
    for (const auto& f : fallback_->flags()) add_flag(flags, f);
    return flags;
}

}  // namespace skyprobe::strategy_detail
