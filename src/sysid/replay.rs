//! Replay of measured commands on the batched CPU simulator: every environment is one hypothesis (its
//! own parameters), all start from the recorded initial state and follow the recorded commands, held
//! physics step by physics step (the robot acts on the last command it received), and are sampled at
//! the recording's stamps.

use super::effect::Sample;
use crate::backend::cpu::CpuBatch;
use crate::backend::layout::Soa;
use crate::io::recording::Recording;
use crate::physics::tree::MAX_DOFS;
use crate::physics::{Params, Scene, State};
use std::mem::offset_of;
use std::sync::Arc;

/// The channels compared, in a fixed order: per arm joint position, velocity and effort; the
/// end-effector force; the drawer where measured.
#[derive(Clone, Debug)]
pub struct Layout {
    pub names: Vec<String>,
    /// Channel group of each channel: 0 position, 1 velocity, 2 effort, 3 force, 4 drawer.
    pub group: Vec<usize>,
    pub joints: usize,
    pub drawer: bool,
}

pub const GROUPS: [&str; 5] = ["position", "velocity", "effort", "force", "drawer"];
/// The groups' indices in [`GROUPS`].
pub const POSITION: usize = 0;
pub const VELOCITY: usize = 1;
pub const EFFORT: usize = 2;
pub const FORCE: usize = 3;
pub const DRAWER: usize = 4;

/// A group by the name a user gives it (`--channels positions,efforts`): [`GROUPS`]' names, their
/// plurals, and `wrench` for the force.
pub fn group_named(name: &str) -> Option<usize> {
    match name.trim().to_ascii_lowercase().as_str() {
        "position" | "positions" | "q" => Some(POSITION),
        "velocity" | "velocities" | "qd" => Some(VELOCITY),
        "effort" | "efforts" | "tau" => Some(EFFORT),
        "force" | "forces" | "wrench" => Some(FORCE),
        "drawer" => Some(DRAWER),
        _ => None,
    }
}

/// A wrench or drawer sample further than this (s) from the sample time, or between samples further
/// apart than this, is stale: the channel is absent there rather than held at its last value.
pub const STALE: f64 = 0.05;

/// Whether a channel group enters the fit and the scores, and why.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    Used,
    /// Nothing of it was measured (no column, no topic, every value empty or NaN).
    Absent,
    /// Left out by the user (`--channels`).
    Deselected,
    /// Measured, but no hypothesis of the sensor's convention explains it: it stops driving the fit
    /// ([`crate::sysid::conventions`]).
    Unexplained,
}

impl Status {
    pub fn name(&self) -> &'static str {
        match self {
            Status::Used => "used",
            Status::Absent => "absent",
            Status::Deselected => "deselected",
            Status::Unexplained => "unexplained",
        }
    }
}

/// How one channel group enters the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupUse {
    pub group: usize,
    /// The share of (sample, channel) pairs of the group that were measured.
    pub measured: f64,
    pub status: Status,
    /// Why, in a sentence.
    pub reason: String,
}

impl Layout {
    pub fn new(arm: &[String], drawer: bool) -> Layout {
        let mut names = Vec::new();
        let mut group = Vec::new();
        for (g, p) in ["q", "qd", "tau"].iter().enumerate() {
            for j in arm {
                names.push(format!("{p}.{j}"));
                group.push(g);
            }
        }
        for f in ["fx", "fy", "fz"] {
            names.push(f.into());
            group.push(3);
        }
        if drawer {
            names.push("drawer".into());
            group.push(4);
        }
        Layout { names, group, joints: arm.len(), drawer }
    }
    pub fn len(&self) -> usize {
        self.names.len()
    }
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    /// A sample's channels (only the arm joints of its joint arrays).
    pub fn flatten(&self, s: &Sample) -> Vec<f64> {
        let n = self.joints;
        let mut v: Vec<f64> = s.position[..n].iter().chain(&s.velocity[..n]).chain(&s.effort[..n]).copied().collect();
        v.extend_from_slice(&s.wrench[..3]);
        if self.drawer {
            v.push(s.drawer.unwrap_or(f64::NAN));
        }
        v
    }
    pub fn unflatten(&self, v: &[f64]) -> Sample {
        let n = self.joints;
        Sample {
            position: v[..n].to_vec(),
            velocity: v[n..2 * n].to_vec(),
            effort: v[2 * n..3 * n].to_vec(),
            wrench: [v[3 * n], v[3 * n + 1], v[3 * n + 2], 0.0, 0.0, 0.0],
            drawer: self.drawer.then(|| v[3 * n + 3]),
        }
    }
}

