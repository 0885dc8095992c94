//! The Twin module (the paper's Fig. 2): an observer of the twin loop. At every step of the twin
//! simulator, the measured force and robot state go through the Twin-Net; when the measured abstract
//! state and the simulated one disagree for long enough to rule out noise and the arm's lag behind the
//! twin, a [`Correction`] changes the twin's parameters so that the two agree, and the policy, still
//! running in the twin, plans again from the corrected world.
//!
//! The correction here is the paper's, the cabinet's position along the approach axis, but searched
//! for rather than stepped ([`CabinetPosition`]): where the real gripper touched the cabinet and the
//! simulated one did not, the twin's cabinet is placed where the touch was felt; where the simulated
//! gripper holds the handle and the real one closed on air, the cabinet is moved to where the handle
//! may still be. Every piece of evidence narrows a [`CabinetEstimate`] of where the cabinet can stand,
//! which the report gives per episode; when the corrections' budget is spent with none confirmed, or
//! nothing is left to try, the module hands the policy the nominal model for good.
//!
//! The Twin-Net learned touch on the simulator; a robot that lags, accelerates and senses otherwise can
//! make it read a touch in free space. So the module acts only on evidence the robot itself gives
//! (the rules, one function each, in [`rules`]):
//! - the approach to the start pose is free space: there it calibrates the force's bias and noise, and
//!   how sure the net is of a touch where there is none ([`Calibration`]);
//! - a touch the twin lacks is believed only with a force change above that calibrated noise;
//! - a grasp the robot lacks is believed from the gripper's own report (Baxter's end-effector state
//!   says when a closed gripper missed) where there is one;
//! - a placement by touch must be confirmed by the next contact: once the corrected twin touches, the
//!   robot must feel it within `confirm_within`, or it is undone; a search step after a grasp of air
//!   is confirmed only by a grasp.
//!
//! Every reading the module doubted is kept with the reason ([`Doubt`]).

pub mod cabinet;
pub mod estimate;
pub mod rules;

pub use cabinet::CabinetPosition;
pub use estimate::{CabinetEstimate, EstimateReport, Evidence};

use super::condensed::{Condenser, Measured, CONDENSED_DIM, HISTORY};
use super::config::ModuleConfig;
use super::net::TwinNet;
use super::observer::{Observer, Phase, Sample};
use super::sim::TwinSim;
use crate::task::abstract_state::AbstractState;
use rules::{touching, Act, Confirmation, Kind, MissSource, Pending, Release, Run, Verdict};
use serde::Serialize;

/// A sustained disagreement between the robot and its twin.
#[derive(Clone, Debug, Serialize)]
pub struct Mismatch {
    /// Loop time and the twin's step when the module decided.
    pub t: f64,
    pub sim_step: usize,
    pub measured: AbstractState,
    pub simulated: AbstractState,
    pub probabilities: [f32; 3],
    /// The real arm's joint positions then (rad, arm order): where the touch was, or was not, felt.
    pub measured_q: Vec<f64>,
    /// The force the robot felt beyond the twin's own estimate (N, robot base frame), over the run of
    /// touches that made the module decide: the push of the contact the twin lacks.
    pub force_change: [f64; 3],
}

/// One parameter's change.
#[derive(Clone, Debug, Serialize)]
pub struct Change {
    pub parameter: String,
    pub before: f64,
    pub after: f64,
    /// How the new value was found.
    pub how: String,
}

