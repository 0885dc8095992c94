//! The Twin module (the paper's Fig. 2): an observer of the twin loop. At every step of the twin
//! simulator, the measured force and robot state go through the Twin-Net; when the measured abstract
//! state and the simulated one disagree for long enough to rule out noise and the arm's lag behind the
//! twin, a [`Correction`] changes the twin's parameters so that the two agree, and the policy, still
//! running in the twin, plans again from the corrected world.
//!
//! The correction here is the paper's, the cabinet's position along the approach axis, but estimated
//! rather than stepped: where the real gripper touched the cabinet and the simulated one did not, the
//! twin's cabinet is moved toward the robot until the simulated gripper touches it too (a line search
//! with the solver's own narrow phase), which puts it where the touch was felt; where the simulated
//! gripper holds the handle and the real one closed on air, the handle is farther than believed, and
//! the cabinet is moved `probe` away so that the next approach meets the real handle by touch.
//!
//! The Twin-Net learned touch on the simulator; a robot that lags, accelerates and senses otherwise can
//! make it read a touch in free space. So the module acts only on evidence the robot itself gives:
//! - the approach to the start pose is free space: there it calibrates the force's bias and noise, and
//!   how sure the net is of a touch where there is none ([`Calibration`]);
//! - a touch the twin lacks is believed only with a force change above that calibrated noise;
//! - a grasp the robot lacks is believed from the gripper's own report (Baxter's end-effector state
//!   says when a closed gripper missed) where there is one;
//! - a correction must be confirmed by the next contact: once the corrected twin touches, the robot
//!   must feel it (a force change, or the gripper gripping) within `confirm_within`, or the correction
//!   is undone.
//!
//! Every reading the module doubted is kept with the reason ([`Doubt`]).

use super::condensed::{Condenser, Measured, CONDENSED_DIM, HISTORY};
use super::config::{ModuleConfig, ReplanFrom};
use super::net::TwinNet;
use super::observer::{Observer, Phase, Sample};
use super::sim::TwinSim;
use crate::physics::contacts::slot_geometry;
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::step::base_transform;
use crate::physics::Params;
use crate::task::abstract_state::AbstractState;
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
/// `undo` takes the latest change back (the next contact did not confirm it) and replans.
pub trait Correction: Send {
    fn name(&self) -> &'static str;
    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>>;
    fn undo(&mut self, change: &Change, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()>;
}

/// Change of the measured gripper opening between the two halves of the window (fraction of the
/// stroke) below which the gripper counts as settled: three standard deviations of that difference
/// under Baxter's position noise (0.5 mm on a 20.8 mm stroke, four readings per half).
const GRIPPER_SETTLED: f32 = 0.05;

fn touching(s: AbstractState) -> bool {
    s != AbstractState::NotGrasping
}

/// The cabinet's position along the approach axis (world x, positive toward the robot).
pub struct CabinetPosition {
    cfg: ModuleConfig,
    nominal_x: f32,
    /// A touch has placed the cabinet: a grasp missed after that is retried where it is, not searched
    /// for again (it slipped; the cabinet did not move). One entry per change, so that an undo
    /// restores what was believed before it.
    placed_by_touch: Vec<bool>,
}

impl CabinetPosition {
    pub fn new(cfg: &ModuleConfig, twin: &TwinSim) -> CabinetPosition {
        CabinetPosition { cfg: cfg.clone(), nominal_x: twin.params().cabinet_base[0], placed_by_touch: vec![false] }
    }

