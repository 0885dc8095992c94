//! The diagnosis as files: `report.json` (for scripts), `signals.png` (measured, simulated and corrected
//! signals of the channels that disagreed most), the corrected model (which the command line writes as
//! `model.toml`), and a short table for the terminal. Residuals are also located: by channel, by phase
//! read from the signals (rest, motion, contact; [`super::segments`]) and by signature (what a residual
//! looks like), and the final model's residual gets an honest verdict ([`super::verdict`]).

use super::conventions::Choice;
use super::fit::{Candidate, Search};
use super::reality::named_values;
use super::replay::{Replay, Signals, Status, GROUPS};
use super::segments::{self, Phase};
use super::verdict::{self, Outcome, Verdict};
use crate::io::plot::{LinePlot, Series};
use crate::io::recording::Recording;
use crate::physics::ModelConfig;
use serde_json::{json, Map, Value};
use std::path::Path;

/// Held-out RMS residual per channel.
pub fn gap(replay: &Replay, predicted: &Signals, held: &[bool]) -> Vec<f64> {
    (0..replay.layout.len())
        .map(|c| {
            let (mut s, mut n) = (0.0, 0);
            for (i, (m, p)) in replay.measured.iter().zip(predicted).enumerate() {
                let r = m[c] - p[c];
                if held[i] && r.is_finite() {
                    s += r * r;
                    n += 1;
                }
            }
            (s / n.max(1) as f64).sqrt()
        })
        .collect()
}

/// The part of the gap above the noise, summed over channels in units of each channel's noise:
/// `sum_c max(0, rms_c^2 - sigma_c^2) / sigma_c^2`. It is what a model can remove; noise it cannot.
pub fn excess(gap: &[f64], sigma: &[f64]) -> f64 {
    gap.iter().zip(sigma).map(|(g, s)| ((g * g - s * s) / (s * s)).max(0.0)).sum()
}

/// Fraction of the gap above the noise that the corrected model removes (RMS sense).
pub fn gap_reduction(before: &[f64], after: &[f64], sigma: &[f64]) -> f64 {
    let (b, a) = (excess(before, sigma), excess(after, sigma));
    if b <= 0.0 {
        return 0.0;
    }
    1.0 - (a / b).sqrt()
}

/// The same in the fit's robust measure: per channel, the held-out mean of Huber's loss of the
/// residual in noise units, less what noise alone gives; short, large disagreements of a replay through
/// contact count linearly, as they do in the fit.
pub fn robust_gap_reduction(replay: &Replay, before: &Signals, after: &Signals, held: &[bool], sigma: &[f64]) -> f64 {
    // Mean Huber loss of unit white noise with the threshold at 3.
    const NOISE_LOSS: f64 = 0.9996;
    let excess = |pred: &Signals| -> f64 {
        (0..sigma.len())
            .map(|c| {
                let (mut s, mut n) = (0.0, 0usize);
                for (i, (m, p)) in replay.measured.iter().zip(pred).enumerate() {
                    let r = ((m[c] - p[c]) / sigma[c]).abs();
                    if held[i] && r.is_finite() {
                        let h = super::fit::HUBER;
                        s += if r <= h { r * r } else { 2.0 * h * r - h * h };
                        n += 1;
                    }
                }
                (s / n.max(1) as f64 - NOISE_LOSS).max(0.0)
            })
            .sum()
    };
    let (b, a) = (excess(before), excess(after));
    if b <= 0.0 {
        return 0.0;
    }
    1.0 - (a / b).sqrt()
}