/// Signals over the recording's samples: `data[sample][channel]`.
pub type Signals = Vec<Vec<f64>>;

/// What of each group was measured. The first sample's efforts and force are left out by design
/// (the simulator has none there), so they do not count as missing.
fn coverage(layout: &Layout, measured: &Signals) -> Vec<GroupUse> {
    let groups: Vec<usize> = (0..GROUPS.len()).filter(|g| layout.group.contains(g)).collect();
    groups
        .into_iter()
        .map(|g| {
            let (mut seen, mut all) = (0usize, 0usize);
            for m in measured.iter().skip(1) {
                for (c, cg) in layout.group.iter().enumerate() {
                    if *cg == g {
                        all += 1;
                        seen += m[c].is_finite() as usize;
                    }
                }
            }
            let share = seen as f64 / all.max(1) as f64;
            let (status, reason) = if seen == 0 {
                (Status::Absent, "not in the recording (no values, or every value empty or NaN)".to_string())
            } else if share < 1.0 {
                (Status::Used, format!("measured in {:.1}% of the samples; the others are left out", 100.0 * share))
            } else {
                (Status::Used, "measured throughout".to_string())
            };
            GroupUse { group: g, measured: share, status, reason }
        })
        .collect()
}

/// The model's wrench that a recording's wrench is compared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceSource {
    /// Estimated from the joint torques as Baxter estimates its endpoint wrench: gravity, inertia and
    /// friction the model does not explain show in it.
    Estimate,
    /// The contact wrench on the gripper: what a wrist sensor reads once tared, zero in free space.
    Contact,
    /// A wrist sensor that carries the hand ([`crate::physics::scene::WristLoad`], with a payload):
    /// the contact wrench plus the hand's weight, minus the rate of change of its momentum (the force
    /// that accelerates it).
    WristSensor,
}

/// How the robot's servo turns the commands it receives into the position its drives close on. The
/// model's own servo holds each command until the next (a zero-order hold) and damps the measured
/// velocity; a robot's may not.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shaping {
    /// The derivative term acts on the error, with the command's rate fed forward: `kd (v_cmd - qd)`
    /// rather than `-kd qd`. Written as a lead of the target by `kd / kp v_cmd`, which is the same
    /// torque inside the effort limit; `v_cmd` is each tick's command step over the tick.
    pub feed_forward: bool,
    /// The drive ramps from the previous command to the new one over each tick instead of holding
    /// it: a servo that interpolates its 100 Hz commands at its own rate.
    pub interpolate: bool,
    /// The target moves toward the command at most this fast (rad/s), as Baxter's speed ratio does.
    pub rate_limit: Option<f64>,
    /// The servo integrates its position error: a PID rather than a PD, with `ki = rate kp` (1/s)
    /// ([`crate::physics::Params::integral_rate`]), set in every hypothesis the replay runs.
    pub integral: Option<f64>,
}

impl Shaping {
    pub fn name(&self) -> String {
        let mut parts =
            vec![if self.feed_forward { "derivative on the error, rate fed forward" } else { "derivative on the measurement" }
                .to_string()];
        if self.interpolate {
            parts.push("commands interpolated over each tick".to_string());
        }
        if let Some(r) = self.rate_limit {
            parts.push(format!("target rate-limited to {r:.2} rad/s"));
        }
        if let Some(r) = self.integral {
            parts.push(format!("an integral term of {r:.2}/s times the position gain"));
        }
        parts.join(", ")
    }
}