/// A model change that can explain a mismatch. `correct` changes `twin` (parameters, then a replan)
/// and says what it changed, or returns `None` when this correction does not explain the mismatch;
/// `undo` takes the latest change back (the next contact did not confirm it) and replans; `gripped`
/// hears that the robot holds the handle with the twin as it is; `give_up` restores the nominal model
/// and replans; `estimate` reports what the correction believes.
pub trait Correction: Send {
    fn name(&self) -> &'static str;
    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>>;
    fn undo(&mut self, change: &Change, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()>;
    fn gripped(&mut self, _t: f64, _twin: &TwinSim) {}
    fn give_up(&mut self, _m: &Mismatch, _twin: &mut TwinSim) -> anyhow::Result<()> {
        Ok(())
    }
    fn estimate(&self, _twin: &TwinSim, _gave_up: Option<String>) -> Option<EstimateReport> {
        None
    }
}

/// One correction as logged, and what became of it.
#[derive(Clone, Debug, Serialize)]
pub struct CorrectionRecord {
    pub mismatch: Mismatch,
    pub correction: String,
    pub change: Change,
    /// When the next contact confirmed it (loop time, s).
    pub confirmed_at: Option<f64>,
    /// When it was taken back, and why.
    pub undone_at: Option<f64>,
    pub undone_because: Option<String>,
}

/// The Twin-Net's reading at one twin step, beside the twin's own state and the force evidence.
#[derive(Clone, Debug, Serialize)]
pub struct Reading {
    pub t: f64,
    pub sim_step: usize,
    pub measured: AbstractState,
    pub simulated: AbstractState,
    pub probabilities: [f32; 3],
    /// The measured force minus the calibrated bias and minus the twin's own estimate, its norm (N):
    /// what the robot feels that the twin does not; and whether it passed the calibrated threshold.
    pub force_change: f64,
    pub force_evidence: bool,
}

/// A disagreement the net reported and the module did not believe: the first reading of a run of
/// doubted readings, the force threshold then, how many readings the run had, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Doubt {
    #[serde(flatten)]
    pub first: Reading,
    pub threshold: f64,
    pub readings: usize,
    pub why: String,
}

/// What the free-space approach to the start pose measured: the force's bias and noise with the arm at
/// rest, and how the Twin-Net reads free space on this robot.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Calibration {
    /// Wrench messages averaged: those with the arm at rest (every joint slower than
    /// `REST_SPEED`), or, if it never rested, all of the approach's.
    pub samples: usize,
    pub at_rest: bool,
    /// Mean force (N, robot base frame) minus the twin's own estimate at its start pose: subtracted
    /// from every later reading.
    pub force_bias: [f64; 3],
    /// Standard deviation per axis (N).
    pub force_std: [f64; 3],
    /// The force change a touch must show (N): `evidence_sigmas` times the noise's norm, and at least
    /// `min_touch_force`.
    pub touch_threshold: f64,
    /// Twin-Net readings made in free space, the largest probability it gave a touch there, and the
    /// share of them it would have called a touch with the configured confidence.
    pub net_readings: usize,
    pub net_free_space_max_touch: f64,
    pub net_free_space_touch_share: f64,
}

/// The arm counts as at rest when no joint moves faster than this (rad/s): well above Baxter's velocity
/// noise (5 mrad/s), well below the approach's 0.3 rad/s.
const REST_SPEED: f64 = 0.03;

#[derive(Default)]
struct Accumulator {
    n: usize,
    sum: [f64; 3],
    sum_sq: [f64; 3],
}

impl Accumulator {
    fn add(&mut self, f: &[f64; 3]) {
        self.n += 1;
        for i in 0..3 {
            self.sum[i] += f[i];
            self.sum_sq[i] += f[i] * f[i];
        }
    }

    fn mean_std(&self) -> ([f64; 3], [f64; 3]) {
        let n = self.n.max(1) as f64;
        let mean = self.sum.map(|s| s / n);
        let std = [0, 1, 2].map(|i| (self.sum_sq[i] / n - mean[i] * mean[i]).max(0.0).sqrt() * (n / (n - 1.0).max(1.0)).sqrt());
        (mean, std)
    }
}

/// Where the module reads the gripper's opening.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum GripperSource {
    EndEffectorState,
    FingerJoint,
}

/// What one twin step's reading gives the rules.
struct Step {
    reading: Reading,
    /// The net gives its reading at least the configured confidence.
    sure: bool,
    felt_beyond_twin: [f64; 3],
    /// A contact at all, shared with the twin or not (the force from the rest reading above the
    /// calibrated threshold): confirms a correction, and its end releases the contact that made one.
    felt: bool,
    /// The gripper says it grips under a closing command.
    gripping: bool,
    /// The gripper state's own `missed` and `gripping`, as it reported them.
    flags: Option<(bool, bool)>,
    source: GripperSource,
}