/// What a channel's residual looks like: the share of its variance explained by a constant (an
/// offset), by the joint's velocity (a lag in positions, a velocity-proportional torque in efforts), by
/// the sign of the velocity (a constant torque against the motion) and by the joint's position (a
/// configuration-dependent term).
fn signature(replay: &Replay, c: usize, r: &[f64]) -> Value {
    let n = replay.layout.joints;
    let group = replay.layout.group[c];
    let j = if group < 3 { c % n } else { 0 };
    let qd: Vec<f64> = replay.recorded.iter().map(|m| m[n + j]).collect();
    let q: Vec<f64> = replay.recorded.iter().map(|m| m[j]).collect();
    let total: f64 = r.iter().map(|x| x * x).sum::<f64>().max(1e-300);
    let explained = |x: &[f64]| -> f64 {
        // Least squares of r on x alone (no intercept): share of sum r^2 removed.
        let (xx, xr): (f64, f64) = x.iter().zip(r).fold((0.0, 0.0), |(a, b), (x, r)| (a + x * x, b + x * r));
        if xx <= 0.0 {
            return 0.0;
        }
        (xr * xr / xx) / total
    };
    let ones = vec![1.0; r.len()];
    let sign: Vec<f64> = qd.iter().map(|v| if v.abs() < 0.02 { 0.0 } else { v.signum() }).collect();
    let mean_q = q.iter().sum::<f64>() / q.len().max(1) as f64;
    let dq: Vec<f64> = q.iter().map(|x| x - mean_q).collect();
    let shares = [
        ("offset", explained(&ones)),
        (if group == 0 { "lag (velocity-proportional)" } else { "velocity-proportional" }, explained(&qd)),
        ("constant against the motion", explained(&sign)),
        ("configuration-dependent", explained(&dq)),
    ];
    let best = shares.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    json!({
        "channel": replay.layout.names[c],
        "looks_like": best.0,
        "shares": shares.iter().map(|(k, v)| (k.to_string(), json!((v * 1000.0).round() / 1000.0))).collect::<Map<_, _>>(),
    })
}

fn rounded(x: f64) -> Value {
    if x.is_finite() {
        json!(float_sig(x))
    } else {
        Value::Null
    }
}

fn float_sig(x: f64) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let d = 5 - x.abs().log10().ceil() as i32;
    let f = 10f64.powi(d);
    (x * f).round() / f
}

/// Parameters of a fitted effect that sit at an end of their search range (other than at "no
/// effect"), with the end: the data ask for more than the effect can give, a sign that the model misses
/// something else (on another simulator's data, a gripper that missed the bar was best fitted by a
/// cabinet moved to both ends of its range).
pub fn at_bounds(e: &super::EffectInstance) -> Vec<(&'static str, &'static str)> {
    let effect = e.effect();
    effect
        .params()
        .iter()
        .zip(&e.values)
        .zip(effect.null())
        .filter(|((_, v), n)| (**v - n).abs() > 1e-12)
        .filter_map(|((p, v), _)| {
            let near = 0.01 * (p.upper - p.lower);
            if *v >= p.upper - near {
                Some((p.name, "upper"))
            } else if *v <= p.lower + near {
                Some((p.name, "lower"))
            } else {
                None
            }
        })
        .collect()
}

/// `next`: the runner-up's criterion on the main split; `next_cv`: the best cross-validated gain of
/// the others (the choice's own measure where the round was cross-validated).
fn effect_json(c: &Candidate, base_criterion: f64, next: Option<f64>, next_cv: Option<f64>) -> Value {
    let e = &c.effect;
    let specs = e.effect().params();
    json!({
        "name": e.name,
        "joint": e.joint,
        "params": named_values(e).into_iter().map(|(k, v)| (k, rounded(v))).collect::<Map<_, _>>(),
        "uncertainty": specs.iter().zip(&c.uncertainty).map(|(p, u)| (p.name.to_string(), rounded(*u))).collect::<Map<_, _>>(),
        "identified": specs.iter().zip(super::fit::unidentified(c)).map(|(p, u)| (p.name.to_string(), json!(!u))).collect::<Map<_, _>>(),
        "units": specs.iter().map(|p| (p.name.to_string(), json!(p.unit))).collect::<Map<_, _>>(),
        "at_bound": at_bounds(e).into_iter().map(|(p, end)| (p.to_string(), json!(end))).collect::<Map<_, _>>(),
        "criterion": {
            "value": rounded(c.criterion),
            "previous_model": rounded(base_criterion),
            "margin_over_previous_model": rounded(base_criterion - c.criterion),
            "margin_over_runner_up": next.map(|n| rounded(n - c.criterion)),
            "cross_validated_gain": c.cross_validated_gain.map(rounded),
            "gain_per_fold": c.fold_gains.as_ref().map(|g| g.iter().map(|x| rounded(*x)).collect::<Vec<_>>()),
            "cross_validated_margin_over_runner_up": c.cross_validated_gain.zip(next_cv).map(|(g, n)| rounded(g - n)),
        },
    })
}