/// A recording prepared for replay.
#[derive(Clone)]
pub struct Replay {
    pub scene: Arc<Scene<f32>>,
    pub layout: Layout,
    pub h: f64,
    /// Sample times from the start (s).
    pub t: Vec<f64>,
    /// The measurements the fit scores: NaN where a channel was not measured or is left out
    /// ([`Replay::groups`]).
    pub measured: Signals,
    /// The measurements as recorded (only NaN where not measured), for the plots.
    pub recorded: Signals,
    /// How each channel group enters the fit, in [`GROUPS`] order (the drawer only where measured).
    pub groups: Vec<GroupUse>,
    /// Which of the model's wrenches the force channels are compared with.
    pub force_source: ForceSource,
    /// How the commands become the drives' targets ([`Replay::shape`]).
    pub shaping: Shaping,
    /// The arm's commands (as recorded) and the replay's start on their clock.
    command: crate::io::recording::Series,
    t0: f64,
    initial: State<f32>,
    /// Targets `[physics step][dof]`.
    targets: Vec<[f32; MAX_DOFS]>,
    /// For each sample, the physics step before it and the weight of the one after.
    sample_at: Vec<(usize, f64)>,
    arm: Vec<usize>,
}

impl Replay {
    /// Per sample, how the force the robot estimates from its joint torques moves with each arm
    /// joint's reported effort: entry `k` is the force change (N, robot base frame) per N m more
    /// effort at arm joint `k`, at the measured configuration. Baxter's endpoint wrench is that
    /// estimate (so is the model's, [`crate::physics::sensing::estimated_wrench`]), so the force the
    /// model predicts from the measured efforts is its own prediction plus this map of the efforts'
    /// residual.
    pub fn effort_to_force(&self, p: &Params<f32>) -> Vec<Vec<[f64; 3]>> {
        use crate::physics::kinematics::{forward_kinematics, Kinematics};
        use crate::physics::sensing::estimated_wrench;
        let scene = &self.scene;
        let roots = [crate::physics::step::base_transform(&p.robot_base), crate::physics::step::base_transform(&p.cabinet_base)];
        let zero = [0.0f32; MAX_DOFS];
        self.measured
            .iter()
            .map(|m| {
                let mut q = self.initial.q;
                for (k, &d) in self.arm.iter().enumerate() {
                    if m[k].is_finite() {
                        q[d] = m[k] as f32;
                    }
                }
                let mut kin = Kinematics::default();
                forward_kinematics(&scene.tree, &roots, &q, &mut kin);
                let endpoint = kin.x[scene.endpoint_body].point(scene.endpoint_local);
                self.arm
                    .iter()
                    .map(|&d| {
                        // The estimate is linear in (gravity model - effort): a unit effort alone, no
                        // gravity, gives minus the column; the change of the estimate is that.
                        let mut tau = zero;
                        tau[d] = 1.0;
                        let w = estimated_wrench(scene, &kin, &roots[0], endpoint, &zero, &tau);
                        [w[0] as f64, w[1] as f64, w[2] as f64]
                    })
                    .collect()
            })
            .collect()
    }