pub struct TwinModule {
    net: TwinNet,
    condenser: Condenser,
    cfg: ModuleConfig,
    corrections: Vec<Box<dyn Correction>>,
    finger_joint: String,
    control_dt: f64,
    history: Vec<[f32; CONDENSED_DIM]>,
    last_step: Option<usize>,
    /// Loop time of the last free-space reading (the twin does not step during the approach).
    last_approach_reading: f64,
    /// The current run of believed readings of a disagreement.
    run: Run,
    /// The force beyond the twin's estimate summed over the run's believed touches: their mean is
    /// the push the search must explain (one reading at the impact carries the arm's jolt too).
    run_force: ([f64; 3], usize),
    settle: usize,
    /// Once the twin has opened its drawer this far, the task is done and nothing is corrected: the
    /// replan of a correction would close the twin's drawer while the real one stands open.
    done_opening: f64,
    free_space: Accumulator,
    at_rest: Accumulator,
    free_space_touch: Vec<f32>,
    /// The twin's estimated force at its start pose (N): what its own estimate reads in free space at
    /// rest, so that only what the robot feels beyond the twin counts as a change.
    twin_rest_force: [f64; 3],
    pub calibration: Option<Calibration>,
    pending: Option<Pending>,
    release: Release,
    /// Readings in a row in which the robot held the bar.
    holding: rules::Streak,
    /// The gripper's state has set `gripping` or `missed` at least once this session: a robot whose
    /// gripper never does (a stand-in that reports only the opening) leaves a miss to the net.
    gripper_flags_seen: bool,
    /// The real arm's pose at the first reading of the current run of force-backed touches the twin
    /// lacks: where the touch was first believed. By the time the run is long enough to act on, the
    /// arm, following the twin on, has pressed further into the cabinet.
    touch_onset_q: Option<Vec<f64>>,
    open_doubt: Option<Doubt>,
    /// Why the module handed back the nominal model (no correction after that).
    pub gave_up: Option<String>,
    pub log: Vec<CorrectionRecord>,
    pub readings: Vec<Reading>,
    pub doubts: Vec<Doubt>,
}

impl TwinModule {
    /// The module with the paper's correction (the cabinet's position) for `twin`.
    pub fn new(net: TwinNet, cfg: &ModuleConfig, twin: &TwinSim) -> TwinModule {
        let correction = CabinetPosition::new(cfg, twin);
        TwinModule::with_corrections(net, cfg, twin, vec![Box::new(correction)])
    }

    pub fn with_corrections(
        net: TwinNet,
        cfg: &ModuleConfig,
        twin: &TwinSim,
        corrections: Vec<Box<dyn Correction>>,
    ) -> TwinModule {
        let scene = twin.env.scene.clone();
        let finger_joint = cfg.finger_joint.clone().unwrap_or_else(|| scene.tree.dofs[scene.gripper_dof].name.clone());
        TwinModule {
            net,
            condenser: Condenser::new(scene, &twin.params()),
            cfg: cfg.clone(),
            corrections,
            finger_joint,
            control_dt: twin.control_dt(),
            history: Vec::with_capacity(2 * HISTORY),
            last_step: None,
            last_approach_reading: f64::NEG_INFINITY,
            run: Run::default(),
            run_force: ([0.0; 3], 0),
            settle: 0,
            done_opening: twin.env.task.success_opening,
            free_space: Accumulator::default(),
            at_rest: Accumulator::default(),
            free_space_touch: Vec::new(),
            twin_rest_force: [0.0; 3],
            calibration: None,
            pending: None,
            release: Release::default(),
            holding: rules::Streak::default(),
            gripper_flags_seen: false,
            touch_onset_q: None,
            open_doubt: None,
            gave_up: None,
            log: Vec::new(),
            readings: Vec::new(),
            doubts: Vec::new(),
        }
    }

    /// Where the module believes the cabinet stands, with what the evidence still allows.
    pub fn estimate(&self, twin: &TwinSim) -> Option<EstimateReport> {
        self.corrections.iter().find_map(|c| c.estimate(twin, self.gave_up.clone()))
    }

    fn end_run(&mut self) {
        self.run = Run::default();
        self.run_force = ([0.0; 3], 0);
        self.touch_onset_q = None;
    }

    /// The gripper's opening (fraction of the stroke, 0 closed) from Baxter's end-effector state, or
    /// from a finger joint in the joint states where the robot has no such topic.
    fn gripper_opening(&self, sample: &Sample) -> anyhow::Result<(f64, GripperSource)> {
        if let Some(g) = sample.gripper {
            return Ok(((g.position_percent / 100.0).clamp(0.0, 1.0), GripperSource::EndEffectorState));
        }
        let joints = sample.joints.expect("checked by the caller");
        match joints.names.iter().position(|n| *n == self.finger_joint) {
            Some(i) => Ok((self.condenser.gripper_fraction(joints.position[i]), GripperSource::FingerJoint)),
            None => anyhow::bail!(
                "the Twin module needs the gripper's opening: no gripper state has arrived (Baxter's \
                 /robot/end_effector/<side>_gripper/state) and the joint states lack the finger joint '{}'; \
                 start the gripper's state topic, or set [twin.module] finger_joint to the name the robot uses",
                self.finger_joint
            ),
        }
    }