    /// The smallest move of the cabinet toward the robot, up to `limit`, at which some gripper shape
    /// touches it with the arm at `arm` (the real arm's pose: the twin's runs ahead of it by the
    /// arm's tracking lag), preferring a contact that can push the way the robot felt (`felt`, N,
    /// robot base frame; zero: any contact).
    ///
    /// The felt force must lie in that contact's friction cone: a contact pushes along its normal and
    /// at most `friction` times as much sideways (the largest friction the twin's training admits).
    /// Without this the search takes whichever shape comes first: a finger pad that grazes the
    /// model's handle (thicker than the real one) from above touches at a millimetre's move, while
    /// the robot was pushed back by the drawer's front centimetres closer. Where no contact fits (an
    /// impact, whose force the estimate from joint torques mixes with the arm's own deceleration),
    /// the first contact whose push along its normal is itself a touch (`min_touch_force`) places
    /// the cabinet; a force with no such part (along the bar, say) places nothing.
    fn first_touch(&self, twin: &TwinSim, p: &Params<f32>, arm: &[f64], felt: &[f64; 3], limit: f32) -> Option<Touch> {
        let scene = &twin.env.scene;
        let mut q = twin.state().q;
        for (i, &d) in scene.arm_dofs.iter().enumerate() {
            q[d] = arm[i] as f32;
        }
        let felt_norm = felt.iter().map(|f| f * f).sum::<f64>().sqrt();
        // The real contact's friction is known only as well as the policy was trained over it: the
        // widest cone the task's randomization admits at the module's significance
        // (`evidence_sigmas`). The twin itself runs without randomization, so `enabled` is not read.
        let dr = &twin.env.task.randomization.cabinet_friction;
        let spread = (1.0 + dr.mean + self.cfg.evidence_sigmas * dr.std).max(1.0);
        let cone = 1.0 / (1.0 + (p.contact.friction as f64 * spread).powi(2)).sqrt();
        let step = self.cfg.search_step as f32;
        let n = (limit / step).floor() as usize;
        // A contact is judged where it begins, one search step deep at most: further in, the normal
        // of a shape sunk into another turns with the depth, until almost any push fits some
        // placement centimetres past the real one.
        let mut began = vec![false; scene.slots.len()];
        let mut first = None;
        for s in (1..=n).map(|k| k as f32 * step) {
            let mut moved = *p;
            moved.cabinet_base[0] += s;
            let roots = [base_transform(&moved.robot_base), base_transform(&moved.cabinet_base)];
            let mut kin = Kinematics::default();
            forward_kinematics(&scene.tree, &roots, &q, &mut kin);
            for (slot, began) in began.iter_mut().enumerate() {
                let c = slot_geometry(scene, &moved, &kin, slot);
                if *began || c.distance > 0.0 {
                    continue;
                }
                *began = true;
                // The normal points from the cabinet into the gripper: the push on the robot, in the
                // base frame the wrench is reported in.
                let normal = roots[0].rot.tmul_vec(c.normal);
                let along = felt[0] * normal.x as f64 + felt[1] * normal.y as f64 + felt[2] * normal.z as f64;
                if felt_norm == 0.0 || along >= cone * felt_norm {
                    return Some(Touch { shift: s, fits_felt: true });
                }
                if along >= self.cfg.min_touch_force {
                    first.get_or_insert(Touch { shift: s, fits_felt: false });
                }
            }
        }
        first
    }
}

/// Where [`CabinetPosition::first_touch`] placed the cabinet, and whether by a contact that can push
/// the way the robot felt.
struct Touch {
    shift: f32,
    fits_felt: bool,
}

impl Correction for CabinetPosition {
    fn name(&self) -> &'static str {
        "cabinet_position"
    }

    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>> {
        let mut p = twin.params();
        let before = p.cabinet_base[0];
        let (lo, hi) = (self.nominal_x - self.cfg.max_shift as f32, self.nominal_x + self.cfg.max_shift as f32);
        let placed = *self.placed_by_touch.last().unwrap_or(&false);
        let (after, how) = match (touching(m.measured), touching(m.simulated)) {
            (true, false) => match self.first_touch(twin, &p, &m.measured_q, &m.force_change, hi - before) {
                Some(Touch { shift, fits_felt }) => {
                    self.placed_by_touch.push(true);
                    let by =
                        if fits_felt { "" } else { "; the felt force fits no contact's friction cone: by the first that pushes" };
                    (
                        before + shift,
                        format!("moved toward the robot until the twin's gripper touches it ({:.1} mm{by})", 1e3 * shift),
                    )
                }
                None => return Ok(None),
            },
            (false, true) if placed => {
                self.placed_by_touch.push(true);
                (before, "the grasp slipped where the cabinet was felt: grasp again".to_string())
            }
            (false, true) => {
                let after = (before - self.cfg.probe as f32).max(lo);
                if after >= before {
                    return Ok(None);
                }
                self.placed_by_touch.push(false);
                (after, "the real gripper closed on air: moved away to look for the handle by touch".to_string())
            }
            // Grasping against pulling: the drawer moves otherwise than modelled, not the cabinet.
            _ => return Ok(None),
        };
        p.cabinet_base[0] = after;
        twin.set_params(&p)?;
        self.replan(m, twin)?;
        Ok(Some(Change { parameter: "cabinet_base.x".into(), before: before as f64, after: after as f64, how }))
    }