    pub fn new(scene: Arc<Scene<f32>>, h: f64, rec: &Recording) -> anyhow::Result<Replay> {
        let arm = scene.arm_dofs.clone();
        let layout = Layout::new(&rec.command.names, !rec.drawer.is_empty());
        let t0 = rec.start();
        let t: Vec<f64> = rec.position.t.iter().map(|x| x - t0).collect();
        let duration = *t.last().unwrap_or(&0.0);
        anyhow::ensure!(
            duration > 0.5,
            "{}: {duration:.2} s of joint states; diagnose needs at least a few seconds",
            rec.file.display()
        );
        let steps = (duration / h).ceil() as usize + 1;
        let n = layout.joints;
        let mut measured = Vec::with_capacity(t.len());
        for (i, &ti) in rec.position.t.iter().enumerate() {
            // A wrench or drawer that was not measured here is NaN, never zero: zero would be a
            // measurement the robot never made.
            let wrench = rec.wrench.at_within(ti, STALE).unwrap_or_else(|| vec![f64::NAN; 6]);
            let s = Sample {
                position: rec.position.values[i][..n].to_vec(),
                velocity: rec.velocity.values[i][..n].to_vec(),
                effort: rec.effort.values[i][..n].to_vec(),
                wrench: [wrench[0], wrench[1], wrench[2], 0.0, 0.0, 0.0],
                drawer: rec.drawer.at_within(ti, STALE).map(|v| v[0]),
            };
            measured.push(layout.flatten(&s));
        }
        // The simulator senses efforts and the wrench in a step, so it has none for the initial state;
        // a robot does (its gravity compensation alone is tens of N m), and comparing it with nothing
        // would put one huge residual at the start of every recording.
        if let Some(first) = measured.first_mut() {
            for (c, g) in layout.group.iter().enumerate() {
                if *g == EFFORT || *g == FORCE {
                    first[c] = f64::NAN;
                }
            }
        }
        // The initial state: measured joints (the gripper where measured) and the drawer, each from a
        // line through the first samples evaluated at the start, so that one sample's noise does not
        // become an offset of the whole replay.
        let early = |series: &crate::io::recording::Series, k: usize| -> Option<f64> {
            let pts: Vec<(f64, f64)> = series
                .t
                .iter()
                .zip(&series.values)
                .take(10)
                .map(|(t, v)| (t - t0, v.get(k).copied().unwrap_or(f64::NAN)))
                .filter(|p| p.1.is_finite())
                .collect();
            if pts.is_empty() {
                return None;
            }
            let n = pts.len() as f64;
            let (mt, mv) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
            let stt: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
            let slope = if stt > 0.0 { pts.iter().map(|p| (p.0 - mt) * (p.1 - mv)).sum::<f64>() / stt } else { 0.0 };
            Some(mv - slope * mt)
        };
        let mut q = scene.reset_configuration();
        for (k, &d) in arm.iter().enumerate() {
            q[d] = early(&rec.position, k).unwrap_or(rec.position.values[0][k]) as f32;
        }
        let g = scene.gripper_dof;
        let (g_lo, g_hi) = (scene.tree.dofs[g].lower, scene.tree.dofs[g].upper);
        if let Some(x) = early(&rec.position, n) {
            q[g] = (x as f32).clamp(g_lo, g_hi);
        }
        if let Some(x) = early(&rec.drawer, 0) {
            let d = &scene.tree.dofs[scene.drawer_dof];
            q[scene.drawer_dof] = (x as f32).clamp(d.lower, d.upper);
        }
        let mut initial = State::at_rest(&q);
        for (k, &d) in arm.iter().enumerate() {
            initial.qd[d] = early(&rec.velocity, k).unwrap_or(0.0) as f32;
            // A servo's filtered velocity has followed a steady motion: start it there.
            initial.qd_filtered[d] = initial.qd[d];
        }
        let mut targets = Vec::with_capacity(steps);
        let first_grip = rec.position.values[0].get(n).copied().filter(|x| x.is_finite());
        for j in 0..steps {
            let tj = t0 + j as f64 * h;
            let mut tg = initial.q_target;
            let c = rec.command.hold(tj).ok_or_else(|| anyhow::anyhow!("{}: no joint commands", rec.file.display()))?;
            for (k, &d) in arm.iter().enumerate() {
                tg[d] = c[k] as f32;
            }
            tg[g] = match rec.gripper_command.hold(tj) {
                Some(p) => g_lo + (p[0] as f32 / 100.0).clamp(0.0, 1.0) * (g_hi - g_lo),
                // Without gripper commands: closed while the measured fingers are less than half open
                // (Baxter's gripper squeezes what it holds; following the measured opening would not).
                None => {
                    let x = rec.position.hold(tj).and_then(|v| v.get(n).copied()).filter(|x| x.is_finite()).or(first_grip);
                    match x {
                        Some(x) if (x as f32) < 0.5 * (g_lo + g_hi) => g_lo,
                        _ => g_hi,
                    }
                }
            };
            targets.push(tg);
        }
        initial.q_target = targets[0];
        let sample_at = t
            .iter()
            .map(|&ti| {
                let x = ti / h;
                let j = (x.floor() as usize).min(steps - 2);
                (j, (x - j as f64).clamp(0.0, 1.0))
            })
            .collect();
        let groups = coverage(&layout, &measured);
        Ok(Replay {
            scene,
            layout,
            h,
            t,
            recorded: measured.clone(),
            measured,
            groups,
            force_source: ForceSource::Estimate,
            shaping: Shaping::default(),
            command: rec.command.clone(),
            t0,
            initial,
            targets,
            sample_at,
            arm,
        })
    }