    fn condense(&self, sample: &Sample, opening: f64, bias: [f64; 3]) -> [f32; CONDENSED_DIM] {
        let w = sample.wrench.expect("checked by the caller");
        let force = [0, 1, 2].map(|i| w.force[i] - bias[i]);
        self.condenser.condense(&Measured {
            force,
            arm_q: sample.measured_q,
            arm_qd: sample.measured_qd,
            gripper_opening: opening,
            gripper_command: sample.gripper_percent / 100.0,
        })
    }

    fn push(&mut self, o: [f32; CONDENSED_DIM]) {
        self.history.push(o);
        if self.history.len() > HISTORY {
            self.history.remove(0);
        }
    }

    /// Free space, before the policy: collect the force and the net's readings.
    fn observe_free_space(&mut self, sample: &Sample) -> anyhow::Result<()> {
        let resting = sample.measured_qd.iter().all(|v| v.abs() < REST_SPEED);
        for f in sample.arrived {
            if let super::robot::Feedback::Wrench(w) = f {
                self.free_space.add(&w.force);
                if resting {
                    self.at_rest.add(&w.force);
                }
            }
        }
        let e = &sample.simulated.estimated_wrench;
        self.twin_rest_force = [e[0], e[1], e[2]];
        if sample.t - self.last_approach_reading < self.control_dt - 1e-9 {
            return Ok(());
        }
        // The gripper's state may come slower than the joint states (the emulator's at 10 Hz): read
        // once it has come; the policy phase requires it.
        let Ok((opening, _)) = self.gripper_opening(sample) else { return Ok(()) };
        self.last_approach_reading = sample.t;
        // The bias is not known yet: the running mean stands in for it.
        let (mean, _) = self.free_space.mean_std();
        let o = self.condense(sample, opening, [0, 1, 2].map(|i| mean[i] - self.twin_rest_force[i]));
        self.push(o);
        if self.history.len() == HISTORY {
            let (_, p) = self.net.classify(&self.history)?;
            self.free_space_touch.push(1.0 - p[AbstractState::NotGrasping.index()]);
        }
        Ok(())
    }

    fn calibrate(&mut self) -> Calibration {
        // At rest the force is the sensor's bias and noise alone; the approach's motion adds the arm's
        // inertia, which the comparison with the twin's own estimate removes later.
        let at_rest = self.at_rest.n >= 20;
        let acc = if at_rest { &self.at_rest } else { &self.free_space };
        let (mean, force_std) = acc.mean_std();
        let force_bias = [0, 1, 2].map(|i| mean[i] - self.twin_rest_force[i]);
        let noise = force_std.iter().map(|s| s * s).sum::<f64>().sqrt();
        let n = self.free_space_touch.len();
        Calibration {
            samples: acc.n,
            at_rest,
            force_bias,
            force_std,
            touch_threshold: (self.cfg.evidence_sigmas * noise).max(self.cfg.min_touch_force),
            net_readings: n,
            net_free_space_max_touch: self.free_space_touch.iter().copied().fold(0.0f32, f32::max) as f64,
            net_free_space_touch_share: self.free_space_touch.iter().filter(|&&p| p as f64 >= self.cfg.confidence).count() as f64
                / n.max(1) as f64,
        }
    }

    fn doubt(&mut self, r: &Reading, threshold: f64, why: &str) {
        match &mut self.open_doubt {
            Some(d) if d.why == why && d.first.measured == r.measured && d.first.simulated == r.simulated => d.readings += 1,
            _ => {
                self.close_doubt();
                self.open_doubt = Some(Doubt { first: r.clone(), threshold, readings: 1, why: why.to_string() });
            }
        }
    }

    fn close_doubt(&mut self) {
        if let Some(d) = self.open_doubt.take() {
            self.doubts.push(d);
        }
    }