    fn undo(&mut self, change: &Change, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()> {
        let mut p = twin.params();
        p.cabinet_base[0] = change.before as f32;
        twin.set_params(&p)?;
        if self.placed_by_touch.len() > 1 {
            self.placed_by_touch.pop();
        }
        self.replan(m, twin)
    }
}

impl CabinetPosition {
    fn replan(&self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()> {
        match self.cfg.replan_from {
            ReplanFrom::RealPose => twin.replan(Some(&m.measured_q)),
            ReplanFrom::StartPose => {
                let start = twin.start_pose();
                twin.replan(Some(&start))
            }
        }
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

/// Readings without force or grip after a correction before a new touch may count: a replan takes the
/// twin off the cabinet at once, while the real arm, behind it, goes on pressing for a while; that press
/// is the contact already answered, not a new one. A tenth of a second at the twin's rate.
const RELEASE_STEPS: usize = 6;

/// A correction waiting for the next contact to confirm it.
struct Pending {
    record: usize,
    /// The correction put the cabinet where a touch was felt: until the corrected twin touches it, a
    /// touch the twin lacks is that same contact, the real arm behind the twin still pressing, not news.
    placed_by_touch: bool,
    /// When the corrected twin first touched the cabinet.
    twin_touched_at: Option<f64>,
}

/// Where the module reads the gripper's opening.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum GripperSource {
    EndEffectorState,
    FingerJoint,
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
    /// Believed readings in the current run of a disagreement, and whether the run has had its one
    /// reading that was not believed: under a hard contact the net's reading can flicker for one
    /// step (a sure touch, an unsure one, a sure one again), which is not the end of the touch.
    disagree: usize,
    lapsed: bool,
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
    /// Readings in a row without force evidence or grip, and whether the contact that caused the
    /// latest correction has ended since.
    contact_free: usize,
    released: bool,
    /// The gripper's state has set `gripping` or `missed` at least once this session: a robot whose
    /// gripper never does (a stand-in that reports only the opening) leaves a miss to the net.
    gripper_flags_seen: bool,
    /// The real arm's pose at the first reading of the current run of force-backed touches the twin
    /// lacks: where the touch was first believed. By the time the run is long enough to act on, the
    /// arm, following the twin on, has pressed further into the cabinet.
    touch_onset_q: Option<Vec<f64>>,
    open_doubt: Option<Doubt>,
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
            disagree: 0,
            lapsed: false,
            run_force: ([0.0; 3], 0),
            settle: 0,
            done_opening: twin.env.task.success_opening,
            free_space: Accumulator::default(),
            at_rest: Accumulator::default(),
            free_space_touch: Vec::new(),
            twin_rest_force: [0.0; 3],
            calibration: None,
            pending: None,
            contact_free: 0,
            released: true,
            gripper_flags_seen: false,
            touch_onset_q: None,
            open_doubt: None,
            log: Vec::new(),
            readings: Vec::new(),
            doubts: Vec::new(),
        }
    }

    fn end_run(&mut self) {
        self.disagree = 0;
        self.lapsed = false;
        self.run_force = ([0.0; 3], 0);
        self.touch_onset_q = None;
    }