    /// The arm's targets under `shaping`, for a servo with the gains of `p` (the feed-forward's lead).
    /// The default shaping gives the targets [`Replay::new`] made, bit for bit.
    pub fn shape(&mut self, shaping: Shaping, p: &Params<f32>) {
        let cmd = &self.command;
        let mut prev: Option<Vec<f64>> = None;
        for (j, tg) in self.targets.iter_mut().enumerate() {
            let tj = self.t0 + j as f64 * self.h;
            let i = cmd.t.partition_point(|&x| x <= tj + 1e-9).max(1) - 1;
            let c = &cmd.values[i];
            // The command's rate over its tick (zero before the second command).
            let rate: Vec<f64> = match i.checked_sub(1) {
                Some(k) if cmd.t[i] > cmd.t[k] => {
                    c.iter().zip(&cmd.values[k]).map(|(a, b)| (a - b) / (cmd.t[i] - cmd.t[k])).collect()
                }
                _ => vec![0.0; c.len()],
            };
            let mut x: Vec<f64> = c.clone();
            // The ramp reaches the new command at the tick's end: its first physics step already
            // moves by one step's share (the target set here acts over the step that follows).
            if shaping.interpolate && i > 0 && cmd.t[i] > cmd.t[i - 1] {
                let frac = ((tj - cmd.t[i] + self.h) / (cmd.t[i] - cmd.t[i - 1])).clamp(0.0, 1.0);
                for (x, b) in x.iter_mut().zip(&cmd.values[i - 1]) {
                    *x = b + frac * (*x - b);
                }
            }
            if let (Some(r), Some(before)) = (shaping.rate_limit, prev.as_ref()) {
                let step = r * self.h;
                for (x, b) in x.iter_mut().zip(before) {
                    *x = b + (*x - b).clamp(-step, step);
                }
            }
            for (k, &d) in self.arm.iter().enumerate() {
                let mut target = x[k];
                if shaping.feed_forward && p.kp[d] > 0.0 {
                    let v = match shaping.rate_limit {
                        Some(r) => rate[k].clamp(-r, r),
                        None => rate[k],
                    };
                    target += (p.kd[d] / p.kp[d]) as f64 * v;
                }
                tg[d] = target as f32;
            }
            prev = Some(x);
        }
        self.initial.q_target = self.targets[0];
        self.shaping = shaping;
    }

    /// The fastest any arm joint is commanded to move (rad/s), tick to tick.
    pub fn command_rate(&self) -> f64 {
        let c = &self.command;
        (1..c.len())
            .filter(|&i| c.t[i] > c.t[i - 1])
            .flat_map(|i| c.values[i].iter().zip(&c.values[i - 1]).map(move |(a, b)| (a - b).abs() / (c.t[i] - c.t[i - 1])))
            .fold(0.0, f64::max)
    }

    /// Keeps only the channel groups `keep` in the fit (`--channels`); the others are
    /// [`Status::Deselected`]. A group asked for that was not measured stays [`Status::Absent`].
    pub fn select(&mut self, keep: &[usize]) {
        for g in 0..self.groups.len() {
            if !keep.contains(&self.groups[g].group) && self.groups[g].status == Status::Used {
                self.leave_out(g, Status::Deselected, "left out by --channels".into());
            }
        }
    }

