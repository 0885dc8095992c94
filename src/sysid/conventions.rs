//! The robot's sensor conventions, read from the data rather than from flags. A wrench can be made in
//! several ways that no physical effect describes: Baxter's estimate from its joint torques (gravity,
//! inertia and friction the model does not explain show in it), a wrist sensor tared with the tool on
//! (only what the hand touches, zero in free space), a wrist sensor that also carries the tool's
//! weight (a standing offset in the base frame), or one that carries the model's hand: its weight and
//! the force that accelerates it, a payload's included, so that a sensor's bias and a payload are
//! left to the effects. Each is a structure of the comparison, fitted on the
//! training segments and chosen on the held-out ones before any effect is searched, like the
//! nuisances; the choice and every alternative's score go in the report.
//!
//! Where a sensor group still disagrees with the final model by far more than the joints do, no
//! hypothesis explains it: a convention nobody modelled. The report says so and the search runs again
//! without that group, so that it does not pick the effect ([`unexplained`]).

use super::fit::{FitConfig, Search, Searcher};
use super::reality::EffectInstance;
use super::replay::{ForceSource, Replay, Shaping, Status, EFFORT, FORCE, GROUPS, POSITION, VELOCITY};
use super::segments::Phase;
use super::verdict;
use crate::physics::Params;

/// One way the robot's wrench may be made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchConvention {
    pub name: &'static str,
    pub describe: &'static str,
    pub source: ForceSource,
    /// Scored against the model's estimate from the measured efforts ([`FitConfig::wrench_from_efforts`]).
    pub from_efforts: bool,
    /// A standing offset fitted to every hypothesis ([`FitConfig::wrench_offset_nuisance`]).
    pub offset: bool,
}

/// The conventions tried, the default first: it is kept unless another is better by the margin.
pub const WRENCH: [WrenchConvention; 4] = [
    WrenchConvention {
        name: "estimate_from_efforts",
        describe: "estimated from the joint torques, as Baxter's endpoint state is",
        source: ForceSource::Estimate,
        from_efforts: true,
        offset: false,
    },
    WrenchConvention {
        name: "external_tared",
        describe: "a wrist sensor tared with the tool on: only what the hand touches",
        source: ForceSource::Contact,
        from_efforts: false,
        offset: false,
    },
    WrenchConvention {
        name: "external_with_tool_load",
        describe: "a wrist sensor that carries the tool's weight: what the hand touches plus a standing offset",
        source: ForceSource::Contact,
        from_efforts: false,
        offset: true,
    },
    WrenchConvention {
        name: "wrist_sensor_with_hand",
        describe: "a wrist sensor that carries the hand: what it touches, its weight and the force that accelerates it (the model's hand and payload)",
        source: ForceSource::WristSensor,
        from_efforts: false,
        offset: false,
    },
];

/// A structure chosen from the data, for the report.
#[derive(Clone, Debug)]
pub struct Choice {
    /// Whether the model's own convention was kept (then nothing was fitted).
    pub kept_default: bool,
    /// What was chosen: `wrench_convention` or `servo_structure`.
    pub nuisance: &'static str,
    pub chosen: String,
    pub describe: &'static str,
    /// Each alternative's held-out criterion on the channels it concerns (lower is better).
    pub criteria: Vec<(String, f64)>,
    pub why: String,
}