    /// How many steps a disagreement must last: a touch the twin does not have is felt at once; a
    /// grasp the robot does not have may be the arm lagging behind the twin.
    fn persistence(&self, measured: AbstractState, simulated: AbstractState) -> usize {
        if touching(measured) && !touching(simulated) {
            self.cfg.persistence
        } else {
            self.cfg.persistence_missed_touch
        }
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

    /// The next contact after a correction: what the corrected twin touches, the robot must feel (a
    /// force change above the calibrated noise, or its gripper gripping) within `confirm_within`.
    /// Right after a replan from the start pose the twin touches nothing, so the press that caused
    /// the correction cannot confirm it.
    fn check_pending(&mut self, sample: &Sample, twin: &mut TwinSim, felt: bool) -> anyhow::Result<()> {
        let Some(p) = self.pending.as_mut() else { return Ok(()) };
        if !touching(sample.simulated.abstract_state) {
            return Ok(());
        }
        if felt {
            self.log[p.record].confirmed_at = Some(sample.t);
            self.pending = None;
            return Ok(());
        }
        let t0 = *p.twin_touched_at.get_or_insert(sample.t);
        if sample.t - t0 < self.cfg.confirm_within {
            return Ok(());
        }
        let record = p.record;
        self.pending = None;
        let rec = &self.log[record];
        let why = format!(
            "the corrected twin touched the cabinet at {t0:.2} s and the robot felt nothing (no force change above {:.1} N, no grip) for {:.1} s",
            self.calibration.as_ref().map_or(f64::NAN, |c| c.touch_threshold),
            self.cfg.confirm_within
        );
        let (change, mismatch) = (rec.change.clone(), rec.mismatch.clone());
        if let Some(c) = self.corrections.iter_mut().find(|c| c.name() == rec.correction) {
            c.undo(&change, &mismatch, twin)?;
        }
        let rec = &mut self.log[record];
        rec.undone_at = Some(sample.t);
        rec.undone_because = Some(why);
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
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        let (Some(_), Some(wrench)) = (sample.joints, sample.wrench) else { return Ok(()) };
        if sample.phase == Phase::Approach {
            return self.observe_free_space(sample);
        }
        if self.calibration.is_none() {
            self.calibration = Some(self.calibrate());
            self.history.clear();
        }
        let sim = sample.simulated;
        // One reading per twin step: the Twin-Net learned its history at the simulator's rate.
        if self.last_step == Some(sim.step) || sim.step == 0 {
            return Ok(());
        }
        self.last_step = Some(sim.step);
        let cal = self.calibration.clone().expect("calibrated above");
        let (opening, source) = self.gripper_opening(sample)?;
        let o = self.condense(sample, opening, cal.force_bias);
        self.push(o);
        // What the robot feels beyond what the twin's own estimate reads now: the twin's arm has the
        // same inertia and gravity model, so their estimates share those terms, and a contact of the
        // twin's own is expected on the robot too.
        let twin_force = &sim.estimated_wrench;
        let felt_beyond_twin = [0, 1, 2].map(|i| wrench.force[i] - cal.force_bias[i] - twin_force[i]);
        let force_change = felt_beyond_twin.iter().map(|f| f * f).sum::<f64>().sqrt();
        let force_evidence = force_change > cal.touch_threshold;
        // A contact at all, shared with the twin or not: confirms a correction, and its end releases
        // the contact that made one.
        let contact_force =
            (0..3).map(|i| (wrench.force[i] - cal.force_bias[i] - self.twin_rest_force[i]).powi(2)).sum::<f64>().sqrt();
        let felt = contact_force > cal.touch_threshold;
        let (measured, probabilities) = self.net.classify(&self.history)?;
        let simulated = sim.abstract_state;
        let reading =
            Reading { t: sample.t, sim_step: sim.step, measured, simulated, probabilities, force_change, force_evidence };
        self.readings.push(reading.clone());
        let gripping = sample.gripper.is_some_and(|g| g.gripping) && sample.gripper_percent < 50.0;
        self.contact_free = if felt || gripping { 0 } else { self.contact_free + 1 };
        self.released |= self.contact_free >= RELEASE_STEPS;
        // The corrected twin's contact is confirmed by anything that says the robot touches too: a
        // force, the gripper gripping, or the net reading a touch (with a gripper that reports only
        // its opening, a held bar shows no force until the pull).
        let net_touch = touching(measured) && probabilities[measured.index()] as f64 >= self.cfg.confidence;
        self.check_pending(sample, twin, felt || gripping || net_touch)?;
        if self.settle > 0 || self.history.len() < HISTORY {
            self.settle = self.settle.saturating_sub(1);
            self.end_run();
            return Ok(());
        }
        let sure = probabilities[measured.index()] as f64 >= self.cfg.confidence;
        let early_touch = touching(measured) && !touching(simulated);
        // A grasp the robot lacks is believed only while the twin pulls: a held handle then drags the
        // drawer's resistance into the measured force. Baxter's gripper says itself when it closed
        // on nothing; a robot that gives only a finger joint leaves the net to judge from the opening,
        // whose still grasp of a thin bar and grasp of air look alike, so the gripper must be settled.
        let missed_candidate = !touching(measured) && simulated == AbstractState::PullingBack;
        self.gripper_flags_seen |= sample.gripper.is_some_and(|g| g.gripping || g.missed);
        let missed = match (source, sample.gripper) {
            (GripperSource::EndEffectorState, Some(g)) if self.gripper_flags_seen => {
                simulated == AbstractState::PullingBack && g.missed && !g.gripping
            }
            _ => {
                let half = |r: std::ops::Range<usize>| r.clone().map(|i| self.history[i][6]).sum::<f32>() / r.len() as f32;
                let gripper_moving = (half(HISTORY / 2..HISTORY) - half(0..HISTORY / 2)).abs() > GRIPPER_SETTLED;
                sure && missed_candidate && !gripper_moving
            }
        };
        let answered = !self.released || self.pending.as_ref().is_some_and(|p| p.placed_by_touch);
        let believed = (sure && early_touch && force_evidence && !answered) || missed;
        if sure && early_touch && !force_evidence {
            self.doubt(
                &reading,
                cal.touch_threshold,
                "a touch the twin lacks, without a force change above the calibrated noise",
            );
        } else if sure && early_touch && answered {
            self.doubt(
                &reading,
                cal.touch_threshold,
                "a touch the latest correction answered: the corrected twin has not reached the cabinet yet",
            );
        } else if sure && missed_candidate && !missed && source == GripperSource::EndEffectorState && self.gripper_flags_seen {
            self.doubt(&reading, cal.touch_threshold, "a grasp the robot lacks, while the gripper reports no miss");
        } else if !(believed && early_touch) {
            // (A believed touch may yet find no placement, below: such a run is one doubt.)
            self.close_doubt();
        }
        match (believed, self.disagree > 0 && !self.lapsed) {
            (true, _) => self.disagree += 1,
            (false, true) => self.lapsed = true,
            (false, false) => self.end_run(),
        }
        if believed && early_touch {
            if self.touch_onset_q.is_none() {
                self.touch_onset_q = Some(sample.measured_q.to_vec());
            }
            let (sum, n) = &mut self.run_force;
            (0..3).for_each(|i| sum[i] += felt_beyond_twin[i]);
            *n += 1;
        } else if believed {
            self.touch_onset_q = None;
        }
        if !believed
            || self.disagree < self.persistence(measured, simulated)
            || self.log.len() >= self.cfg.max_corrections
            || sim.opening >= self.done_opening
        {
            return Ok(());
        }
        let mismatch = Mismatch {
            t: sample.t,
            sim_step: sim.step,
            // Where the gripper reported the miss, that is the robot's state, whatever the net read.
            measured: if missed { AbstractState::NotGrasping } else { measured },
            simulated,
            probabilities,
            measured_q: match (&self.touch_onset_q, early_touch && !missed) {
                (Some(q), true) => q.clone(),
                _ => sample.measured_q.to_vec(),
            },
            force_change: match self.run_force {
                (sum, n) if n > 0 => sum.map(|f| f / n as f64),
                _ => felt_beyond_twin,
            },
        };
        // A missed grasp while the latest correction waits for its confirmation: that correction is
        // what the contact refuted.
        if missed && self.pending.is_some() {
            self.end_run();
            return Ok(());
        }
        let mut corrected = false;
        for c in self.corrections.iter_mut() {
            if let Some(change) = c.correct(&mismatch, twin)? {
                corrected = true;
                self.log.push(CorrectionRecord {
                    mismatch: mismatch.clone(),
                    correction: c.name().into(),
                    change,
                    confirmed_at: None,
                    undone_at: None,
                    undone_because: None,
                });
                let placed_by_touch = touching(mismatch.measured);
                self.pending = Some(Pending { record: self.log.len() - 1, placed_by_touch, twin_touched_at: None });
                self.settle = self.cfg.settle_steps;
                // A correction made on a grasp the robot lacks (closed on air, or slipped) leaves
                // nothing pressed: the next touch is the one it looks for, whatever force the arm's
                // own motion shows meanwhile.
                self.released = !placed_by_touch;
                break;
            }
        }
        if !corrected && early_touch && !missed {
            self.doubt(
                &reading,
                cal.touch_threshold,
                "a touch the twin lacks that no placement within reach explains: no contact there pushes the way the robot felt",
            );
        }
        self.end_run();
        Ok(())
    }

    fn end(&mut self, _arrived: &[super::robot::Feedback]) -> anyhow::Result<()> {
        self.close_doubt();
        Ok(())
    }
}
