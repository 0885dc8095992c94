//! The paper's correction: the cabinet's position along the approach axis, searched for rather than
//! stepped. A touch the twin lacks places the cabinet where the touch was felt (a line search with the
//! solver's own narrow phase); a grasp of air moves it to where the handle may still be; the
//! [`CabinetEstimate`] keeps what every piece of evidence ruled out, so that the search narrows and
//! ends, and hands back the nominal place when nothing it tried was confirmed.

use super::estimate::{CabinetEstimate, EstimateReport, Evidence};
use super::rules::touching;
use super::{Change, Correction, Mismatch};
use crate::physics::contacts::slot_geometry;
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::step::base_transform;
use crate::physics::Params;
use crate::twin::config::{ModuleConfig, ReplanFrom};
use crate::twin::sim::TwinSim;

/// The cabinet's position along the approach axis (world x, positive toward the robot).
pub struct CabinetPosition {
    cfg: ModuleConfig,
    nominal_x: f32,
    /// A touch has placed the cabinet, or the robot has held the handle where the twin has it: a grasp
    /// missed after that is retried where it is, not searched for again (it slipped; the cabinet did
    /// not move). One entry per change, so that an undo
    /// restores what was believed before it.
    placed_by_touch: Vec<bool>,
    pub estimate: CabinetEstimate,
}

/// Where [`CabinetPosition::first_touch`] placed the cabinet, and whether by a contact that can push
/// the way the robot felt.
pub struct Touch {
    pub shift: f32,
    pub fits_felt: bool,
}

impl CabinetPosition {
    pub fn new(cfg: &ModuleConfig, twin: &TwinSim) -> CabinetPosition {
        CabinetPosition {
            cfg: cfg.clone(),
            nominal_x: twin.params().cabinet_base[0],
            placed_by_touch: vec![false],
            estimate: CabinetEstimate::new(cfg.max_shift, cfg.search_step),
        }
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
    pub fn first_touch(&self, twin: &TwinSim, p: &Params<f32>, arm: &[f64], felt: &[f64; 3], limit: f32) -> Option<Touch> {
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

    fn offset(&self, x: f32) -> f64 {
        (x - self.nominal_x) as f64
    }

    fn set(&self, x: f32, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()> {
        let mut p = twin.params();
        p.cabinet_base[0] = x;
        twin.set_params(&p)?;
        match self.cfg.replan_from {
            ReplanFrom::RealPose => twin.replan(Some(&m.measured_q)),
            ReplanFrom::StartPose => {
                let start = twin.start_pose();
                twin.replan(Some(&start))
            }
        }
    }
}

impl Correction for CabinetPosition {
    fn name(&self) -> &'static str {
        "cabinet_position"
    }

    fn correct(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<Option<Change>> {
        let p = twin.params();
        let before = p.cabinet_base[0];
        let hi = self.nominal_x + self.cfg.max_shift as f32;
        let placed = *self.placed_by_touch.last().unwrap_or(&false);
        let (after, how) = match (touching(m.measured), touching(m.simulated)) {
            (true, false) => {
                let Some(Touch { shift, fits_felt }) = self.first_touch(twin, &p, &m.measured_q, &m.force_change, hi - before)
                else {
                    return Ok(None);
                };
                let at = self.offset(before + shift);
                // A touch placed where earlier evidence ruled the cabinet out (a grasp of air there,
                // or a window that excludes it) is not where the cabinet is: a knock, or a shape the
                // twin has and the robot lacks.
                if !self.estimate.allows(at) || !self.estimate.add(Evidence::Touch { t: m.t, at, withdrawn: false }) {
                    return Ok(None);
                }
                self.placed_by_touch.push(true);
                let by =
                    if fits_felt { "" } else { "; the felt force fits no contact's friction cone: by the first that pushes" };
                (
                    before + shift,
                    format!("moved toward the robot until the twin's gripper touches it ({:.1} mm{by})", 1e3 * shift),
                )
            }
            (false, true) if placed => {
                self.placed_by_touch.push(true);
                (before, "the grasp slipped where the cabinet was felt: grasp again".to_string())
            }
            (false, true) => {
                let from = self.offset(before);
                if !self.estimate.add(Evidence::Missed { t: m.t, at: from }) {
                    return Ok(None);
                }
                let Some(to) = self.estimate.next_probe(from, self.cfg.probe) else {
                    return Ok(None);
                };
                self.placed_by_touch.push(false);
                let after = self.nominal_x + to as f32;
                (
                    after,
                    format!(
                        "the real gripper closed on air: moved to {:+.1} cm, where the evidence still allows the handle, to look for it by touch",
                        100.0 * to
                    ),
                )
            }
            // Grasping against pulling: the drawer moves otherwise than modelled, not the cabinet.
            _ => return Ok(None),
        };
        self.set(after, m, twin)?;
        Ok(Some(Change { parameter: "cabinet_base.x".into(), before: before as f64, after: after as f64, how }))
    }

    fn undo(&mut self, change: &Change, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()> {
        if change.after > change.before {
            self.estimate.refute_touch(self.offset(change.after as f32));
        }
        if self.placed_by_touch.len() > 1 {
            self.placed_by_touch.pop();
        }
        self.set(change.before as f32, m, twin)
    }

    fn gripped(&mut self, t: f64, twin: &TwinSim) {
        // The handle is found where the twin has it: a grasp of air from now on is a slip.
        if let Some(found) = self.placed_by_touch.last_mut() {
            *found = true;
        }
        let at = self.offset(twin.params().cabinet_base[0]);
        let seen = self.estimate.evidence().iter().any(|e| matches!(e, Evidence::Gripped { at: a, .. } if (a - at).abs() < 1e-6));
        if !seen {
            self.estimate.add(Evidence::Gripped { t, at });
        }
    }

    fn give_up(&mut self, m: &Mismatch, twin: &mut TwinSim) -> anyhow::Result<()> {
        self.placed_by_touch = vec![false];
        self.set(self.nominal_x, m, twin)
    }

    fn estimate(&self, twin: &TwinSim, gave_up: Option<String>) -> Option<EstimateReport> {
        Some(self.estimate.report(self.offset(twin.params().cabinet_base[0]), gave_up))
    }
}