/// Sets `replay` and `cfg` to the wrench convention the data support best, on the nominal model plus
/// `start`. Nothing is chosen where the wrench is not scored (absent, or left out).
pub fn choose_wrench(
    replay: &mut Replay,
    nominal: Params<f32>,
    cfg: &mut FitConfig,
    start: &[EffectInstance],
    progress: &dyn Fn(&str),
) -> anyhow::Result<Option<Choice>> {
    if !cfg.find_conventions || !replay.uses(FORCE) {
        return Ok(None);
    }
    // The force held out under each convention, on the model plus `start`; `offset` fits a standing
    // offset to every hypothesis.
    let score = |w: &WrenchConvention, offset: bool| -> anyhow::Result<(f64, usize)> {
        progress(&format!("wrench convention: {}", w.name));
        let mut r = replay.clone();
        r.force_source = w.source;
        let c = FitConfig { wrench_from_efforts: w.from_efforts, wrench_offset_nuisance: offset, ..cfg.clone() };
        let mut s = Searcher::new(&r, nominal, c, &|_| {});
        let model = s.model(start)?;
        Ok(s.group_chi2(&model.predicted, FORCE))
    };
    // First what the wrench follows, each with its best standing offset: Baxter's estimate with a
    // sensor bias (an effect the search may name) must not lose to a wrist sensor's contact wrench
    // for its offset alone. Then, for a wrist sensor, whether it carries a standing load at all:
    // three parameters, counted as the criterion counts an effect's.
    let (estimate, _) = score(&WRENCH[0], true)?;
    let (external, n) = score(&WRENCH[2], true)?;
    let (tared, _) = score(&WRENCH[1], false)?;
    let with_load = external + 3.0 * (n.max(1) as f64 / 3.0).ln();
    let mut criteria = vec![
        (WRENCH[0].name.to_string(), estimate),
        (WRENCH[1].name.to_string(), tared),
        (WRENCH[2].name.to_string(), with_load),
    ];
    let mut best = if external < estimate - cfg.margin {
        if with_load < tared - cfg.margin {
            2
        } else {
            1
        }
    } else {
        0
    };
    // A standing load: is it the model's hand, whose weight is standing but whose inertia is not? Then
    // the model predicts the load (a payload's included) and a standing offset beyond it is left to
    // the effects (a sensor's bias), where a free offset would take both. Scored with its best offset,
    // as the others, so that only the moving part decides.
    if best == 2 {
        let (hand, _) = score(&WRENCH[3], true)?;
        criteria.push((WRENCH[3].name.to_string(), hand + 3.0 * (n.max(1) as f64 / 3.0).ln()));
        if hand < external - cfg.margin {
            best = 3;
        }
    }
    let w = WRENCH[best];
    replay.force_source = w.source;
    cfg.wrench_from_efforts = w.from_efforts;
    cfg.wrench_offset_nuisance = w.offset;
    let why = if best == 0 {
        format!(
            "the contact wrench, with its best offset, does not predict the held-out force better than the estimate with its own by the margin ({:.0})",
            cfg.margin
        )
    } else {
        format!(
            "the contact wrench predicts the held-out force better than the estimate by {:.0} (each with its best offset); a standing load {}",
            estimate - external,
            match best {
                3 => "is supported, and it is the model's hand: its inertia predicts the moving force better by the margin",
                2 => "is supported",
                _ => "is not",
            }
        )
    };
    Ok(Some(Choice {
        kept_default: best == 0,
        nuisance: "wrench_convention",
        chosen: w.name.into(),
        describe: w.describe,
        criteria,
        why,
    }))
}

/// Rate limits tried (rad/s): a geometric grid (each 1.35 times the last), those below the fastest
/// command of the recording. Tried only where nothing was touched: on this project's own
/// demonstrations a limit won wherever the hand met the cabinet early or pulled the drawer (a limit
/// stands in for a blocked motion) and lost them their effect, and no phase label sees a bump of the
/// hand before the grasp.
const RATE_LIMITS: [f64; 9] = [0.15, 0.2, 0.27, 0.37, 0.5, 0.67, 0.9, 1.22, 1.65];
/// Integral rates tried (1/s): `ki = rate kp`, an integral time constant of 1/rate.
const INTEGRAL_RATES: [f64; 5] = [0.5, 0.9, 1.65, 3.0, 5.5];
/// The ratio of neighbours in [`RATE_LIMITS`] and about that of [`INTEGRAL_RATES`].
const GRID_RATIO: f64 = 1.35;

/// Actuator delays (s) each structure is tried with: the effect's search range, coarsely.
const DELAYS: [f64; 7] = [0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.045];