/// A candidate's parameters as `name=value+-sigma unit`, the sigma to `sigma_digits` decimals.
fn params_text(c: &Candidate, sigma_digits: usize) -> String {
    let e = &c.effect;
    let specs = e.effect().params();
    let parts: Vec<String> = specs
        .iter()
        .zip(&e.values)
        .zip(&c.uncertainty)
        .map(|((p, v), u)| format!("{}={:.4}+-{u:.sigma_digits$} {}", p.name, v, p.unit))
        .collect();
    parts.join(", ")
}

pub struct Written {
    pub json: Value,
    pub table: String,
    /// The corrected model: the nuisances and the effects written into the model that was checked. The
    /// command line writes it as `model.toml` (the report's `model`), composed with the checked
    /// configuration's other sections, so that `--config` loads it.
    pub model: ModelConfig,
}

/// The file the corrected model is written to, beside the report.
pub const MODEL_FILE: &str = "model.toml";

/// Writes report.json and signals.png into `dir`, and returns the corrected model with the table.
pub fn write(
    dir: &Path,
    rec: &Recording,
    replay: &Replay,
    search: &Search,
    choices: &[Choice],
    cfg: &ModelConfig,
    seconds: f64,
) -> anyhow::Result<Written> {
    let names = &replay.layout.names;
    let before = gap(replay, &search.baseline.predicted, &search.held);
    let after = gap(replay, &search.model.predicted, &search.held);
    let reduction_rms = gap_reduction(&before, &after, &search.sigma);
    let reduction =
        robust_gap_reduction(replay, &search.baseline.predicted, &search.model.predicted, &search.held, &search.sigma);

    // The chosen effects with their round's criterion and margins.
    let mut effects = Vec::new();
    for (r, c) in search.chosen() {
        let others = || search.rounds[r].iter().filter(|o| o.effect.label() != c.effect.label());
        let next = others().next().map(|o| o.criterion);
        let next_cv = others().filter_map(|o| o.cross_validated_gain).reduce(f64::max);
        effects.push(effect_json(c, search.start_criterion[r], next, next_cv));
    }
    let no_effect = search.model.effects.len() == search.first_named();
    // The nuisances, each with the criterion of the model before it.
    let nuisance_base: Vec<f64> = std::iter::once(search.baseline.criterion)
        .chain(search.nuisances.iter().map(|c| c.criterion))
        .take(search.nuisances.len())
        .collect();
    let mut nuisances: Vec<Value> =
        search.nuisances.iter().zip(&nuisance_base).map(|(c, base)| effect_json(c, *base, None, None)).collect();
    // The conventions tried on the data; one other than the model's own is a nuisance of the comparison.
    let conventions: Vec<Value> = choices
        .iter()
        .map(|c| {
            json!({
            "nuisance": c.nuisance,
            "chosen": c.chosen,
            "describe": c.describe,
            "held_out_criteria": c.criteria.iter().map(|(n, x)| (n.to_string(), rounded(*x))).collect::<Map<_, _>>(),
            "why": c.why,
            })
        })
        .collect();
    nuisances.extend(choices.iter().zip(&conventions).filter(|(c, _)| !c.kept_default).map(|(_, v)| v.clone()));

    // The corrected model: the nuisances and the effects.
    let mut corrected = cfg.clone();
    for e in &search.model.effects[search.baseline.effects.len()..] {
        e.effect().correct(e.joint.as_deref(), &e.values, &mut corrected)?;
    }

    // Where the baseline disagrees: by channel group and phase, and the signatures of the worst channels.
    let ph = segments::label(rec, replay);
    let segs = segments::segments(&ph, &replay.t);
    let mut by_phase = Map::new();
    for phase in Phase::ALL {
        let mut m = Map::new();
        for (g, gname) in GROUPS.iter().enumerate() {
            let (mut s, mut n) = (0.0, 0usize);
            for (i, (meas, pred)) in replay.measured.iter().zip(&search.baseline.predicted).enumerate() {
                if ph[i] != phase {
                    continue;
                }
                for c in (0..names.len()).filter(|c| replay.layout.group[*c] == g) {
                    let r = (meas[c] - pred[c]) / search.sigma[c];
                    if r.is_finite() {
                        s += r * r;
                        n += 1;
                    }
                }
            }
            if n > 0 {
                m.insert(gname.to_string(), rounded((s / n as f64).sqrt()));
            }
        }
        if !m.is_empty() {
            by_phase.insert(phase.name().into(), Value::Object(m));
        }
    }
    let excess_c: Vec<f64> = before.iter().zip(&search.sigma).map(|(g, s)| g / s).collect();
    let mut worst: Vec<usize> = (0..names.len()).collect();
    worst.sort_by(|a, b| excess_c[*b].total_cmp(&excess_c[*a]));
    let residual = |pred: &Signals, c: usize| -> Vec<f64> {
        replay.measured.iter().zip(pred).map(|(m, p)| m[c] - p[c]).map(|x| if x.is_finite() { x } else { 0.0 }).collect()
    };
    let signatures: Vec<Value> =
        worst.iter().take(4).map(|&c| signature(replay, c, &residual(&search.baseline.predicted, c))).collect();

    let named = search.model.effects.len() - search.first_named();
    let v = verdict::assess(replay, &search.model.predicted, &search.sigma, search.spread_var.as_ref(), &search.held, &ph, named);
    let remaining: Vec<Value> = v
        .remaining()
        .map(|r| {
            let sig = signature(replay, r.channel, &residual(&search.model.predicted, r.channel));
            json!({
                "channel": names[r.channel],
                "rms": rounded(r.rms),
                "noise": rounded(r.noise),
                "in_noise_units": rounded(r.ratio),
                "noise_alone_reaches": rounded(r.bound),
                "looks_like": sig["looks_like"],
                "shares": sig["shares"],
                "by_phase": r.by_phase.iter().map(|(p, x)| (p.name().to_string(), rounded(*x))).collect::<Map<_, _>>(),
                "worst_window_s": [rounded(r.worst_window.0), rounded(r.worst_window.1)],
                "worst_window_in_noise_units": rounded(r.worst_window.2),
            })
        })
        .collect();
    let statement = statement(&v, names, named);
    let scored = |c: usize| replay.uses(replay.layout.group[c]);

    let candidates: Vec<Value> = search
        .rounds
        .iter()
        .enumerate()
        .map(|(k, round)| {
            json!({
                "round": k + 1,
                "chance": search.chance.get(k).map(|c| rounded(*c)),
                "ranked": round.iter().take(12).map(|c| json!({
                    "effect": c.effect.label(),
                    "params": named_values(&c.effect).into_iter().map(|(k, v)| (k, rounded(v))).collect::<Map<_, _>>(),
                    "criterion": rounded(c.criterion),
                    "cross_validated_gain": c.cross_validated_gain.map(rounded),
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    let by_name = |v: &[f64]| names.iter().zip(v).map(|(n, x)| (n.clone(), rounded(*x))).collect::<Map<_, _>>();
    let report = json!({
        "measured": rec.file.display().to_string(),
        "effects": effects,
        "nuisances": nuisances,
        "conventions": conventions,
        "no_effect_supported": no_effect,
        "verdict": {
            "outcome": v.outcome.name(),
            "statement": statement,
            "false_alarm": verdict::FALSE_ALARM,
            "remaining_above_noise": remaining,
            "within_noise": v.channels.iter().filter(|c| !c.above && scored(c.channel)).map(|c| json!(names[c.channel])).collect::<Vec<_>>(),
        },
        "channels": replay.groups.iter().map(|u| (GROUPS[u.group].to_string(), json!({
            "status": u.status.name(),
            "measured_share": rounded(u.measured),
            "reason": u.reason,
        }))).collect::<Map<_, _>>(),
        "gap_before": by_name(&before),
        "gap_after": by_name(&after),
        "gap_reduction": rounded(reduction),
        "gap_reduction_rms": rounded(reduction_rms),
        "noise": by_name(&search.sigma),
        "sensor_calibration": search.calibration.iter().map(|k| (names[k.channel].clone(), json!({"offset": rounded(k.offset), "scale": rounded(k.scale)}))).collect::<Map<_, _>>(),
        "replay_spread": by_name(&search.spread),
        "model": MODEL_FILE,
        "criterion": { "baseline": rounded(search.baseline.criterion), "final": rounded(search.model.criterion), "held_out_samples": search.held.iter().filter(|h| **h).count() },
        "disagreement_by_phase": by_phase,
        "segments": segs.iter().map(|g| json!({"phase": g.phase.name(), "from_s": rounded(g.t_from), "to_s": rounded(g.t_to)})).collect::<Vec<_>>(),
        "signatures": signatures,
        "candidates": candidates,
        "rollouts": search.rollouts,
        "seconds": (seconds * 100.0).round() / 100.0,
        "warnings": rec.warnings,
    });
    crate::io::write_atomic(&dir.join("report.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    plot(dir, replay, search, &worst[..worst.len().min(4)], &before, &after)?;

    let mut table = format!("{statement}\n\n");
    let notes: Vec<String> = replay
        .groups
        .iter()
        .filter(|u| u.status != Status::Used || u.measured < 1.0)
        .map(|u| format!("{}: {} ({})", GROUPS[u.group], u.status.name(), u.reason))
        .collect();
    if !notes.is_empty() {
        table += &format!("{}\n\n", notes.join("\n"));
    }
    for (c, base) in search.nuisances.iter().zip(&nuisance_base) {
        table += &format!(
            "nuisance, fitted before the effects and written to the model: {} {} (criterion gain {:.1})\n\n",
            c.effect.label(),
            params_text(c, 4),
            base - c.criterion
        );
    }
    for c in choices.iter().filter(|c| !c.kept_default) {
        table += &format!("{}, chosen from the data: {} ({}; {})\n\n", c.nuisance, c.chosen, c.describe, c.why);
    }
    table += &format!("{:<40} {:>28} {:>14}\n", "effect", "parameters (+- 1 sigma)", "criterion gain");
    for (r, round) in search.chosen() {
        let e = &round.effect;
        let prev = search.start_criterion[r];
        // The gain that chose it: over the three folds where the round was cross-validated.
        let gain = match round.cross_validated_gain {
            Some(g) => format!("{g:.1} (3 folds)"),
            None => format!("{:.1}", prev - round.criterion),
        };
        table += &format!("{:<40} {:>28} {:>14}\n", e.label(), params_text(round, 2), gain);
        for (p, end) in at_bounds(e) {
            table += &format!(
                "  {p} is at the {end} end of its range: the data ask for more than {} can give; suspect something else\n",
                e.name
            );
        }
    }
    table += &format!(
        "\n{:<18} {:>12} {:>12} {:>10} {:>10} {:>9}\n",
        "channel (held out)", "RMS before", "RMS after", "noise", "after/noise", "noise max"
    );
    let rest_of = |c: usize| v.channels.iter().find(|r| r.channel == c).expect("every channel is assessed");
    for &c in worst.iter().take(8) {
        let r = rest_of(c);
        table += &format!(
            "{:<18} {:>12.5} {:>12.5} {:>10.5} {:>10.1}{} {:>9.2}\n",
            names[c],
            before[c],
            after[c],
            search.sigma[c],
            r.ratio,
            if r.above { "*" } else { " " },
            r.bound
        );
    }
    table += "(* above what noise alone reaches; after/noise counts the replay's own spread as noise)\n";
    table += &format!(
        "gap above noise removed: {:.0}% (robust measure of the fit), {:.0}% (RMS)\n",
        100.0 * reduction,
        100.0 * reduction_rms
    );
    Ok(Written { json: report, table, model: corrected })
}

/// One paragraph: which of the three outcomes holds, and where what remains sits.
fn statement(v: &Verdict, names: &[String], named: usize) -> String {
    let above: Vec<&verdict::ChannelRest> = v.remaining().collect();
    let total = v.channels.len();
    let list = |k: usize| -> String {
        above
            .iter()
            .take(k)
            .map(|r| {
                let phase = r
                    .by_phase
                    .iter()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(p, x)| format!(", {:.0}x in {}", x, p.name()))
                    .unwrap_or_default();
                format!(
                    "{} {:.1}x noise (noise alone: {:.2}x{phase}, largest at {:.1}-{:.1} s)",
                    names[r.channel], r.ratio, r.bound, r.worst_window.0, r.worst_window.1
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let more = if above.len() > 4 { format!("; and {} more", above.len() - 4) } else { String::new() };
    match v.outcome {
        Outcome::WithinNoise => format!(
            "no effect supported, and the model explains the held-out measurements to within their noise (all {total} channels)"
        ),
        Outcome::Unexplained => format!(
            "no candidate effect explains what the model misses: the held-out residual is above the noise in {} of {total} \
             channels: {}{more}. The model differs from the robot in a way the library does not name; see the \
             signatures in report.json",
            above.len(),
            list(4)
        ),
        Outcome::EffectsNamed if above.is_empty() => {
            format!("{named} effect(s) named; with them the model explains the held-out measurements to within their noise")
        }
        Outcome::EffectsNamed => format!(
            "{named} effect(s) named; what remains is above the noise in {} of {total} channels: {}{more}",
            above.len(),
            list(4)
        ),
    }
}

/// Measured, simulated (nominal) and corrected signals of the given channels, one panel each, in one PNG.
fn plot(dir: &Path, replay: &Replay, search: &Search, channels: &[usize], before: &[f64], after: &[f64]) -> anyhow::Result<()> {
    use crate::io::plot::Image;
    let (w, h) = (800u32, 400u32);
    let cols = 2u32;
    let rows = (channels.len() as u32).div_ceil(cols).max(1);
    let mut img = Image::new(w * cols, h * rows, [255, 255, 255]);
    for (k, &c) in channels.iter().enumerate() {
        let name = &replay.layout.names[c];
        let title =
            format!("{name}: held-out RMS residual {:.2e} -> {:.2e} (noise {:.1e})", before[c], after[c], search.sigma[c]);
        let mut p = LinePlot::new(title, "time (s)", name.clone());
        p.width = w;
        p.height = h;
        let pts =
            |s: &Signals| replay.t.iter().zip(s).map(|(t, v)| (*t, v[c])).filter(|(_, v)| v.is_finite()).collect::<Vec<_>>();
        // Measured last, on top: where the corrected model matches, only the measurement shows.
        p.series.push(Series::new("simulated (nominal)", pts(&search.baseline.predicted), [214, 39, 40]));
        p.series.push(Series::new("corrected", pts(&search.model.predicted), [31, 119, 180]));
        p.series.push(Series::new("measured", pts(&replay.recorded), [60, 60, 60]));
        let panel = p.render();
        let (ox, oy) = ((k as u32 % cols) * w, (k as u32 / cols) * h);
        for y in 0..panel.height.min(h) {
            for x in 0..panel.width.min(w) {
                let px = panel.pixel(x, y);
                img.set_pixel((ox + x) as i64, (oy + y) as i64, px);
            }
        }
    }
    img.save_png(&dir.join("signals.png"))
}