    /// Rule 1, the reading: one per twin step, through the Twin-Net, with the force the robot feels
    /// beyond the twin and whether it is a touch.
    fn read(&mut self, sample: &Sample) -> anyhow::Result<Step> {
        let sim = sample.simulated;
        let wrench = sample.wrench.expect("checked by the caller");
        let cal = self.calibration.clone().expect("calibrated before the policy's first step");
        let (opening, source) = self.gripper_opening(sample)?;
        let o = self.condense(sample, opening, cal.force_bias);
        self.push(o);
        let (felt_beyond_twin, force_change) = rules::felt_beyond_twin(&wrench.force, &cal.force_bias, &sim.estimated_wrench);
        let (_, contact_force) = rules::felt_beyond_twin(&wrench.force, &cal.force_bias, &self.twin_rest_force);
        let (measured, probabilities) = self.net.classify(&self.history)?;
        let reading = Reading {
            t: sample.t,
            sim_step: sim.step,
            measured,
            simulated: sim.abstract_state,
            probabilities,
            force_change,
            force_evidence: force_change > cal.touch_threshold,
        };
        self.readings.push(reading.clone());
        self.gripper_flags_seen |= sample.gripper.is_some_and(|g| g.gripping || g.missed);
        Ok(Step {
            sure: probabilities[measured.index()] as f64 >= self.cfg.confidence,
            felt_beyond_twin,
            felt: contact_force > cal.touch_threshold,
            gripping: sample.gripper.is_some_and(|g| g.gripping) && sample.gripper_percent < 50.0,
            flags: sample.gripper.map(|g| (g.missed, g.gripping)),
            source,
            reading,
        })
    }

    /// Rule 2, a grasp: the robot holding the bar with the twin as it is places the handle near the
    /// twin's, and confirms a search step or a regrasp.
    fn note_grasp(&mut self, s: &Step, twin: &TwinSim) -> bool {
        let holds = rules::held(s.gripping, s.sure, s.reading.measured, s.reading.simulated);
        let held = self.holding.step(holds) >= self.cfg.persistence_missed_touch;
        if held && self.gave_up.is_none() {
            for c in self.corrections.iter_mut() {
                c.gripped(s.reading.t, twin);
            }
        }
        held
    }

    /// Rule 3, the confirmation of the pending correction (see [`rules::confirmation`]); a refuted one
    /// is undone.
    fn confirm(&mut self, s: &Step, held: bool, twin: &mut TwinSim) -> anyhow::Result<()> {
        let Some(p) = self.pending.as_mut() else { return Ok(()) };
        // The corrected twin's contact is confirmed by anything that says the robot touches too: a
        // force, the gripper gripping, or the net reading a touch (with a gripper that reports only
        // its opening, a held bar shows no force until the pull).
        let net_touch = touching(s.reading.measured) && s.sure;
        let felt = s.felt || s.gripping || net_touch;
        let t = s.reading.t;
        match rules::confirmation(p, t, touching(s.reading.simulated), felt, held, self.cfg.confirm_within) {
            Confirmation::Waiting => Ok(()),
            Confirmation::Confirmed => {
                self.log[p.record].confirmed_at = Some(t);
                self.pending = None;
                Ok(())
            }
            Confirmation::Refuted { twin_touched_at } => {
                let record = p.record;
                self.pending = None;
                let why = format!(
                    "the corrected twin touched the cabinet at {twin_touched_at:.2} s and the robot felt nothing (no force change above {:.1} N, no grip) for {:.1} s",
                    self.calibration.as_ref().map_or(f64::NAN, |c| c.touch_threshold),
                    self.cfg.confirm_within
                );
                let rec = &self.log[record];
                let (change, mismatch) = (rec.change.clone(), rec.mismatch.clone());
                if let Some(c) = self.corrections.iter_mut().find(|c| c.name() == rec.correction) {
                    c.undo(&change, &mismatch, twin)?;
                }
                let rec = &mut self.log[record];
                rec.undone_at = Some(t);
                rec.undone_because = Some(why);
                self.settle = self.cfg.settle_steps;
                self.history.clear();
                Ok(())
            }
        }
    }

