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
/// The effort and force groups' indices in [`GROUPS`].
pub const EFFORT: usize = 2;
pub const FORCE: usize = 3;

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

/// A recording prepared for replay.
pub struct Replay {
    pub scene: Arc<Scene<f32>>,
    pub layout: Layout,
    pub h: f64,
    /// Sample times from the start (s).
    pub t: Vec<f64>,
    pub measured: Signals,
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
            let wrench = rec.wrench.at(ti).unwrap_or_else(|| vec![0.0; 6]);
            let s = Sample {
                position: rec.position.values[i][..n].to_vec(),
                velocity: rec.velocity.values[i][..n].to_vec(),
                effort: rec.effort.values[i][..n].to_vec(),
                wrench: [wrench[0], wrench[1], wrench[2], 0.0, 0.0, 0.0],
                drawer: rec.drawer.at(ti).map(|v| v[0]),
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
        Ok(Replay { scene, layout, h, t, measured, initial, targets, sample_at, arm })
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
            soa.set(e, p);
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
            word(offset_of!(State<f32>, estimated_wrench)),
        );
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
        read(&batch, &mut out, &wanted[0]);
        for (j, tg) in self.targets.iter().enumerate() {
            if wanted[j + 1..].iter().all(|l| l.is_empty()) {
                break;
            }
            batch.step_with(|_, s| s.q_target = *tg);
            if !wanted[j + 1].is_empty() {
                read(&batch, &mut out, &wanted[j + 1]);
            }
        }
        let failed = batch.guard_resets;
        out.into_iter().zip(failed).map(|(o, f)| (f == 0).then_some(o)).collect()
    }
}
