//! Fitting candidate effects on the batched simulator and choosing among them. Every value of every
//! candidate's parameters is one environment of one batch: a coarse grid over the bounds, then finer
//! grids around the best, then a parabola through the last grid for the optimum and its uncertainty.
//! Candidates are compared on held-out time segments (never used in the fit) by an information
//! criterion, `chi2_held + k ln(n_held)`: a candidate is supported only if it beats the current model by
//! `margin` and by the criterion's own chance variation (the replay is chaotic while the pads hold the
//! bar; [`Searcher::ensemble`]). The best few of a round are fitted again with each of the three folds
//! of segments held out, and the three criteria together choose. A second effect is looked for by
//! adding the winner to the model and searching again.

use super::effect::{library, Ctx, Effect, Sample, Scope};
use super::reality::{joint_dof, EffectInstance};
use super::replay::{Replay, Signals, EFFORT, FORCE};
use crate::backend::random::{Draws, Stream};
use crate::physics::{Params, State};

/// The search's settings.
#[derive(Clone, Debug)]
pub struct FitConfig {
    /// Per-joint effects are tried on this many joints, those with the largest residuals.
    pub joints_per_effect: usize,
    /// Points of the first grid per parameter (2-parameter effects: `grid_2d` per axis).
    pub grid: usize,
    pub grid_2d: usize,
    /// Finer grids around the best point, and their points per parameter.
    pub refine_rounds: usize,
    pub refine_points: usize,
    /// At most this many effects are added.
    pub max_effects: usize,
    /// After the first round, only this many of the previous round's best candidates are fitted again
    /// on top of the grown model (the others explained little on their own).
    pub later_candidates: usize,
    /// How much lower (better) the criterion must be for an effect to be supported.
    pub margin: f64,
    /// ... and the share of the current model's excess over the noise (held-out chi-square above its
    /// expected value) that it must remove. The residuals of a replay with contact are correlated in
    /// time (a small change of the grasp moves the whole pull), so chi-square differences are far larger
    /// than white noise would give; this keeps a flexible effect from winning on such structure.
    pub min_share: f64,
    /// Effects whose fitted values lie within this fraction of their search range of "no effect" are
    /// below what the search resolves (a replay through contact reacts to tiny changes), and are not
    /// supported.
    pub resolution: f64,
    /// ... and a supported effect differs from "no effect" by this many standard deviations.
    pub significance: f64,
    /// Held-out segments: the recording is cut into segments of this length (s) and every third is held out.
    pub segment: f64,
    /// Replays of the current model from initial states moved within their own uncertainty; their
    /// spread is the prediction's own uncertainty ([`Searcher::ensemble`]). Fewer than 2 turn it off.
    pub spread_replays: usize,
    /// ... and a supported effect gains this many standard deviations of those replays' held-out
    /// chi-square on top of `margin`. A candidate is the best of about a hundred hypotheses, each with
    /// that chance variation: the best lies about 2.5 of them below the typical one, the model it is
    /// compared with can lie 1 above, and 3 more ask for significance as `significance` does for the
    /// parameters.
    pub chance: f64,
    /// The best this many candidates of a round are also fitted with each of the other two thirds of
    /// the segments held out, and chosen between by the three held-out criteria together (0 keeps
    /// the one split). One split puts whatever its held-out segments contain (on another simulator's
    /// data, the pull's contact, which the two simulators model differently) in charge of the choice.
    pub cross_validated: usize,
    /// Fit each joint's effort calibration (offset and scale, [`sensor_calibration`]) to every
    /// hypothesis before scoring it.
    pub calibrate_efforts: bool,
    /// Fit the force channels' offsets as a nuisance too (a wrench estimate nobody tared); the
    /// force sensor's bias is then not searched, as no data can tell it from that offset.
    pub wrench_offset_nuisance: bool,
    /// The wrench is the robot's estimate from its joint torques (Baxter's endpoint state, and the
    /// model's): the force is then scored against the model's estimate from the efforts the robot
    /// measured ([`Replay::effort_to_force`]), so that the efforts' residual is not counted a second
    /// time in the force channels. False for a wrench from a force-torque sensor of its own.
    pub wrench_from_efforts: bool,
    /// Support an effect whose gain repeats on every fold whatever its share of the excess (see
    /// [`Searcher::supported_by`]).
    pub consistent_folds: bool,
}

impl Default for FitConfig {
    fn default() -> FitConfig {
        FitConfig {
            joints_per_effect: 2,
            grid: 9,
            grid_2d: 7,
            refine_rounds: 2,
            refine_points: 7,
            max_effects: 2,
            later_candidates: 8,
            margin: 10.0,
            min_share: 0.25,
            resolution: 0.02,
            significance: 3.0,
            segment: 1.0,
            spread_replays: 8,
            chance: 6.0,
            cross_validated: 3,
            calibrate_efforts: true,
            wrench_offset_nuisance: false,
            wrench_from_efforts: true,
            consistent_folds: true,
        }
    }
}

/// A fitted candidate.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub effect: EffectInstance,
    pub uncertainty: Vec<f64>,
    /// chi-square on the training and held-out samples, and the criterion.
    pub chi2_train: f64,
    pub chi2_held: f64,
    pub criterion: f64,
    /// Predicted measurements of the model with this candidate.
    pub predicted: Signals,
    /// Where it was cross-validated ([`FitConfig::cross_validated`]): the gain of the three held-out
    /// criteria together over the model's.
    pub cross_validated_gain: Option<f64>,
    /// ... and each fold's own gain (the main fold's first).
    pub fold_gains: Option<Vec<f64>>,
}

/// One model: the effects added so far, its prediction and its criterion.
#[derive(Clone, Debug)]
pub struct Model {
    pub effects: Vec<EffectInstance>,
    pub predicted: Signals,
    pub chi2_held: f64,
    pub criterion: f64,
}

#[derive(Clone, Debug)]
pub struct Search {
    /// Noise level per channel, estimated from the measurements.
    pub sigma: Vec<f64>,
    /// The final model's replay spread per channel (RMS over the samples, in the channel's units).
    pub spread: Vec<f64>,
    /// ... and per sample and channel (a variance), where replays measured it.
    pub spread_var: Option<Signals>,
    /// The final model's effort calibration ([`FitConfig::calibrate_efforts`]; empty when off).
    /// `baseline.predicted` and `model.predicted` have their own applied.
    pub calibration: Vec<Calibration>,
    /// Per round, the criterion's chance variation asked on top of the margin ([`FitConfig::chance`]),
    /// and the criterion of the model the round started from, weighed as the round weighs (each round
    /// counts its own model's replay spread as noise, so criteria compare within a round only).
    pub chance: Vec<f64>,
    pub start_criterion: Vec<f64>,
    pub held: Vec<bool>,
    pub baseline: Model,
    /// The nuisances fitted before the effects ([`Effect::nuisance`]), in the model after the
    /// baseline's effects and before the effects the rounds chose.
    pub nuisances: Vec<Candidate>,
    /// Each round's candidates, best first.
    pub rounds: Vec<Vec<Candidate>>,
    /// The final model (the baseline where no effect is supported).
    pub model: Model,
    pub rollouts: usize,
}

