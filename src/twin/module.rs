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
/// and says what it changed, or returns `None` when this correction does not explain the mismatch.
pub trait Correction: Send {
    fn name(&self) -> &'static str;
    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>>;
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
    /// for again (it slipped; the cabinet did not move).
    placed_by_touch: bool,
}

impl CabinetPosition {
    pub fn new(cfg: &ModuleConfig, twin: &TwinSim) -> CabinetPosition {
        CabinetPosition { cfg: cfg.clone(), nominal_x: twin.params().cabinet_base[0], placed_by_touch: false }
    }

    /// The smallest move of the cabinet toward the robot, up to `limit`, at which some gripper shape
    /// touches it with the arm at `arm` (the real arm's pose: the twin's runs ahead of it by the
    /// arm's tracking lag).
    fn first_touch(&self, twin: &TwinSim, p: &Params<f32>, arm: &[f64], limit: f32) -> Option<f32> {
        let scene = &twin.env.scene;
        let mut q = twin.state().q;
        for (i, &d) in scene.arm_dofs.iter().enumerate() {
            q[d] = arm[i] as f32;
        }
        let step = self.cfg.search_step as f32;
        let n = (limit / step).floor() as usize;
        (1..=n).map(|k| k as f32 * step).find(|&s| {
            let mut moved = *p;
            moved.cabinet_base[0] += s;
            let roots = [base_transform(&moved.robot_base), base_transform(&moved.cabinet_base)];
            let mut kin = Kinematics::default();
            forward_kinematics(&scene.tree, &roots, &q, &mut kin);
            (0..scene.slots.len()).any(|slot| slot_geometry(scene, &moved, &kin, slot).distance <= 0.0)
        })
    }
}

impl Correction for CabinetPosition {
    fn name(&self) -> &'static str {
        "cabinet_position"
    }

    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>> {
        let mut p = twin.params();
        let before = p.cabinet_base[0];
        let (lo, hi) = (self.nominal_x - self.cfg.max_shift as f32, self.nominal_x + self.cfg.max_shift as f32);
        let (after, how) = match (touching(m.measured), touching(m.simulated)) {
            (true, false) => match self.first_touch(twin, &p, &m.measured_q, hi - before) {
                Some(s) => {
                    self.placed_by_touch = true;
                    (before + s, format!("moved toward the robot until the twin's gripper touches it ({:.1} mm)", 1e3 * s))
                }
                None => return Ok(None),
            },
            (false, true) if self.placed_by_touch => {
                (before, "the grasp slipped where the cabinet was felt: grasp again".to_string())
            }
            (false, true) => {
                let after = (before - self.cfg.probe as f32).max(lo);
                if after >= before {
                    return Ok(None);
                }
                (after, "the real gripper closed on air: moved away to look for the handle by touch".to_string())
            }
            // Grasping against pulling: the drawer moves otherwise than modelled, not the cabinet.
            _ => return Ok(None),
        };
        p.cabinet_base[0] = after;
        twin.set_params(&p)?;
        match self.cfg.replan_from {
            ReplanFrom::RealPose => twin.replan(Some(&m.measured_q))?,
            ReplanFrom::StartPose => {
                let start = twin.start_pose();
                twin.replan(Some(&start))?
            }
        }
        Ok(Some(Change { parameter: "cabinet_base.x".into(), before: before as f64, after: after as f64, how }))
    }
}

/// One correction as logged.
#[derive(Clone, Debug, Serialize)]
pub struct CorrectionRecord {
    pub mismatch: Mismatch,
    pub correction: String,
    pub change: Change,
}

/// The Twin-Net's reading at one twin step, beside the twin's own state.
#[derive(Clone, Debug, Serialize)]
pub struct Reading {
    pub t: f64,
    pub sim_step: usize,
    pub measured: AbstractState,
    pub simulated: AbstractState,
    pub probabilities: [f32; 3],
}