    /// Takes the group at `index` of [`Replay::groups`] out of the fit and the scores.
    pub fn leave_out(&mut self, index: usize, status: Status, reason: String) {
        let group = self.groups[index].group;
        for m in &mut self.measured {
            for (c, g) in self.layout.group.iter().enumerate() {
                if *g == group {
                    m[c] = f64::NAN;
                }
            }
        }
        self.groups[index].status = status;
        self.groups[index].reason = reason;
    }

    /// Whether channel group `group` is scored.
    pub fn uses(&self, group: usize) -> bool {
        self.groups.iter().any(|u| u.group == group && u.status == Status::Used)
    }

    pub fn samples(&self) -> usize {
        self.t.len()
    }

    /// Simulates every hypothesis; `None` where the solver failed (the hypothesis is not physical).
    pub fn run(&self, params: &[Params<f32>]) -> Vec<Option<Signals>> {
        self.run_from(params, &vec![self.initial; params.len()])
    }

    /// The replay's initial state, estimated from the first samples.
    pub fn initial(&self) -> &State<f32> {
        &self.initial
    }

    /// As [`Replay::run`], environment `e` starting from `initial[e]` instead of the estimated state.
    pub fn run_from(&self, params: &[Params<f32>], initial: &[State<f32>]) -> Vec<Option<Signals>> {
        let envs = params.len();
        assert_eq!(initial.len(), envs, "one initial state per hypothesis");
        if envs == 0 {
            return Vec::new();
        }
        let mut batch = CpuBatch::new(self.scene.clone(), &params[0], &self.initial, envs, self.h as f32, 1);
        for (e, s) in initial.iter().enumerate() {
            batch.set_state(e, s);
        }
        let mut soa = Soa::new(envs, &params[0]);
        for (e, p) in params.iter().enumerate() {
            match self.shaping.integral {
                Some(rate) => soa.set(e, &Params { integral_rate: rate as f32, ..*p }),
                None => soa.set(e, p),
            }
        }
        batch.params = soa;
        let nch = self.layout.len();
        // Which physics steps are read, and into which samples.
        let mut wanted: Vec<Vec<(usize, f64)>> = vec![Vec::new(); self.targets.len() + 1];
        for (i, &(j, w)) in self.sample_at.iter().enumerate() {
            wanted[j].push((i, 1.0 - w));
            wanted[j + 1].push((i, w));
        }
        let mut out: Vec<Signals> = vec![vec![vec![0.0; nch]; self.samples()]; envs];
        let word = |o: usize| o / 4;
        let (wq, wqd, wtau, wf) = (
            word(offset_of!(State<f32>, q)),
            word(offset_of!(State<f32>, qd)),
            word(offset_of!(State<f32>, tau_actuator)),
            match self.force_source {
                ForceSource::Estimate => word(offset_of!(State<f32>, estimated_wrench)),
                ForceSource::Contact | ForceSource::WristSensor => word(offset_of!(State<f32>, contact_wrench)),
            },
        );
        // A wrist sensor's share of the hand: its weight and momentum at each sample, base frame.
        let wrist = self.force_source == ForceSource::WristSensor;
        let mut load: Vec<Vec<[f64; 6]>> = vec![vec![[0.0; 6]; if wrist { self.samples() } else { 0 }]; envs];
        let hand = |batch: &CpuBatch, e: usize| -> [f64; 6] {
            let w = batch.state.words();
            let (mut q, mut qd) = ([0.0f32; MAX_DOFS], [0.0f32; MAX_DOFS]);
            for d in 0..MAX_DOFS {
                q[d] = w[(wq + d) * envs + e];
                qd[d] = w[(wqd + d) * envs + e];
            }
            wrist_load(&self.scene, &params[e], &q, &qd)
        };
        let drawer = self.scene.drawer_dof;
        let read = |batch: &CpuBatch, out: &mut Vec<Signals>, list: &[(usize, f64)]| {
            let w = batch.state.words();
            let at = |word: usize, e: usize| w[word * envs + e] as f64;
            for (e, signals) in out.iter_mut().enumerate() {
                let mut v = Vec::with_capacity(nch);
                for &d in &self.arm {
                    v.push(at(wq + d, e));
                }
                for &d in &self.arm {
                    v.push(at(wqd + d, e));
                }
                for &d in &self.arm {
                    v.push(at(wtau + d, e));
                }
                for k in 0..3 {
                    v.push(at(wf + k, e));
                }
                if self.layout.drawer {
                    v.push(at(wq + drawer, e));
                }
                for &(i, wt) in list {
                    if wt != 0.0 {
                        for (o, x) in signals[i].iter_mut().zip(&v) {
                            *o += wt * x;
                        }
                    }
                }
            }
        };
        let read = |batch: &CpuBatch, out: &mut Vec<Signals>, load: &mut Vec<Vec<[f64; 6]>>, list: &[(usize, f64)]| {
            read(batch, out, list);
            if wrist {
                for (e, l) in load.iter_mut().enumerate() {
                    let x = hand(batch, e);
                    for &(i, wt) in list {
                        for (o, v) in l[i].iter_mut().zip(x) {
                            *o += wt * v;
                        }
                    }
                }
            }
        };
        read(&batch, &mut out, &mut load, &wanted[0]);
        for (j, tg) in self.targets.iter().enumerate() {
            if wanted[j + 1..].iter().all(|l| l.is_empty()) {
                break;
            }
            batch.step_with(|_, s| s.q_target = *tg);
            if !wanted[j + 1].is_empty() {
                read(&batch, &mut out, &mut load, &wanted[j + 1]);
            }
        }
        if wrist {
            // The sensor reads the contact on the hand plus its weight, less what accelerates it.
            let f0 = 3 * self.arm.len();
            let n = self.samples();
            for (signals, l) in out.iter_mut().zip(&load) {
                for i in 0..n {
                    let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                    let dt = self.t[b] - self.t[a];
                    for k in 0..3 {
                        let rate = if dt > 0.0 { (l[b][3 + k] - l[a][3 + k]) / dt } else { 0.0 };
                        signals[i][f0 + k] += l[i][k] - rate;
                    }
                }
            }
        }
        let failed = batch.guard_resets;
        out.into_iter().zip(failed).map(|(o, f)| (f == 0).then_some(o)).collect()
    }
}