/// Sets `replay` to the servo structure the joints support best, on the nominal model plus `start`:
/// derivative on the measurement or on the error with the rate fed forward, commands held or
/// interpolated over each tick, then (where nothing was touched) with or without a rate limit on
/// the target. Each structure's parameter counts in the criterion as an effect's does; the model's
/// own structure is kept unless another is better by the margin and the chance variation. Only
/// samples out of contact judge: the servo is the same there, and a replay through contact moves
/// with where the chatter falls.
pub fn choose_shaping(
    replay: &mut Replay,
    nominal: Params<f32>,
    cfg: &FitConfig,
    start: &[EffectInstance],
    phases: &[Phase],
    progress: &dyn Fn(&str),
) -> anyhow::Result<Option<Choice>> {
    let free: Vec<bool> = phases.iter().map(|p| *p != Phase::Contact).collect();
    if !cfg.find_conventions {
        return Ok(None);
    }
    let untouched = phases.iter().all(|p| *p != Phase::Contact);
    let fastest = replay.command_rate();
    // The held-out joint criterion of one structure with its best actuator delay (a rate limit or a
    // lead that only stands in for a delay the robot has must not win on the nominal model, and
    // then hide it), its parameters counted.
    let score = |shaping: Shaping| -> anyhow::Result<Option<f64>> {
        progress(&format!("servo structure: {}", shaping.name()));
        let mut r = replay.clone();
        r.shape(shaping, &nominal);
        let mut s = Searcher::new(&r, nominal, cfg.clone(), &|_| {});
        let sets: Vec<Vec<EffectInstance>> = DELAYS
            .iter()
            .map(|&d| {
                let mut e = start.to_vec();
                if d > 0.0 {
                    e.push(EffectInstance { name: "actuator_delay".into(), joint: None, values: vec![d] });
                }
                e
            })
            .collect();
        let (mut chi2, mut n) = (f64::INFINITY, 0);
        for model in s.try_models(&sets)?.into_iter().flatten() {
            let (c, k) = summed_chi2(&s, &model.predicted, &[POSITION, VELOCITY, EFFORT], &free);
            if c < chi2 {
                (chi2, n) = (c, k);
            }
        }
        if !chi2.is_finite() {
            return Ok(None);
        }
        let k = shaping.feed_forward as usize
            + shaping.interpolate as usize
            + shaping.rate_limit.is_some() as usize
            + shaping.integral.is_some() as usize;
        let samples = (n.max(1) as f64 / (3 * replay.layout.joints).max(1) as f64).max(2.0);
        Ok(Some(chi2 + k as f64 * samples.ln()))
    };
    // First the law and the hold (four structures). Then, where nothing was touched, each of the
    // servo's extra terms in turn (a rate limit on the target, an integral) on the best structure so
    // far: its grid, the law and hold chosen again under its best value (a limit's lag or an
    // integral's stiffness favours a lead or a ramp the robot does not have), and its value refined
    // between the grid's neighbours. Every combination would cost more than the rest of the search.
    let laws: Vec<Shaping> = [(false, false), (false, true), (true, false), (true, true)]
        .iter()
        .map(|&(feed_forward, interpolate)| Shaping { feed_forward, interpolate, ..Shaping::default() })
        .collect();
    let mut tried: Vec<(Shaping, f64)> = Vec::new();
    let try_all = |tried: &mut Vec<(Shaping, f64)>, list: &[Shaping]| -> anyhow::Result<()> {
        for &shaping in list {
            if !tried.iter().any(|t| t.0 == shaping) {
                if let Some(c) = score(shaping)? {
                    tried.push((shaping, c));
                }
            }
        }
        Ok(())
    };
    try_all(&mut tried, &laws)?;
    let best = |tried: &[(Shaping, f64)]| tried.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).map(|t| t.0);
    if untouched {
        let limits: Vec<f64> = RATE_LIMITS.iter().copied().filter(|r| *r < 0.95 * fastest).collect();
        // The rate limit first: its lag is the sharpest mark a structure leaves (the criterion moves
        // by half between neighbours 4% apart), and an integral fitted without it had taken a lead
        // and a delay's share of it.
        let extras: [(&[f64], fn(Shaping, Option<f64>) -> Shaping, fn(&Shaping) -> Option<f64>); 2] = [
            (&limits, |s, v| Shaping { rate_limit: v, ..s }, |s| s.rate_limit),
            (&INTEGRAL_RATES, |s, v| Shaping { integral: v, ..s }, |s| s.integral),
        ];
        // The best structure tried that has the term, and the four laws and holds under it.
        let best_with = |tried: &[(Shaping, f64)], value: fn(&Shaping) -> Option<f64>| {
            tried.iter().filter(|t| value(&t.0).is_some()).copied().min_by(|a, b| a.1.total_cmp(&b.1)).map(|t| t.0)
        };
        let relaw = |top: Shaping| -> Vec<Shaping> {
            laws.iter().map(|l| Shaping { feed_forward: l.feed_forward, interpolate: l.interpolate, ..top }).collect()
        };
        for (grid, with, value) in extras {
            let Some(base) = best(&tried) else { break };
            if grid.is_empty() {
                continue;
            }
            let list: Vec<Shaping> = grid.iter().map(|&v| with(base, Some(v))).collect();
            try_all(&mut tried, &list)?;
            let Some(top) = best_with(&tried, value) else { continue };
            try_all(&mut tried, &relaw(top))?;
            // Halving the grid's ratio around the best value, to 1/16 of it: a rate limit's lag grows
            // with every step the command outruns it, so its criterion is sharp in the limit.
            for step in [0.5, 0.25, 0.125, 0.0625] {
                let Some(top) = best_with(&tried, value) else { break };
                let x = value(&top).unwrap_or_default();
                let list: Vec<Shaping> =
                    [GRID_RATIO.powf(-step), GRID_RATIO.powf(step)].iter().map(|f| with(top, Some(x * f))).collect();
                try_all(&mut tried, &list)?;
            }
            if let Some(top) = best_with(&tried, value) {
                try_all(&mut tried, &relaw(top))?;
            }
        }
    }
    let Some(default) = tried.iter().find(|(s, _)| *s == Shaping::default()).map(|t| t.1) else { return Ok(None) };
    let (best, score) = tried.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1)).expect("the default was tried");
    // As a nuisance must: the margin and the criterion's chance variation (a replay through contact
    // moves it by far more than the noise; a rate limit then wins on where the chatter falls).
    let chance =
        if best == Shaping::default() { 0.0 } else { Searcher::new(replay, nominal, cfg.clone(), &|_| {}).chance_of(start)? };
    let chosen = if score < default - cfg.margin - chance { best } else { Shaping::default() };
    if chosen != Shaping::default() {
        replay.shape(chosen, &nominal);
    }
    let why = if chosen == Shaping::default() {
        format!(
            "no other structure predicts the held-out joints better by the margin and the chance variation ({:.0})",
            cfg.margin + chance
        )
    } else {
        format!("its held-out joint criterion is lower than the model's own structure's by {:.0}", default - score)
    };
    let criteria = tried.iter().map(|(s, c)| (s.name(), *c)).collect();
    Ok(Some(Choice {
        kept_default: chosen == Shaping::default(),
        nuisance: "servo_structure",
        chosen: chosen.name(),
        describe: "how the servo turns the commands into its target",
        criteria,
        why,
    }))
}