pub struct TwinModule {
    net: TwinNet,
    condenser: Condenser,
    cfg: ModuleConfig,
    corrections: Vec<Box<dyn Correction>>,
    gripper_joint: String,
    history: Vec<[f32; CONDENSED_DIM]>,
    last_step: Option<usize>,
    disagree: usize,
    settle: usize,
    /// Once the twin has opened its drawer this far, the task is done and nothing is corrected: the
    /// replan of a correction would close the twin's drawer while the real one stands open.
    done_opening: f64,
    pub log: Vec<CorrectionRecord>,
    pub readings: Vec<Reading>,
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
        let gripper_joint = scene.tree.dofs[scene.gripper_dof].name.clone();
        TwinModule {
            net,
            condenser: Condenser::new(scene, &twin.params()),
            cfg: cfg.clone(),
            corrections,
            gripper_joint,
            history: Vec::with_capacity(2 * HISTORY),
            last_step: None,
            disagree: 0,
            settle: 0,
            done_opening: twin.env.task.success_opening,
            log: Vec::new(),
            readings: Vec::new(),
        }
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

    /// The measured (Twin-Net) and simulated abstract states over time (0 not grasping, 1 grasping, 2
    /// pulling back), with a mark at each correction.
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
        p
    }

    /// `readings` as CSV.
    pub fn readings_csv(&self) -> String {
        let mut s = String::from("t,sim_step,measured,simulated,p_not_grasping,p_grasping,p_pulling_back\n");
        for r in &self.readings {
            s += &format!(
                "{:.4},{},{},{},{:.4},{:.4},{:.4}\n",
                r.t,
                r.sim_step,
                r.measured.name(),
                r.simulated.name(),
                r.probabilities[0],
                r.probabilities[1],
                r.probabilities[2]
            );
        }
        s
    }
}

impl Observer for TwinModule {
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        let sim = sample.simulated;
        // One reading per twin step: the Twin-Net learned its history at the simulator's rate.
        if sample.phase != Phase::Policy || self.last_step == Some(sim.step) || sim.step == 0 {
            return Ok(());
        }
        self.last_step = Some(sim.step);
        let (Some(joints), Some(wrench)) = (sample.joints, sample.wrench) else { return Ok(()) };
        let Some(g) = joints.names.iter().position(|n| *n == self.gripper_joint) else {
            anyhow::bail!(
                "the Twin module needs the gripper's position: joint states lack '{}' (got {})",
                self.gripper_joint,
                joints.names.join(", ")
            )
        };
        let o = self.condenser.condense(&Measured {
            force: wrench.force,
            arm_q: sample.measured_q,
            arm_qd: sample.measured_qd,
            gripper_q: joints.position[g],
            gripper_command: sample.gripper_percent / 100.0,
        });
        self.history.push(o);
        if self.history.len() > HISTORY {
            self.history.remove(0);
        }
        let (measured, probabilities) = self.net.classify(&self.history)?;
        let simulated = sim.abstract_state;
        self.readings.push(Reading { t: sample.t, sim_step: sim.step, measured, simulated, probabilities });
        if self.settle > 0 || self.history.len() < HISTORY {
            self.settle = self.settle.saturating_sub(1);
            self.disagree = 0;
            return Ok(());
        }
        // The opening's noise is a few percent of the stroke per reading: compare the means of the
        // window's two halves.
        let half = |r: std::ops::Range<usize>| r.clone().map(|i| self.history[i][6]).sum::<f32>() / r.len() as f32;
        let gripper_moving = (half(HISTORY / 2..HISTORY) - half(0..HISTORY / 2)).abs() > GRIPPER_SETTLED;
        let sure = probabilities[measured.index()] as f64 >= self.cfg.confidence;
        // A grasp the robot lacks is believed only while the twin pulls: a held handle then drags the
        // drawer's resistance into the measured force, whereas a still grasp of a thin bar and a grasp
        // of air look alike to the gripper's encoder.
        let missed = !touching(measured) && simulated == AbstractState::PullingBack && !gripper_moving;
        let counts = measured != simulated && sure && (touching(measured) && !touching(simulated) || missed);
        self.disagree = if counts { self.disagree + 1 } else { 0 };
        if self.disagree < self.persistence(measured, simulated)
            || self.log.len() >= self.cfg.max_corrections
            || sim.opening >= self.done_opening
        {
            return Ok(());
        }
        let mismatch = Mismatch {
            t: sample.t,
            sim_step: sim.step,
            measured,
            simulated,
            probabilities,
            measured_q: sample.measured_q.to_vec(),
        };
        for c in self.corrections.iter_mut() {
            if let Some(change) = c.correct(&mismatch, twin)? {
                self.log.push(CorrectionRecord { mismatch: mismatch.clone(), correction: c.name().into(), change });
                self.settle = self.cfg.settle_steps;
                break;
            }
        }
        self.disagree = 0;
        Ok(())
    }
}