impl Search {
    /// Where the effects the rounds chose begin in `model.effects`.
    pub fn first_named(&self) -> usize {
        self.baseline.effects.len() + self.nuisances.len()
    }

    /// The effects the search added, each with the round that chose it (its index) and its fit there.
    pub fn chosen(&self) -> Vec<(usize, &Candidate)> {
        self.model.effects[self.first_named()..]
            .iter()
            .enumerate()
            .map(|(r, e)| (r, self.rounds[r].iter().find(|c| c.effect == *e).expect("a chosen effect comes from its round")))
            .collect()
    }
}

/// Replays of one model from starts moved within their uncertainty ([`Searcher::ensemble`]).
#[derive(Clone, Debug)]
pub struct Ensemble {
    /// Their variance `[sample][channel]`.
    pub var: Signals,
    /// The standard deviation of their held-out chi-square, and of their chi-square over all samples
    /// (the three folds' held-out sets together).
    pub chi2_sd: f64,
    pub chi2_sd_all: f64,
}

/// Per-channel noise from the measurements: the median absolute second difference (white noise of
/// standard deviation s has second differences of standard deviation s sqrt 6), with a floor per group.
pub fn noise_levels(replay: &Replay) -> Vec<f64> {
    const FLOOR: [f64; 5] = [2e-5, 2e-4, 5e-3, 2e-2, 2e-5];
    (0..replay.layout.len())
        .map(|c| {
            let x: Vec<f64> = replay.measured.iter().map(|s| s[c]).filter(|v| v.is_finite()).collect();
            let mut d: Vec<f64> = x.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).collect();
            if d.is_empty() {
                return FLOOR[replay.layout.group[c]];
            }
            d.sort_by(f64::total_cmp);
            (1.4826 * d[d.len() / 2] / 6f64.sqrt()).max(FLOOR[replay.layout.group[c]])
        })
        .collect()
}

/// The held-out samples: every third segment, starting at segment `fold` (0, 1 or 2).
pub fn held_out(t: &[f64], segment: f64, fold: i64) -> Vec<bool> {
    t.iter().map(|&x| ((x / segment).floor() as i64) % 3 == fold).collect()
}

/// The fold whose held-out segments every fit and criterion uses unless cross-validating.
pub const MAIN_FOLD: i64 = 2;

/// Residuals (in noise units) beyond this count linearly, not quadratically (Huber's loss).
pub const HUBER: f64 = 3.0;

/// The robust chi-square of a prediction over the samples where `mask == want`: squared residuals in
/// units of each channel's noise, linear beyond [`HUBER`]. A replay through contact has short, large
/// disagreements (a grasp that slips a little earlier or later, sticking friction that holds a
/// different stretch) which a model parameter cannot and should not explain; the linear tail keeps
/// them from steering the fit, while a missing effect, which shifts many samples, still dominates.
pub fn chi2(measured: &Signals, predicted: &Signals, sigma: &[f64], mask: &[bool], want: bool) -> f64 {
    robust_chi2(measured, predicted, |_, c| sigma[c], mask, want)
}

/// [`chi2`] with a standard deviation per sample and channel, `sigma(sample, channel)`.
fn robust_chi2(measured: &Signals, predicted: &Signals, sigma: impl Fn(usize, usize) -> f64, mask: &[bool], want: bool) -> f64 {
    let mut s = 0.0;
    for (i, (m, p)) in measured.iter().zip(predicted).enumerate() {
        if mask[i] != want {
            continue;
        }
        for c in 0..m.len() {
            let r = ((m[c] - p[c]) / sigma(i, c)).abs();
            if r.is_finite() {
                s += if r <= HUBER { r * r } else { 2.0 * HUBER * r - HUBER * HUBER };
            }
        }
    }
    s
}

/// One joint's effort sensor against the model: `reported = offset + scale * model's effort`.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub channel: usize,
    pub offset: f64,
    pub scale: f64,
}

/// Scales outside this range are not a sensor's calibration but a model that misses something.
const SCALE_RANGE: (f64, f64) = (0.8, 1.25);

/// Each arm joint's effort calibration, fitted by least squares on the samples where `held` is false.
/// A robot's effort sensors (series-elastic springs, motor currents) report in their own convention:
/// an offset and a scale a few percent off, per joint, that no physical effect of the model names and
/// that would otherwise dwarf what the effects change in the efforts. Where the model's effort barely
/// varies the scale is not determined and stays at 1.
///
/// `channels` picks the channel groups fitted. On a force channel only an offset is fitted (its
/// scale stays 1): the standing offset of a wrench nobody tared, as a nuisance instead of an effect.
pub fn sensor_calibration(
    replay: &Replay,
    predicted: &Signals,
    held: &[bool],
    channels: impl Fn(usize) -> bool,
) -> Vec<Calibration> {
    let mut out = Vec::new();
    for (c, g) in replay.layout.group.iter().enumerate() {
        if !channels(*g) {
            continue;
        }
        let pts: Vec<(f64, f64)> = replay
            .measured
            .iter()
            .zip(predicted)
            .zip(held)
            .filter(|(_, h)| !**h)
            .map(|((m, p), _)| (p[c], m[c]))
            .filter(|(p, m)| p.is_finite() && m.is_finite())
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let n = pts.len() as f64;
        let (mp, mm) = (pts.iter().map(|x| x.0).sum::<f64>() / n, pts.iter().map(|x| x.1).sum::<f64>() / n);
        let spp: f64 = pts.iter().map(|x| (x.0 - mp).powi(2)).sum();
        let spm: f64 = pts.iter().map(|x| (x.0 - mp) * (x.1 - mm)).sum();
        let sd = (spp / n).sqrt();
        let scale = if *g == EFFORT && sd > SCALE_NEEDS { (spm / spp).clamp(SCALE_RANGE.0, SCALE_RANGE.1) } else { 1.0 };
        out.push(Calibration { channel: c, offset: mm - scale * mp, scale });
    }
    out
}

/// An effort varying by less than this (N m, standard deviation) cannot determine a scale: ten times
/// a good effort sensor's noise.
const SCALE_NEEDS: f64 = 0.5;

/// The model's prediction of what the sensors report: simulated signals through the sensor effects.
fn through_sensors(replay: &Replay, sim: &Signals, effects: &[EffectInstance]) -> Signals {
    let sensors: Vec<(&EffectInstance, Box<dyn Effect>)> = effects.iter().map(|e| (e, e.effect())).collect();
    if sensors.is_empty() {
        return sim.clone();
    }
    sim.iter()
        .map(|v| {
            let mut s: Sample = replay.layout.unflatten(v);
            for (inst, e) in &sensors {
                e.apply_sensor(&inst.values, &mut s);
            }
            replay.layout.flatten(&s)
        })
        .collect()
}

/// Parameters of a model: the nominal ones with `effects` applied.
fn params_of(replay: &Replay, nominal: &Params<f32>, effects: &[EffectInstance]) -> anyhow::Result<Params<f32>> {
    let mut p = *nominal;
    for e in effects {
        e.apply(&replay.scene, replay.h, &mut p)?;
    }
    Ok(p)
}