/// The hand a wrist sensor carries ([`crate::physics::scene::WristLoad`], with the payload) at `q`,
/// `qd`: its weight and its momentum, in the robot's base frame, the wrench's.
pub fn wrist_load(scene: &Scene<f32>, p: &Params<f32>, q: &[f32], qd: &[f32]) -> [f64; 6] {
    use crate::physics::kinematics::{forward_kinematics, point_velocity, Kinematics};
    use crate::physics::math::Vec3;
    let roots = [crate::physics::step::base_transform(&p.robot_base), crate::physics::step::base_transform(&p.cabinet_base)];
    let mut kin = Kinematics::default();
    forward_kinematics(&scene.tree, &roots, q, &mut kin);
    let w = &scene.wrist_load;
    let payload = Vec3::new(p.payload_com[0], p.payload_com[1], p.payload_com[2]);
    let parts = [(w.body, w.com, w.mass * p.mass_scale[w.body]), (w.body, payload, p.payload_mass)].into_iter().chain(
        w.below.iter().map(|&b| (b, scene.tree.bodies[b].inertia.com, scene.tree.bodies[b].inertia.mass * p.mass_scale[b])),
    );
    let (mut mass, mut momentum) = (0.0f32, Vec3::zero());
    for (b, com, m) in parts {
        let x = kin.x[b].point(com);
        momentum += point_velocity(&scene.tree, &kin, b, x, qd) * m;
        mass += m;
    }
    let base = roots[0].rot;
    let (weight, momentum) = (base.tmul_vec(scene.gravity * mass), base.tmul_vec(momentum));
    [weight.x, weight.y, weight.z, momentum.x, momentum.y, momentum.z].map(f64::from)
}