    /// Rule 4, the verdicts on a touch the twin lacks and a grasp the robot lacks, with the doubts.
    fn judge(&mut self, s: &Step) -> (Verdict, Verdict) {
        let r = &s.reading;
        let threshold = self.calibration.as_ref().map_or(f64::NAN, |c| c.touch_threshold);
        let answered = !self.release.released || self.pending.as_ref().is_some_and(|p| p.kind == Kind::Touch);
        let touch = rules::touch_verdict(s.sure, r.measured, r.simulated, r.force_evidence, answered);
        let source = match (s.source, s.flags) {
            (GripperSource::EndEffectorState, Some((missed, gripping))) if self.gripper_flags_seen => {
                MissSource::Flags { missed, gripping }
            }
            _ => MissSource::Net {
                gripper_settled: rules::gripper_settled(&self.history.iter().map(|h| h[6]).collect::<Vec<_>>()),
            },
        };
        let miss = rules::miss_verdict(s.sure, r.measured, r.simulated, source);
        let reading = r.clone();
        match (&touch, &miss) {
            (Verdict::Doubted(why), _) | (_, Verdict::Doubted(why)) => self.doubt(&reading, threshold, why),
            // (A believed touch may yet find no placement, below: such a run is one doubt.)
            (Verdict::Believed, _) => {}
            _ => self.close_doubt(),
        }
        (touch, miss)
    }

    /// Rule 5, the run: believed readings in a row (one lapse allowed), and for a touch, where it began
    /// and the mean force it pushed with.
    fn track_run(&mut self, s: &Step, touch: &Verdict, miss: &Verdict, measured_q: &[f64]) -> usize {
        let early_touch = *touch == Verdict::Believed;
        let believed = early_touch || *miss == Verdict::Believed;
        let n = self.run.step(believed);
        if n == 0 {
            self.end_run();
        }
        if early_touch {
            self.touch_onset_q.get_or_insert_with(|| measured_q.to_vec());
            let (sum, k) = &mut self.run_force;
            (0..3).for_each(|i| sum[i] += s.felt_beyond_twin[i]);
            *k += 1;
        } else if believed {
            self.touch_onset_q = None;
        }
        n
    }

    /// Rule 6, acting on a disagreement that is due (see [`rules::act`]): a correction, or the nominal
    /// model back for good.
    fn act(&mut self, s: &Step, decision: Act, missed: bool, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        let r = &s.reading;
        let early_touch = !missed;
        let mismatch = Mismatch {
            t: r.t,
            sim_step: r.sim_step,
            // Where the gripper reported the miss, that is the robot's state, whatever the net read.
            measured: if missed { AbstractState::NotGrasping } else { r.measured },
            simulated: r.simulated,
            probabilities: r.probabilities,
            measured_q: match (&self.touch_onset_q, early_touch) {
                (Some(q), true) => q.clone(),
                _ => sample.measured_q.to_vec(),
            },
            force_change: match self.run_force {
                (sum, n) if n > 0 => sum.map(|f| f / n as f64),
                _ => s.felt_beyond_twin,
            },
        };
        match decision {
            Act::Wait | Act::LeaveToConfirmation => {}
            Act::GiveUp => self.give_up(&mismatch, twin, "the corrections' budget is spent with none confirmed")?,
            Act::Correct => {
                let mut corrected = false;
                for c in self.corrections.iter_mut() {
                    if let Some(change) = c.correct(&mismatch, twin)? {
                        corrected = true;
                        let kind = match (touching(mismatch.measured), change.after == change.before) {
                            (true, _) => Kind::Touch,
                            (false, true) => Kind::Regrasp,
                            (false, false) => Kind::Probe,
                        };
                        self.log.push(CorrectionRecord {
                            mismatch: mismatch.clone(),
                            correction: c.name().into(),
                            change,
                            confirmed_at: None,
                            undone_at: None,
                            undone_because: None,
                        });
                        self.pending = Some(Pending { record: self.log.len() - 1, kind, twin_touched_at: None });
                        self.settle = self.cfg.settle_steps;
                        self.release.after_correction(kind == Kind::Touch);
                        break;
                    }
                }
                if !corrected && early_touch {
                    self.doubt(r, self.calibration.as_ref().map_or(f64::NAN, |c| c.touch_threshold), rules::NO_PLACEMENT);
                } else if !corrected && missed {
                    self.give_up(&mismatch, twin, "a grasp of air, and the evidence allows the handle nowhere farther")?;
                }
            }
        }
        self.end_run();
        Ok(())
    }

    /// The nominal model back, for good: every correction still in force is undone, the policy plans
    /// again from the nominal twin, and the module corrects nothing more this episode.
    fn give_up(&mut self, m: &Mismatch, twin: &mut TwinSim, why: &str) -> anyhow::Result<()> {
        for c in self.corrections.iter_mut() {
            c.give_up(m, twin)?;
        }
        for rec in self.log.iter_mut().filter(|r| r.undone_at.is_none()) {
            rec.undone_at = Some(m.t);
            rec.undone_because = Some(format!("handed back the nominal model: {why}"));
        }
        self.gave_up = Some(format!("at {:.2} s: {why}", m.t));
        self.pending = None;
        self.settle = self.cfg.settle_steps;
        self.history.clear();
        Ok(())
    }