/// Whether an effect only changes what the sensors report (then no simulation is needed to try it).
fn sensor_only(replay: &Replay, nominal: &Params<f32>, e: &dyn Effect) -> bool {
    let mut p = *nominal;
    let v: Vec<f64> = e.params().iter().map(|s| s.lower + 0.37 * (s.upper - s.lower)).collect();
    let dof = (e.scope() == Scope::ArmJoint).then_some(replay.scene.arm_dofs[0]);
    e.apply(&Ctx { scene: &replay.scene, physics_dt: replay.h }, dof, &v, &mut p);
    bytemuck::bytes_of(&p) == bytemuck::bytes_of(nominal)
}

struct Work {
    effect: Box<dyn Effect>,
    joint: Option<String>,
    sensor: bool,
    /// Points tried in the current grid and their training chi-square.
    grid: Vec<Vec<f64>>,
    scores: Vec<f64>,
    best: Vec<f64>,
    step: Vec<f64>,
}

impl Work {
    /// The model `base` plus this candidate at `values`.
    fn with(&self, base: &[EffectInstance], values: &[f64]) -> Vec<EffectInstance> {
        let mut all = base.to_vec();
        all.push(EffectInstance { name: self.effect.name().into(), joint: self.joint.clone(), values: values.to_vec() });
        all
    }
}

fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![0.5 * (lo + hi)];
    }
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

fn cartesian(axes: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for a in axes {
        out = out.iter().flat_map(|p| a.iter().map(move |x| [p.clone(), vec![*x]].concat())).collect();
    }
    out
}

pub struct Searcher<'a> {
    pub replay: &'a Replay,
    pub nominal: Params<f32>,
    pub cfg: FitConfig,
    pub sigma: Vec<f64>,
    pub held: Vec<bool>,
    pub rollouts: usize,
    /// The current model's replay spread `[sample][channel]` (a variance), added to the noise's, and the
    /// criterion's chance variation ([`FitConfig::chance`] standard deviations).
    spread: Option<Signals>,
    chance: f64,
    chance_all: f64,
    /// Parameters held at a value while fitting (by effect label), for the nested tests.
    fixed: Vec<(String, Vec<Option<f64>>)>,
    /// The round's replays by the hypothesis's parameters: the cross-validation's fits start from the
    /// round's own grids, and a well-determined parameter refines them to the same points.
    memo: std::collections::HashMap<Vec<u8>, Option<Signals>>,
    n_held: usize,
    /// [`Replay::effort_to_force`] where [`FitConfig::wrench_from_efforts`] and the effort calibration
    /// are on.
    effort_to_force: Option<Vec<Vec<[f64; 3]>>>,
    progress: &'a dyn Fn(&str),
}