/// Per channel group, the final model's held-out residual in noise units (the root of the mean
/// squared ratio over the group's channels), for the groups scored.
pub fn group_ratios(replay: &Replay, search: &Search, phases: &[Phase]) -> Vec<(usize, f64)> {
    let named = search.model.effects.len() - search.first_named();
    let v =
        verdict::assess(replay, &search.model.predicted, &search.sigma, search.spread_var.as_ref(), &search.held, phases, named);
    replay
        .groups
        .iter()
        .filter(|u| u.status == Status::Used)
        .filter_map(|u| {
            let r: Vec<f64> = v.channels.iter().filter(|c| replay.layout.group[c.channel] == u.group).map(|c| c.ratio).collect();
            (!r.is_empty()).then(|| (u.group, (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt()))
        })
        .collect()
}

/// The sensor group (efforts or force) that no hypothesis explains: the search named no effect, and
/// the group's residual exceeds [`FitConfig::unknown_ratio`] times the largest of the joints'
/// (positions, velocities) and is the worst of the sensor groups. Where an effect was named the
/// group is not judged: a replay through contact leaves the force far above the joints' residual even
/// with the right effect in (a sensor bias named, the pull's chatter left). Returns its index in
/// [`Replay::groups`] and the sentence the report states.
pub fn unexplained(replay: &Replay, search: &Search, phases: &[Phase], cfg: &FitConfig) -> Option<(usize, String)> {
    if search.model.effects.len() > search.first_named() {
        return None;
    }
    let ratios = group_ratios(replay, search, phases);
    let joints = ratios.iter().filter(|(g, _)| *g == POSITION || *g == VELOCITY).map(|(_, r)| *r).fold(0.0, f64::max);
    let (group, ratio) =
        ratios.iter().filter(|(g, _)| *g == EFFORT || *g == FORCE).copied().max_by(|a, b| a.1.total_cmp(&b.1))?;
    // Joints within the noise leave no scale to compare with: a sensor group far above it is then
    // judged against the noise itself.
    let reference = joints.max(1.0);
    if ratio <= cfg.unknown_ratio * reference {
        return None;
    }
    let index = replay.groups.iter().position(|u| u.group == group)?;
    let what = if group == FORCE { "wrench" } else { GROUPS[group] };
    Some((
        index,
        format!(
            "{what}: no hypothesis explains it; convention unknown ({ratio:.0}x the noise under the best model, the joints {joints:.1}x); \
             left out of the ranking"
        ),
    ))
}

/// A servo term chosen on the nominal model (an integral, a rate limit) must still hold once the
/// effects are in: an integral had taken a payload's share of the motion, which the payload explains
/// better once it is searched. Where the chosen structure has such a term, the search runs again on
/// the same law and hold without it, and the structure whose final model predicts the held-out
/// measurements better, its effects' parameters and its own terms counted, is kept (the extra term
/// by the margin). `choice` is rewritten where the plain structure wins.
pub fn confirm_extras(
    replay: &mut Replay,
    nominal: Params<f32>,
    cfg: &FitConfig,
    start: &[EffectInstance],
    search: Search,
    choice: &mut Option<Choice>,
    progress: &dyn Fn(&str),
) -> anyhow::Result<Search> {
    let chosen = replay.shaping;
    if chosen.integral.is_none() && chosen.rate_limit.is_none() {
        return Ok(search);
    }
    let plain = Shaping { integral: None, rate_limit: None, ..chosen };
    progress(&format!("servo structure: the search again without its extra terms ({})", plain.name()));
    let mut other = replay.clone();
    other.shape(plain, &nominal);
    let again = Searcher::new(&other, nominal, cfg.clone(), progress).run(start)?;
    // Both final models scored alike: simulated afresh on their own replays, every scored group.
    let cost = |r: &Replay, s: &Search, shaping: Shaping| -> anyhow::Result<f64> {
        let mut searcher = Searcher::new(r, nominal, cfg.clone(), &|_| {});
        let Some(model) = searcher.try_models(std::slice::from_ref(&s.model.effects))?.into_iter().flatten().next() else {
            return Ok(f64::INFINITY);
        };
        let every = vec![true; r.samples()];
        let (chi2, n) = summed_chi2(&searcher, &model.predicted, &[POSITION, VELOCITY, EFFORT, FORCE], &every);
        let k = s.model.effects.iter().map(|e| e.values.len()).sum::<usize>()
            + shaping.integral.is_some() as usize
            + shaping.rate_limit.is_some() as usize;
        let samples = (n.max(1) as f64 / r.layout.len().max(1) as f64).max(2.0);
        Ok(chi2 + k as f64 * samples.ln())
    };
    let (with, without) = (cost(replay, &search, chosen)?, cost(&other, &again, plain)?);
    progress(&format!("servo structure: {with:.0} with its extra terms, {without:.0} without"));
    if with < without - cfg.margin {
        return Ok(search);
    }
    *replay = other;
    if let Some(c) = choice.as_mut() {
        c.kept_default = plain == Shaping::default();
        c.chosen = plain.name();
        c.criteria.push((format!("{}, once the effects were searched", chosen.name()), with));
        c.criteria.push((format!("{}, once the effects were searched", plain.name()), without));
        c.why = format!(
            "{} was chosen on the nominal model, but once the effects were searched the model without its extra terms \
             predicted the held-out measurements as well or better ({without:.0} against {with:.0})",
            chosen.name()
        );
    }
    Ok(again)
}

/// The held-out chi-square of `predicted` summed over `groups`, on the held-out samples where `keep`
/// is true, and the number of values it counts.
fn summed_chi2(s: &Searcher, predicted: &crate::sysid::replay::Signals, groups: &[usize], keep: &[bool]) -> (f64, usize) {
    groups.iter().map(|&g| s.group_chi2_where(predicted, g, keep)).fold((0.0, 0), |(c, n), (cg, ng)| (c + cg, n + ng))
}
