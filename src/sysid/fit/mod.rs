//! Fitting candidate effects on the batched simulator and choosing among them. Every value of every
//! candidate's parameters is one environment of one batch: a coarse grid over the bounds, then finer
//! grids around the best, then a parabola through the last grid for the optimum and its uncertainty.
//! Candidates are compared on held-out time segments (never used in the fit) by an information
//! criterion, `chi2_held + k ln(n_held)`: a candidate is supported only if it beats the current model by
//! `margin` and by the criterion's own chance variation (the replay is chaotic while the pads hold the
//! bar; [`Searcher::ensemble`]). The best few of a round are fitted again with each of the three folds
//! of segments held out, and the three criteria together choose. A second effect is looked for by
//! adding the winner to the model and searching again.

//!
//! The stages, one file each: [`calibration`] (the sensors' own offsets and scales, fitted to every
//! hypothesis), [`nuisances`] (the robot's servo and sensor properties, fitted before the effects),
//! [`search`] (the rounds: grids, refinement, nested tests), [`support`] (when a candidate is
//! supported, and the cross-validation that chooses among the best) and [`backfit`] (earlier effects
//! refitted beside the later ones).

mod backfit;
mod calibration;
mod nuisances;
mod search;
mod support;

pub use calibration::{sensor_calibration, Calibration};

use super::effect::{Ctx, Effect, Sample, Scope};
use super::reality::EffectInstance;
use super::replay::{Replay, Signals};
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
    /// Choose the wrench's convention from the data before the search
    /// ([`crate::sysid::conventions`]); off where the user named it (then `wrench_from_efforts` and
    /// `wrench_offset_nuisance` say it).
    pub find_conventions: bool,
    /// The channel groups scored ([`crate::sysid::replay::GROUPS`] indices); `None`: every group
    /// the recording measured.
    pub channels: Option<Vec<usize>>,
    /// A sensor group (efforts, force) whose final residual, in noise units, exceeds this many times
    /// the largest of the joint groups' is a convention nobody modelled: it is stated as unexplained
    /// and the search runs again without it ([`crate::sysid::conventions::unexplained`]).
    pub unknown_ratio: f64,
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
            find_conventions: true,
            channels: None,
            unknown_ratio: 10.0,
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

/// Huber's loss of a residual `r` in noise units: quadratic up to [`HUBER`], linear beyond.
fn huber(r: f64) -> f64 {
    if r <= HUBER {
        r * r
    } else {
        2.0 * HUBER * r - HUBER * HUBER
    }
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
                s += huber(r);
            }
        }
    }
    s
}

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

    /// The held-out robust chi-square of `predicted`, as scored (calibrations applied), over the
    /// channels of channel group `group` alone, and how many measured values entered it.
    pub fn group_chi2(&self, predicted: &Signals, group: usize) -> (f64, usize) {
        self.group_chi2_where(predicted, group, &vec![true; self.held.len()])
    }

    /// [`Searcher::group_chi2`] over the held-out samples where `keep` is true.
    pub fn group_chi2_where(&self, predicted: &Signals, group: usize, keep: &[bool]) -> (f64, usize) {
        let (scored, _) = self.as_scored(predicted);
        let (mut s, mut n) = (0.0, 0usize);
        for (i, (m, p)) in self.replay.measured.iter().zip(&scored).enumerate() {
            if !self.held[i] || !keep[i] {
                continue;
            }
            for (c, g) in self.replay.layout.group.iter().enumerate() {
                let r = ((m[c] - p[c]) / self.sigma[c]).abs();
                if *g == group && r.is_finite() {
                    s += huber(r);
                    n += 1;
                }
            }
        }
        (s, n)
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

    fn criterion(&self, chi2_held: f64, k: usize) -> f64 {
        chi2_held + k as f64 * (self.n_held as f64).ln()
    }

    pub fn model(&mut self, effects: &[EffectInstance]) -> anyhow::Result<Model> {
        self.try_model(effects)?.ok_or_else(|| anyhow::anyhow!("the solver failed replaying the model"))
    }

    /// [`Searcher::model`], `None` where the solver fails on it.
    pub fn try_model(&mut self, effects: &[EffectInstance]) -> anyhow::Result<Option<Model>> {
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

    /// How much the held-out criterion of the model `effects` moves by chance, as the rounds ask of a
    /// candidate on top of the margin ([`FitConfig::chance`] standard deviations of the replays from
    /// moved starts); 0 where the ensemble is off.
    pub fn chance_of(&mut self, effects: &[EffectInstance]) -> anyhow::Result<f64> {
        Ok(self.ensemble(effects)?.map_or(0.0, |e| self.cfg.chance * e.chi2_sd))
    }

    /// [`Searcher::try_model`] for several models, simulated in one batch.
    pub fn try_models(&mut self, sets: &[Vec<EffectInstance>]) -> anyhow::Result<Vec<Option<Model>>> {
        let params = sets.iter().map(|e| params_of(self.replay, &self.nominal, e)).collect::<anyhow::Result<Vec<_>>>()?;
        let sims = self.simulate(&params);
        Ok(sets
            .iter()
            .zip(sims)
            .map(|(effects, sim)| {
                sim.map(|sim| {
                    let predicted = through_sensors(self.replay, &sim, effects);
                    let mut m = Model { effects: effects.clone(), predicted, chi2_held: 0.0, criterion: 0.0 };
                    self.rescore(&mut m);
                    m
                })
            })
            .collect())
    }

    /// The model's held-out chi-square and criterion under the current held-out samples and weights.
    fn rescore(&self, m: &mut Model) {
        m.chi2_held = self.chi2(&m.predicted, true);
        let k: usize = m.effects.iter().map(|e| e.values.len()).sum();
        m.criterion = self.criterion(m.chi2_held, k);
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