impl<'a> Searcher<'a> {
    pub fn new(replay: &'a Replay, nominal: Params<f32>, cfg: FitConfig, progress: &'a dyn Fn(&str)) -> Searcher<'a> {
        let effort_to_force = (cfg.calibrate_efforts && cfg.wrench_from_efforts).then(|| replay.effort_to_force(&nominal));
        let mut s = Searcher {
            replay,
            nominal,
            cfg,
            sigma: noise_levels(replay),
            held: Vec::new(),
            rollouts: 0,
            spread: None,
            chance: 0.0,
            chance_all: 0.0,
            fixed: Vec::new(),
            memo: Default::default(),
            n_held: 0,
            effort_to_force,
            progress,
        };
        s.hold_out(MAIN_FOLD);
        s
    }

    /// The robust chi-square of a prediction on the training (`held == false`) or held-out samples,
    /// each sample's residual weighed by the noise and the current model's replay spread together.
    pub fn chi2(&self, predicted: &Signals, held: bool) -> f64 {
        self.chi2_with(predicted, &self.held, held, self.spread.as_ref())
    }

    fn chi2_with(&self, predicted: &Signals, mask: &[bool], want: bool, spread: Option<&Signals>) -> f64 {
        let sigma = |i: usize, c: usize| match spread {
            Some(v) => (self.sigma[c] * self.sigma[c] + v[i][c]).sqrt(),
            None => self.sigma[c],
        };
        if self.calibrates() {
            let cal = self.calibration(predicted);
            return robust_chi2(&self.replay.measured, &self.calibrated(predicted, &cal), sigma, mask, want);
        }
        robust_chi2(&self.replay.measured, predicted, sigma, mask, want)
    }

    /// A prediction as the fit scores it: with each joint's effort calibration fitted on the training
    /// samples where [`FitConfig::calibrate_efforts`] asks for it (then also the calibration).
    pub fn as_scored(&self, predicted: &Signals) -> (Signals, Vec<Calibration>) {
        if !self.calibrates() {
            return (predicted.clone(), Vec::new());
        }
        let cal = self.calibration(predicted);
        (self.calibrated(predicted, &cal), cal)
    }

    fn calibrates(&self) -> bool {
        self.cfg.calibrate_efforts || self.cfg.wrench_offset_nuisance
    }

    fn calibration(&self, predicted: &Signals) -> Vec<Calibration> {
        let efforts = sensor_calibration(self.replay, predicted, &self.held, |g| g == EFFORT && self.cfg.calibrate_efforts);
        if !self.cfg.wrench_offset_nuisance {
            return efforts;
        }
        // The force offsets are fitted to the force as it is scored.
        let coupled = self.calibrated(predicted, &efforts);
        let mut all = efforts;
        all.extend(sensor_calibration(self.replay, &coupled, &self.held, |g| g == FORCE));
        all
    }

    /// `predicted` as scored: each effort's calibration applied, the force as the model estimates it
    /// from the measured efforts (where [`FitConfig::wrench_from_efforts`]), then the force offsets.
    fn calibrated(&self, predicted: &Signals, cal: &[Calibration]) -> Signals {
        let group = &self.replay.layout.group;
        let mut out = predicted.clone();
        let tau: Vec<usize> = (0..group.len()).filter(|c| group[*c] == EFFORT).collect();
        let force: Vec<usize> = (0..group.len()).filter(|c| group[*c] == FORCE).collect();
        for (i, s) in out.iter_mut().enumerate() {
            for k in cal.iter().filter(|k| group[k.channel] == EFFORT) {
                s[k.channel] = k.offset + k.scale * s[k.channel];
            }
            // The force the model predicts from the efforts the robot measured, not from its own: the
            // wrench is a linear map of the efforts, so scored from the model's efforts it would
            // repeat their residual (weighed by the wrench's noise) and count it twice. What the
            // force then says beyond the efforts is its sensor's bias and noise.
            if let Some(map) = &self.effort_to_force {
                let measured = &self.replay.measured[i];
                if tau.iter().all(|&t| measured[t].is_finite()) {
                    for (f, &c) in force.iter().enumerate().take(3) {
                        s[c] += tau.iter().enumerate().map(|(j, &t)| map[i][j][f] * (measured[t] - predicted[i][t])).sum::<f64>();
                    }
                }
            }
            for k in cal.iter().filter(|k| group[k.channel] == FORCE) {
                s[k.channel] += k.offset;
            }
        }
        out
    }

    /// How uncertain the model's own prediction is: replays whose initial state is moved by its
    /// estimate's standard error (arm and drawer positions). While the pads hold the bar the replay is
    /// chaotic (the wrist's roll torque switches at the physics rate), and a start that differs by less
    /// than the sensor noise changes the wrist's velocity and effort there by several noise levels;
    /// elsewhere the replays agree. Their variance counts as noise in every chi-square of the round, so
    /// that the fit does not choose between hypotheses by where the chatter happens to fall; the spread
    /// of their held-out chi-square is how much a criterion moves by chance.
    pub fn ensemble(&mut self, effects: &[EffectInstance]) -> anyhow::Result<Option<Ensemble>> {
        // The replay starts from a line through the first 10 samples, read at the first: its standard
        // error is sqrt(1/10 + 4.5^2/82.5) = 0.59 of one sample's noise.
        const START_SE: f64 = 0.59;
        let k = self.cfg.spread_replays;
        if k < 2 {
            return Ok(None);
        }
        let p = params_of(self.replay, &self.nominal, effects)?;
        let scene = &self.replay.scene;
        let drawer = self.replay.layout.drawer.then(|| self.replay.layout.len() - 1);
        let states: Vec<State<f32>> = (0..k)
            .map(|r| {
                let mut s = *self.replay.initial();
                let mut draw = Draws::new(0, r as u32, 0, Stream::Diagnose);
                for (j, &dof) in scene.arm_dofs.iter().enumerate() {
                    s.q[dof] += (START_SE * self.sigma[j] * draw.normal() as f64) as f32;
                }
                if let Some(c) = drawer {
                    let d = &scene.tree.dofs[scene.drawer_dof];
                    let x = s.q[scene.drawer_dof] + (START_SE * self.sigma[c] * draw.normal() as f64) as f32;
                    s.q[scene.drawer_dof] = x.clamp(d.lower, d.upper);
                }
                s
            })
            .collect();
        self.rollouts += k;
        let sims: Vec<Signals> = self
            .replay
            .run_from(&vec![p; k], &states)
            .into_iter()
            .flatten()
            .map(|sim| through_sensors(self.replay, &sim, effects))
            .collect();
        if sims.len() < 2 {
            return Ok(None);
        }
        let n = sims.len() as f64;
        let var: Signals = (0..self.replay.samples())
            .map(|i| {
                (0..self.sigma.len())
                    .map(|c| {
                        let mu = sims.iter().map(|s| s[i][c]).sum::<f64>() / n;
                        let v = sims.iter().map(|s| (s[i][c] - mu).powi(2)).sum::<f64>() / (n - 1.0);
                        if v.is_finite() {
                            v
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        // The held-out chi-square of each replay, weighed as the round will weigh it.
        let sd = |chis: Vec<f64>| {
            let mu = chis.iter().sum::<f64>() / n;
            (chis.iter().map(|c| (c - mu).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        let all = vec![true; self.replay.samples()];
        let chi2_sd = sd(sims.iter().map(|sm| self.chi2_with(sm, &self.held, true, Some(&var))).collect());
        let chi2_sd_all = sd(sims.iter().map(|sm| self.chi2_with(sm, &all, true, Some(&var))).collect());
        Ok(Some(Ensemble { var, chi2_sd, chi2_sd_all }))
    }

    /// Replays of every hypothesis, each run once per round (see `memo`).
    fn simulate(&mut self, params: &[Params<f32>]) -> Vec<Option<Signals>> {
        let keys: Vec<Vec<u8>> = params.iter().map(|p| bytemuck::bytes_of(p).to_vec()).collect();
        let (mut new, mut batch) = (Vec::new(), Vec::new());
        for (k, p) in keys.iter().zip(params) {
            if !self.memo.contains_key(k) {
                self.memo.insert(k.clone(), None);
                new.push(k.clone());
                batch.push(*p);
            }
        }
        self.rollouts += batch.len();
        for (k, sim) in new.into_iter().zip(self.replay.run(&batch)) {
            self.memo.insert(k, sim);
        }
        keys.iter().map(|k| self.memo[k].clone()).collect()
    }

    /// The replay of each candidate at its values on top of `base`, in one batch; a sensor-only
    /// effect leaves the dynamics as they are, so it gets the base's simulation.
    fn simulate_each(
        &mut self,
        items: &[(&Work, &[f64])],
        base: &[EffectInstance],
        base_sim: &Signals,
    ) -> anyhow::Result<Vec<Option<Signals>>> {
        let mut batch = Vec::new();
        for (w, values) in items.iter().filter(|(w, _)| !w.sensor) {
            batch.push(params_of(self.replay, &self.nominal, &w.with(base, values))?);
        }
        let mut sims = self.simulate(&batch).into_iter();
        Ok(items.iter().map(|(w, _)| if w.sensor { Some(base_sim.clone()) } else { sims.next().unwrap() }).collect())
    }

    fn criterion(&self, chi2_held: f64, k: usize) -> f64 {
        chi2_held + k as f64 * (self.n_held as f64).ln()
    }

    pub fn model(&mut self, effects: &[EffectInstance]) -> anyhow::Result<Model> {
        self.try_model(effects)?.ok_or_else(|| anyhow::anyhow!("the solver failed replaying the model"))
    }

    /// [`Searcher::model`], `None` where the solver fails on it.
    fn try_model(&mut self, effects: &[EffectInstance]) -> anyhow::Result<Option<Model>> {
        let p = params_of(self.replay, &self.nominal, effects)?;
        let Some(sim) = self.simulate(&[p]).pop().flatten() else { return Ok(None) };
        let mut m = Model {
            effects: effects.to_vec(),
            predicted: through_sensors(self.replay, &sim, effects),
            chi2_held: 0.0,
            criterion: 0.0,
        };
        self.rescore(&mut m);
        Ok(Some(m))
    }

    /// The model's held-out chi-square and criterion under the current held-out samples and weights.
    fn rescore(&self, m: &mut Model) {
        m.chi2_held = self.chi2(&m.predicted, true);
        let k: usize = m.effects.iter().map(|e| e.values.len()).sum();
        m.criterion = self.criterion(m.chi2_held, k);
    }

    /// Joints ranked by how much of the current model's training chi-square sits in them.
    fn worst_joints(&self, model: &Model) -> Vec<String> {
        let n = self.replay.layout.joints;
        let mut score = vec![0.0; n];
        for (i, (m, p)) in self.replay.measured.iter().zip(&model.predicted).enumerate() {
            if self.held[i] {
                continue;
            }
            for (c, g) in self.replay.layout.group.iter().enumerate() {
                if *g < 3 {
                    let r = (m[c] - p[c]) / self.sigma[c];
                    if r.is_finite() {
                        score[c % n] += r * r;
                    }
                }
            }
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|a, b| score[*b].total_cmp(&score[*a]));
        let names: Vec<String> = self.replay.layout.names[..n].iter().map(|s| s.trim_start_matches("q.").to_string()).collect();
        order.into_iter().map(|k| names[k].clone()).collect()
    }

    /// One round: every candidate fitted on top of `base`, ranked by the criterion.
    pub fn round(&mut self, base: &Model, only: Option<&[String]>) -> anyhow::Result<Vec<Candidate>> {
        let joints = self.worst_joints(base);
        let mut work = Vec::new();
        // With the wrench's offset a nuisance, a sensor bias is that offset under another name.
        // A nuisance is fitted only when asked for by name (the stage before the rounds).
        let searched = |e: &dyn Effect| {
            e.searched()
                && (!e.nuisance() || only.is_some())
                && !(self.cfg.wrench_offset_nuisance && e.name() == "force_sensor_bias")
        };
        for e in library().into_iter().filter(|e| searched(e.as_ref())) {
            // A round told which candidates to fit takes their joints from their labels.
            let per_joint = if only.is_some() { joints.len() } else { self.cfg.joints_per_effect };
            let targets: Vec<Option<String>> = match e.scope() {
                Scope::Global => vec![None],
                Scope::ArmJoint => joints.iter().take(per_joint).map(|j| Some(j.clone())).collect(),
            };
            for joint in targets {
                if base.effects.iter().any(|b| b.name == e.name() && b.joint == joint) {
                    continue;
                }
                let label = EffectInstance { name: e.name().into(), joint: joint.clone(), values: Vec::new() }.label();
                if only.is_some_and(|o| !o.contains(&label)) {
                    continue;
                }
                let specs = e.params();
                let fixed = self.fixed_values(&label, specs.len());
                // The grid's density follows the parameters actually searched (the nested tests hold
                // some at "no effect").
                let free = fixed.iter().filter(|f| f.is_none()).count();
                let n = if free <= 1 { self.cfg.grid } else { self.cfg.grid_2d };
                let axes: Vec<Vec<f64>> = specs
                    .iter()
                    .zip(&fixed)
                    .map(|(s, f)| f.map(|v| vec![v]).unwrap_or_else(|| linspace(s.lower, s.upper, n)))
                    .collect();
                let step = specs
                    .iter()
                    .zip(&fixed)
                    .map(|(s, f)| if f.is_some() { 0.0 } else { (s.upper - s.lower) / (n - 1).max(1) as f64 })
                    .collect();
                let sensor = sensor_only(self.replay, &self.nominal, e.as_ref());
                let effect = super::effect::find(e.name()).expect("from the library");
                work.push(Work { effect, joint, sensor, grid: cartesian(&axes), scores: Vec::new(), best: Vec::new(), step });
            }
        }
        let base_params = params_of(self.replay, &self.nominal, &base.effects)?;
        let base_sim = {
            // The base model's simulation without its sensor effects, for the sensor-only candidates.
            let sim = self
                .simulate(&[base_params])
                .pop()
                .flatten()
                .ok_or_else(|| anyhow::anyhow!("the solver failed replaying the model"))?;
            sim
        };
        for pass in 0..=self.cfg.refine_rounds {
            (self.progress)(&format!(
                "round {}: grid {} of {}",
                self.rounds_done(base) + 1,
                pass + 1,
                self.cfg.refine_rounds + 1
            ));
            self.evaluate(&mut work, &base.effects, &base_params, &base_sim)?;
            if pass == self.cfg.refine_rounds {
                break;
            }
            for w in work.iter_mut() {
                let specs = w.effect.params();
                let r = self.cfg.refine_points;
                let free = w.step.iter().filter(|s| **s != 0.0).count();
                let axes: Vec<Vec<f64>> = specs
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        let (lo, hi) = ((w.best[k] - w.step[k]).max(s.lower), (w.best[k] + w.step[k]).min(s.upper));
                        if w.step[k] == 0.0 {
                            return vec![w.best[k]];
                        }
                        linspace(lo, hi, if free <= 1 { r } else { r.min(5) })
                    })
                    .collect();
                w.step = axes.iter().map(|a| if a.len() > 1 { a[1] - a[0] } else { 0.0 }).collect();
                w.grid = cartesian(&axes);
            }
        }
        // The optimum of a parabola through the best point and its neighbours, per parameter.
        let mut finals = Vec::new();
        for w in work.iter_mut() {
            let specs = w.effect.params();
            let mut opt = w.best.clone();
            let mut curv = vec![0.0; specs.len()];
            for k in 0..specs.len() {
                let line: Vec<(f64, f64)> = w
                    .grid
                    .iter()
                    .zip(&w.scores)
                    .filter(|(p, _)| (0..specs.len()).all(|m| m == k || (p[m] - w.best[m]).abs() < 1e-12))
                    .map(|(p, s)| (p[k], *s))
                    .collect();
                if let Some((x, a)) = parabola(&line, w.best[k]) {
                    opt[k] = x.clamp(specs[k].lower, specs[k].upper);
                    curv[k] = a;
                }
            }
            finals.push((opt, curv));
        }
        let mut out = Vec::new();
        let at_vertex: Vec<(&Work, &[f64])> = work.iter().zip(&finals).map(|(w, (opt, _))| (w, opt.as_slice())).collect();
        let mut sims = self.simulate_each(&at_vertex, &base.effects, &base_sim)?.into_iter();
        let n_train = self.held.iter().filter(|h| !**h).count().max(1) as f64;
        // The parabola's vertex is a guess from five points: where a replay through contact makes the
        // minimum sharper than a parabola (a grasp that only holds near the true value), the vertex
        // lands beside it. It is kept only where it fits the training data at least as well as the
        // best point simulated; otherwise that point is the estimate.
        let mut fitted = Vec::new();
        let mut retry = Vec::new();
        for (i, (w, (opt, curv))) in work.iter().zip(finals).enumerate() {
            let sim = sims.next().unwrap();
            let all = w.with(&base.effects, &opt);
            let score = sim.as_ref().map_or(f64::INFINITY, |sim| self.chi2(&through_sensors(self.replay, sim, &all), false));
            let best_score = w.scores.iter().copied().fold(f64::INFINITY, f64::min);
            if best_score < score && opt != w.best {
                retry.push(i);
                fitted.push((w.best.clone(), curv, None));
            } else {
                fitted.push((opt, curv, sim));
            }
        }
        let at_best: Vec<(&Work, &[f64])> = retry.iter().map(|&i| (&work[i], work[i].best.as_slice())).collect();
        for (&i, sim) in retry.iter().zip(self.simulate_each(&at_best, &base.effects, &base_sim)?) {
            fitted[i].2 = sim;
        }
        for (w, (opt, curv, sim)) in work.iter().zip(fitted) {
            let Some(sim) = sim else { continue };
            let all = w.with(&base.effects, &opt);
            let inst = all.last().unwrap().clone();
            let predicted = through_sensors(self.replay, &sim, &all);
            let chi2_train = self.chi2(&predicted, false);
            let chi2_held = self.chi2(&predicted, true);
            // chi2 rises by 1 at one standard deviation when the residuals are white with the assumed
            // noise; scaled up by the reduced chi-square where the model still misses something.
            // Residuals correlated in time carry fewer independent samples: the AR(1) factor
            // (1 + rho) / (1 - rho) of the lag-one autocorrelation widens the interval accordingly.
            let rho = lag_one(&self.replay.measured, &predicted, &self.sigma).clamp(0.0, 0.99);
            let reduced = (chi2_train / (n_train * self.sigma.len() as f64)).max(1.0) * (1.0 + rho) / (1.0 - rho);
            let uncertainty = curv.iter().map(|a| if *a > 0.0 { (reduced / a).sqrt() } else { f64::INFINITY }).collect();
            let k: usize = all.iter().map(|e| e.values.len()).sum();
            out.push(Candidate {
                effect: inst,
                uncertainty,
                chi2_train,
                chi2_held,
                criterion: self.criterion(chi2_held, k),
                predicted,
                cross_validated_gain: None,
                fold_gains: None,
            });
        }
        out.sort_by(|a, b| a.criterion.total_cmp(&b.criterion));
        Ok(out)
    }

    fn fixed_values(&self, label: &str, n: usize) -> Vec<Option<f64>> {
        self.fixed.iter().find(|(l, _)| l == label).map(|(_, v)| v.clone()).unwrap_or_else(|| vec![None; n])
    }

    /// Nested tests of a multi-parameter effect: each parameter in turn is held at "no effect", the
    /// others either kept at their joint fit or refitted, whichever predicts the held-out data better;
    /// where that costs less than the margin (after the criterion's saving of one parameter), the data
    /// do not determine the parameter and it stays at "no effect". Keeping the others matters where the
    /// training data are rough: a refit from a coarse grid can land beside the joint fit's value and
    /// make an irrelevant parameter look needed.
    fn prune(&mut self, base: &Model, b: Candidate) -> anyhow::Result<Candidate> {
        let e = b.effect.effect();
        let null = e.null();
        let mut best = b;
        let mut held: Vec<Option<f64>> = vec![None; null.len()];
        loop {
            let free: Vec<usize> = (0..null.len()).filter(|k| held[*k].is_none()).collect();
            if free.len() <= 1 {
                return Ok(best);
            }
            let mut pick: Option<(usize, Candidate)> = None;
            for &k in &free {
                let mut h = held.clone();
                h[k] = Some(null[k]);
                let label = best.effect.label();
                self.fixed = vec![(label.clone(), h)];
                let r = self.round(base, Some(std::slice::from_ref(&label)));
                self.fixed.clear();
                let refit = r?.into_iter().next();
                let kept = self.kept_at_null(base, &best, k)?;
                let Some(mut c) = [refit, kept].into_iter().flatten().min_by(|a, b| a.criterion.total_cmp(&b.criterion)) else {
                    continue;
                };
                let saved = (self.n_held as f64).ln() * (null.len() - free.len() + 1) as f64;
                c.criterion -= saved;
                for (i, u) in c.uncertainty.iter_mut().enumerate() {
                    if i == k || held[i].is_some() {
                        *u = f64::NAN;
                    }
                }
                if c.criterion <= best.criterion + self.cfg.margin && pick.as_ref().is_none_or(|(_, p)| c.criterion < p.criterion)
                {
                    pick = Some((k, c));
                }
            }
            match pick {
                Some((k, c)) => {
                    held[k] = Some(null[k]);
                    best = c;
                }
                None => return Ok(best),
            }
        }
    }

    /// `c` with its parameter `k` set to "no effect" and the others as fitted.
    fn kept_at_null(&mut self, base: &Model, c: &Candidate, k: usize) -> anyhow::Result<Option<Candidate>> {
        let mut effect = c.effect.clone();
        effect.values[k] = effect.effect().null()[k];
        let Some(m) = self.try_model(&[base.effects.clone(), vec![effect.clone()]].concat())? else { return Ok(None) };
        Ok(Some(Candidate {
            effect,
            uncertainty: c.uncertainty.clone(),
            chi2_train: self.chi2(&m.predicted, false),
            chi2_held: m.chi2_held,
            criterion: m.criterion,
            predicted: m.predicted,
            cross_validated_gain: None,
            fold_gains: None,
        }))
    }

    fn rounds_done(&self, base: &Model) -> usize {
        base.effects.len()
    }

    /// Scores every grid point of every candidate (one batch for all that need the simulator).
    fn evaluate(
        &mut self,
        work: &mut [Work],
        base: &[EffectInstance],
        base_params: &Params<f32>,
        base_sim: &Signals,
    ) -> anyhow::Result<()> {
        let mut batch = Vec::new();
        for w in work.iter() {
            if w.sensor {
                continue;
            }
            for point in &w.grid {
                let inst = EffectInstance { name: w.effect.name().into(), joint: w.joint.clone(), values: point.clone() };
                let mut p = *base_params;
                let dof = match &inst.joint {
                    Some(j) => Some(joint_dof(&self.replay.scene, j).map_err(|m| anyhow::anyhow!(m))?),
                    None => None,
                };
                w.effect.apply(&Ctx { scene: &self.replay.scene, physics_dt: self.replay.h }, dof, &inst.values, &mut p);
                batch.push(p);
            }
        }
        let mut sims = self.simulate(&batch).into_iter();
        for w in work.iter_mut() {
            w.scores.clear();
            for point in &w.grid {
                let sim = if w.sensor { Some(base_sim.clone()) } else { sims.next().unwrap() };
                let score = match sim {
                    None => f64::INFINITY,
                    Some(sim) => {
                        let pred = through_sensors(self.replay, &sim, &w.with(base, point));
                        self.chi2(&pred, false)
                    }
                };
                w.scores.push(score);
            }
            let i = (0..w.scores.len()).min_by(|a, b| w.scores[*a].total_cmp(&w.scores[*b])).unwrap_or(0);
            w.best = w.grid[i].clone();
        }
        Ok(())
    }

    /// Whether `c` is supported over `model`: the criterion falls by the margin and the round's chance
    /// variation, and by `min_share` of the model's excess over the noise.
    pub fn supported(&self, model: &Model, c: &Candidate) -> bool {
        let gain = model.criterion - c.criterion;
        self.supported_by(c, gain, self.excess(model), self.chance, None)
    }

    /// The model's held-out chi-square above what the noise alone gives.
    fn excess(&self, model: &Model) -> f64 {
        let expected = (self.n_held * self.sigma.len()) as f64;
        (model.chi2_held - expected).max(0.0)
    }

    /// [`Searcher::supported`] from a criterion `gain` over the model, the model's `excess` and the
    /// chance variation of the criterion, on whichever held-out samples they were measured.
    ///
    /// The share asked of the excess keeps a flexible effect from winning on whatever structure a
    /// replay through contact leaves; but a real robot also differs from any model in ways no
    /// candidate names (servo structure, sensor conventions), and then a real effect removes a small
    /// share of a large excess. So an effect whose gain repeats on each of the three folds' disjoint
    /// held-out segments (`fold_gains`, each above the margin and the round's chance variation) is
    /// supported whatever its share: structure that only chance put in one split does not repeat.
    fn supported_by(&self, c: &Candidate, gain: f64, excess: f64, chance: f64, fold_gains: Option<&[f64]>) -> bool {
        let e = c.effect.effect();
        let size = e
            .params()
            .iter()
            .zip(&c.effect.values)
            .zip(e.null())
            .map(|((p, v), n)| (v - n).abs() / (p.upper - p.lower))
            .fold(0.0, f64::max);
        let share = gain > self.cfg.min_share * excess;
        let repeats = self.cfg.consistent_folds
            && fold_gains.is_some_and(|g| g.len() == 3 && g.iter().all(|x| *x > self.cfg.margin + self.chance));
        gain > self.cfg.margin + chance && (share || repeats) && size > self.cfg.resolution && self.significant(c)
    }

    /// At least one of the candidate's parameters differs from "no effect" by `significance` standard
    /// deviations.
    fn significant(&self, c: &Candidate) -> bool {
        let null = c.effect.effect().null();
        c.effect.values.iter().zip(null).zip(&c.uncertainty).any(|((v, n), u)| (v - n).abs() > self.cfg.significance * u)
    }

    /// Sets the held-out samples to fold `fold`.
    fn hold_out(&mut self, fold: i64) {
        self.held = held_out(&self.replay.t, self.cfg.segment, fold);
        self.n_held = self.held.iter().filter(|h| **h).count().max(1);
    }

    /// The round's choice by cross-validation: the best `cross_validated` candidates of `ranked` are
    /// fitted again with each other fold held out; their three held-out criteria together, against
    /// the model's, decide. Returns the best supported one; records every gain in `ranked`.
    fn cross_validate(&mut self, model: &Model, ranked: &mut [Candidate]) -> anyhow::Result<Option<Candidate>> {
        let top = self.cfg.cross_validated.min(ranked.len());
        let labels: Vec<String> = ranked[..top].iter().map(|c| c.effect.label()).collect();
        let mut total: Vec<f64> = ranked[..top].iter().map(|c| c.criterion).collect();
        let mut per_fold: Vec<Vec<f64>> = ranked[..top].iter().map(|c| vec![model.criterion - c.criterion]).collect();
        let (mut base, mut excess) = (model.criterion, self.excess(model));
        let mut folds = Vec::new();
        for fold in (0..3).filter(|f| *f != MAIN_FOLD) {
            self.hold_out(fold);
            let mut m = model.clone();
            self.rescore(&mut m);
            base += m.criterion;
            excess += self.excess(&m);
            folds.push((m.criterion, self.round(&m, Some(&labels))));
        }
        self.hold_out(MAIN_FOLD);
        for (fold_base, r) in folds {
            let r = r?;
            for ((t, g), label) in total.iter_mut().zip(per_fold.iter_mut()).zip(&labels) {
                let c = r.iter().find(|c| c.effect.label() == *label).map_or(f64::INFINITY, |c| c.criterion);
                *t += c;
                g.push(fold_base - c);
            }
        }
        for ((c, t), g) in ranked.iter_mut().zip(&total).zip(&per_fold) {
            c.cross_validated_gain = Some(base - t);
            c.fold_gains = Some(g.clone());
        }
        let mut order: Vec<usize> = (0..top).collect();
        order.sort_by(|a, b| total[*a].total_cmp(&total[*b]));
        Ok(order
            .into_iter()
            .find(|i| self.supported_by(&ranked[*i], base - total[*i], excess, self.chance_all, Some(&per_fold[*i])))
            .map(|i| ranked[i].clone()))
    }

    /// The whole search: rounds until no candidate is supported or `max_effects` are in.
    pub fn run(&mut self, start: &[EffectInstance]) -> anyhow::Result<Search> {
        self.weigh_by(start)?;
        let baseline = self.model(start)?;
        let nuisances = self.nuisance_stage(&baseline)?;
        let mut model = with_fitted(&baseline, &nuisances);
        if !nuisances.is_empty() {
            self.weigh_by(&model.effects)?;
            self.rescore(&mut model);
        }
        // The model the rounds start from: the baseline's effects and the nuisances.
        let start = &model.effects.clone();
        let mut rounds = Vec::new();
        let (mut chance, mut start_criterion) = (Vec::new(), Vec::new());
        while model.effects.len() - start.len() < self.cfg.max_effects {
            // A new model: none of the last round's hypotheses comes again.
            self.memo.clear();
            // Every criterion a round compares is weighed by the spread of the model it starts from.
            if !rounds.is_empty() {
                self.weigh_by(&model.effects)?;
                self.rescore(&mut model);
            }
            chance.push(self.chance);
            start_criterion.push(model.criterion);
            // A sensor effect needs no simulation, so later rounds try every one whatever its rank
            // before: one that explained little beside a larger effect can be what remains after it.
            let mut only: Option<Vec<String>> = rounds.last().map(|r: &Vec<Candidate>| {
                r.iter()
                    .enumerate()
                    .filter(|(i, c)| {
                        *i <= self.cfg.later_candidates || sensor_only(self.replay, &self.nominal, c.effect.effect().as_ref())
                    })
                    .map(|(_, c)| c.effect.label())
                    .collect()
            });
            // Where the residual sits moves once an effect is in the model (a delay's lag at the
            // shoulders hid a damping at the elbow, whose joint the first round never searched), so
            // the per-joint candidates at the new model's worst joints come again whatever their rank.
            if let Some(o) = only.as_mut() {
                for joint in self.worst_joints(&model).into_iter().take(self.cfg.joints_per_effect) {
                    for e in library().into_iter().filter(|e| e.searched() && matches!(e.scope(), Scope::ArmJoint)) {
                        let label =
                            EffectInstance { name: e.name().into(), joint: Some(joint.clone()), values: Vec::new() }.label();
                        if !o.contains(&label) {
                            o.push(label);
                        }
                    }
                }
            }
            let mut ranked = self.round(&model, only.as_deref())?;
            let best = if self.cfg.cross_validated > 0 {
                self.cross_validate(&model, &mut ranked)?
            } else {
                ranked.iter().find(|c| self.supported(&model, c)).cloned()
            };
            rounds.push(ranked);
            let Some(b) = best else { break };
            let label = b.effect.label();
            let pruned = if b.effect.values.len() > 1 { self.prune(&model, b.clone())? } else { b.clone() };
            // What the nested tests leave must still be supported on its own (a cabinet offset whose
            // along-the-bar part alone remains is not).
            let gain = model.criterion - pruned.criterion;
            if pruned.effect.values != b.effect.values
                && !self.supported_by(&pruned, gain, self.excess(&model), self.chance, b.fold_gains.as_deref())
            {
                break;
            }
            let b = Candidate { cross_validated_gain: b.cross_validated_gain, fold_gains: b.fold_gains.clone(), ..pruned };
            if let Some(c) = rounds.last_mut().and_then(|r| r.iter_mut().find(|c| c.effect.label() == label)) {
                *c = b.clone();
            }
            let mut effects = model.effects.clone();
            effects.push(b.effect.clone());
            model = Model { effects, predicted: b.predicted, chi2_held: b.chi2_held, criterion: b.criterion };
        }
        self.backfit(start, &mut model, &mut rounds)?;
        // The replay spread of the final model, for the report (the last round was weighed by it
        // unless the search stopped at `max_effects`).
        let last = if rounds.len() == model.effects.len() - start.len() { self.ensemble(&model.effects)? } else { None };
        let var = last.as_ref().map(|e| &e.var).or(self.spread.as_ref());
        let spread = match var {
            Some(v) => {
                (0..self.sigma.len()).map(|c| (v.iter().map(|s| s[c]).sum::<f64>() / v.len().max(1) as f64).sqrt()).collect()
            }
            None => vec![0.0; self.sigma.len()],
        };
        let spread_var = var.cloned();
        // The report shows what the fit scored: each model's prediction with its own calibration.
        let mut baseline = baseline;
        baseline.predicted = self.as_scored(&baseline.predicted).0;
        let (predicted, calibration) = self.as_scored(&model.predicted);
        model.predicted = predicted;
        Ok(Search {
            calibration,
            sigma: self.sigma.clone(),
            spread,
            spread_var,
            chance,
            start_criterion,
            held: self.held.clone(),
            baseline,
            nuisances,
            rounds,
            model,
            rollouts: self.rollouts,
        })
    }

    /// Fits each nuisance ([`Effect::nuisance`]) on top of `base`, in library order, and keeps those
    /// whose held-out criterion falls by the margin and the criterion's chance variation, at a value
    /// `significance` standard deviations from none. No share of the excess is asked: a nuisance
    /// absorbs part of a mismatch, which is what it is for.
    fn nuisance_stage(&mut self, base: &Model) -> anyhow::Result<Vec<Candidate>> {
        let mut kept: Vec<Candidate> = Vec::new();
        for e in library().into_iter().filter(|e| e.searched() && e.nuisance()) {
            let model = with_fitted(base, &kept);
            let label = EffectInstance { name: e.name().into(), joint: None, values: Vec::new() }.label();
            let Some(c) = self.round(&model, Some(std::slice::from_ref(&label)))?.into_iter().next() else { continue };
            let gain = model.criterion - c.criterion;
            (self.progress)(&format!("nuisance {label}: {:?}, criterion gain {gain:.1}", c.effect.values));
            if gain > self.cfg.margin + self.chance && self.significant(&c) {
                kept.push(c);
            }
        }
        Ok(kept)
    }

    /// Each effect chosen before the last was fitted without the ones chosen after it, and took on
    /// what they explain where the two overlap (a drawer friction fitted before the actuator's delay
    /// absorbs part of the delay's lag in the pull). Once the search ends, each such effect is fitted
    /// again with all the others in the model, and the refit kept where it predicts the held-out data
    /// better. Only one-parameter effects: the nested tests of a multi-parameter one have settled
    /// which of its parameters the data determine, and a refit of all would undo them.
    fn backfit(&mut self, start: &[EffectInstance], model: &mut Model, rounds: &mut [Vec<Candidate>]) -> anyhow::Result<()> {
        let added = model.effects.len() - start.len();
        for r in 0..added.saturating_sub(1) {
            let k = start.len() + r;
            if model.effects[k].values.len() != 1 {
                continue;
            }
            let label = model.effects[k].label();
            let others: Vec<EffectInstance> =
                model.effects.iter().enumerate().filter(|(i, _)| *i != k).map(|(_, e)| e.clone()).collect();
            let Some(base) = self.try_model(&others)? else { continue };
            let Some(c) = self.round(&base, Some(std::slice::from_ref(&label)))?.into_iter().next() else { continue };
            if c.criterion >= model.criterion {
                continue;
            }
            let mut effects = model.effects.clone();
            effects[k] = c.effect.clone();
            let Some(m) = self.try_model(&effects)? else { continue };
            if let Some(chosen) = rounds[r].iter_mut().find(|x| x.effect.label() == label) {
                chosen.effect = c.effect.clone();
                chosen.uncertainty = c.uncertainty.clone();
            }
            *model = m;
        }
        Ok(())
    }

    /// Weighs the coming round by the ensemble of the model `effects`.
    fn weigh_by(&mut self, effects: &[EffectInstance]) -> anyhow::Result<()> {
        let e = self.ensemble(effects)?;
        self.chance = e.as_ref().map_or(0.0, |e| self.cfg.chance * e.chi2_sd);
        self.chance_all = e.as_ref().map_or(0.0, |e| self.cfg.chance * e.chi2_sd_all);
        self.spread = e.map(|e| e.var);
        Ok(())
    }
}

/// `base` with `fitted` added in order, scored as the last of them was.
fn with_fitted(base: &Model, fitted: &[Candidate]) -> Model {
    let mut model = base.clone();
    if let Some(last) = fitted.last() {
        model.effects.extend(fitted.iter().map(|c| c.effect.clone()));
        model.predicted = last.predicted.clone();
        (model.chi2_held, model.criterion) = (last.chi2_held, last.criterion);
    }
    model
}

/// Which parameters of a fitted candidate the data do not determine: one standard deviation wider than
/// a quarter of the parameter's search range.
pub fn unidentified(c: &Candidate) -> Vec<bool> {
    c.effect.effect().params().iter().zip(&c.uncertainty).map(|(p, u)| !(*u <= 0.25 * (p.upper - p.lower))).collect()
}

/// Lag-one autocorrelation of the normalised residuals, pooled over channels.
fn lag_one(measured: &Signals, predicted: &Signals, sigma: &[f64]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for c in 0..sigma.len() {
        let r: Vec<f64> =
            measured.iter().zip(predicted).map(|(m, p)| (m[c] - p[c]) / sigma[c]).filter(|x| x.is_finite()).collect();
        let mean = r.iter().sum::<f64>() / r.len().max(1) as f64;
        for w in r.windows(2) {
            num += (w[0] - mean) * (w[1] - mean);
        }
        den += r.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Least-squares parabola `a (x - x0)^2 + c` through the points nearest `best`; `(x0, a)` if it opens
/// upwards.
fn parabola(points: &[(f64, f64)], best: f64) -> Option<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|(_, s)| s.is_finite()).collect();
    p.sort_by(|a, b| (a.0 - best).abs().total_cmp(&(b.0 - best).abs()));
    p.truncate(5);
    if p.len() < 3 {
        return None;
    }
    // Fit s = A x^2 + B x + C in coordinates centred on `best`.
    let mut m = [[0.0f64; 4]; 3];
    for (x, s) in &p {
        let u = x - best;
        let row = [u * u, u, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            m[i][3] += row[i] * s;
        }
    }
    // Gaussian elimination.
    for i in 0..3 {
        let piv = (i..3).max_by(|a, b| m[*a][i].abs().total_cmp(&m[*b][i].abs()))?;
        m.swap(i, piv);
        if m[i][i].abs() < 1e-300 {
            return None;
        }
        let pivot = m[i];
        for (r, row) in m.iter_mut().enumerate() {
            if r != i {
                let f = row[i] / pivot[i];
                for c in i..4 {
                    row[c] -= f * pivot[c];
                }
            }
        }
    }
    let (a, b) = (m[0][3] / m[0][0], m[1][3] / m[1][1]);
    if !(a > 0.0) {
        return None;
    }
    let span = p.iter().map(|(x, _)| (x - best).abs()).fold(0.0, f64::max);
    let x0 = (-b / (2.0 * a)).clamp(-span, span);
    Some((best + x0, a))
}