    /// The measured (Twin-Net) and simulated abstract states over time (0 not grasping, 1 grasping, 2
    /// pulling back), with a mark at each correction and each undo.
    pub fn readings_plot(&self) -> crate::io::plot::LinePlot {
        use crate::io::plot::{palette, LinePlot, Series};
        let mut p = LinePlot::new(
            "Abstract states: robot (Twin-Net) and twin",
            "time (s)",
            "state (0 not grasping, 1 grasping, 2 pulling)",
        );
        let measured = self.readings.iter().map(|r| (r.t, r.measured.index() as f64 + 0.05)).collect();
        let simulated = self.readings.iter().map(|r| (r.t, r.simulated.index() as f64 - 0.05)).collect();
        p.series.push(Series::new("robot (Twin-Net)", measured, palette(0)));
        p.series.push(Series::new("twin", simulated, palette(1)));
        let marks = self.log.iter().map(|c| (c.mismatch.t, 2.5)).collect();
        p.series.push(Series { label: "correction".into(), points: marks, color: palette(3), markers: true });
        let undone = self.log.iter().filter_map(|c| c.undone_at).map(|t| (t, 2.3)).collect::<Vec<_>>();
        if !undone.is_empty() {
            p.series.push(Series { label: "undone".into(), points: undone, color: palette(4), markers: true });
        }
        let doubted = self.doubts.iter().map(|d| (d.first.t, 2.1)).collect::<Vec<_>>();
        if !doubted.is_empty() {
            p.series.push(Series { label: "doubted".into(), points: doubted, color: palette(2), markers: true });
        }
        p
    }

    /// `readings` as CSV.
    pub fn readings_csv(&self) -> String {
        let mut s = String::from(
            "t,sim_step,measured,simulated,p_not_grasping,p_grasping,p_pulling_back,force_change_n,force_evidence\n",
        );
        for r in &self.readings {
            s += &format!(
                "{:.4},{},{},{},{:.4},{:.4},{:.4},{:.3},{}\n",
                r.t,
                r.sim_step,
                r.measured.name(),
                r.simulated.name(),
                r.probabilities[0],
                r.probabilities[1],
                r.probabilities[2],
                r.force_change,
                r.force_evidence
            );
        }
        s
    }
}

impl Observer for TwinModule {
    /// The rules in their order; each is a function of its own.
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        let (Some(_), Some(_)) = (sample.joints, sample.wrench) else { return Ok(()) };
        if sample.phase == Phase::Approach {
            return self.observe_free_space(sample);
        }
        if self.calibration.is_none() {
            self.calibration = Some(self.calibrate());
            self.history.clear();
        }
        let sim = sample.simulated;
        if !rules::new_twin_step(self.last_step, sim.step) {
            return Ok(());
        }
        self.last_step = Some(sim.step);
        let s = self.read(sample)?;
        self.release.step(s.felt || s.gripping);
        let held = self.note_grasp(&s, twin);
        self.confirm(&s, held, twin)?;
        if self.settle > 0 || self.history.len() < HISTORY {
            self.settle = self.settle.saturating_sub(1);
            self.end_run();
            return Ok(());
        }
        let (touch, miss) = self.judge(&s);
        let run = self.track_run(&s, &touch, &miss, sample.measured_q);
        let early_touch = touch == Verdict::Believed;
        let believed = early_touch || miss == Verdict::Believed;
        let needed = rules::persistence(early_touch, self.cfg.persistence, self.cfg.persistence_missed_touch);
        let touch_pending = self.pending.as_ref().is_some_and(|p| p.kind == Kind::Touch);
        let decision = rules::act(
            run,
            needed,
            sim.opening >= self.done_opening,
            self.gave_up.is_some(),
            !early_touch && touch_pending,
            self.log.len(),
            self.cfg.max_corrections,
        );
        if !believed || decision == Act::Wait {
            return Ok(());
        }
        self.act(&s, decision, !early_touch, sample, twin)
    }

    fn end(&mut self, _arrived: &[super::robot::Feedback]) -> anyhow::Result<()> {
        self.close_doubt();
        Ok(())
    }
}
