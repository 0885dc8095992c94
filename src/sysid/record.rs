//! Measured-like data: the scripted demonstration (approach, grasp, pull) on a robot that has a hidden
//! reality, recorded as the robot would give it. The demonstration plans at the control rate (60 Hz);
//! its targets go out as position commands at the recording rate (100 Hz) and the drives follow the last
//! command received, physics step by physics step, so a replay that holds the recorded commands sees
//! exactly what the robot saw.
//!
//! Two things differ from the demonstration that SAC learns from, both to keep the recording where a
//! model can be trusted:
//! - the pull ends short of the drawer's stop, by [`DRAWER_DONE_MARGIN`] (the demonstration's own last
//!   waypoint lies beyond the stop: for learning, a drawer pulled as far as it goes). A
//!   position-controlled arm pulling on against a stop measures only how stiff the grasp and the arm
//!   are;
//! - after the pull the gripper lets go of the bar and the arm holds still where it is, the bar between
//!   the open fingers (see [`HOLD_AFTER_PULL`]). A hand left closed on the bar holds it with a static load that
//!   depends on the contact's compliance, the part of any model, and of any other simulator, least
//!   worth fitting effects to; the arm at rest in free space shows its weight, its gravity
//!   compensation and its encoders instead. (It does not back away: the pull leaves the shoulder's s0
//!   at its upper limit, where the hand cannot follow a line out past the bar.)

use super::effect::Sample;
use super::reality::Reality;
use crate::io::recording::{Recording, Series};
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::step::base_transform;
use crate::physics::{control_step, ModelConfig, State};
use crate::task::config::{Preset, TaskConfig};
use crate::task::demo::demo_action;
use crate::task::observation::{features, TaskFrames};
use crate::task::DRAWER_DONE_MARGIN;

/// `rollout --bag` settings.
#[derive(Clone, Debug)]
pub struct RecordConfig {
    /// Length of the recording (s).
    pub duration: f64,
    /// Sample and command rate (Hz); Baxter's SDK default is 100.
    pub rate: f64,
    /// Time of the first sample (s): a robot's clock does not start at zero.
    pub start: f64,
    /// End the pull [`DRAWER_DONE_MARGIN`] short of the drawer's stop instead of at the demonstration's
    /// last waypoint, then let go ([`HOLD_AFTER_PULL`]); `false`: the demonstration as SAC has it.
    pub short_of_stop: bool,
}

/// Control steps the hand holds the bar after the pull, while the drawer comes to rest; then the
/// gripper opens and the arm holds where it is for the rest of the recording.
pub const HOLD_AFTER_PULL: usize = 20;

impl Default for RecordConfig {
    fn default() -> RecordConfig {
        RecordConfig { duration: 10.0, rate: 100.0, start: 1000.0, short_of_stop: true }
    }
}

/// Records the demonstration on the robot `reality` describes (one environment, the config's nominal
/// cabinet moved only by the reality's effects). `tick` is called once per recorded sample.
/// A recording with no samples yet, on the channels the recorders fill: the arm's commands, the
/// gripper's command, the arm and gripper joints, the wrench, the drawer and the endpoint's pose.
fn empty_recording(scene: &crate::physics::Scene<f32>, file: &str) -> Recording {
    let arm: Vec<&str> = scene.arm_dofs.iter().map(|&d| scene.tree.dofs[d].name.as_str()).collect();
    let gripper = scene.tree.dofs[scene.gripper_dof].name.clone();
    let mut joints = arm.clone();
    joints.push(&gripper);
    Recording {
        file: file.into(),
        command: Series::new(&arm),
        gripper_command: Series::new(&["percent"]),
        position: Series::new(&joints),
        velocity: Series::new(&joints),
        effort: Series::new(&joints),
        wrench: Series::new(&["fx", "fy", "fz", "tx", "ty", "tz"]),
        drawer: Series::new(&["opening"]),
        pose: Series::new(&["px", "py", "pz", "qx", "qy", "qz", "qw"]),
        warnings: Vec::new(),
    }
}

pub fn record_demo(
    model: &ModelConfig,
    task: &TaskConfig,
    reality: &Reality,
    rc: &RecordConfig,
    tick: &dyn Fn(),
) -> anyhow::Result<Recording> {
    anyhow::ensure!(
        task.preset == Preset::Released,
        "the recorded demonstration uses the `released` preset's actions; set task.preset = \"released\""
    );
    anyhow::ensure!(rc.rate > 0.0 && rc.duration > 0.0, "the recording needs a positive duration and rate");
    let (scene, nominal) = model.build()?;
    let h = model.physics.physics_dt();
    let mut p = nominal;
    reality.apply_to_params(&scene, h, &mut p)?;
    let frames = TaskFrames::new(&scene)?;
    let mut s = State::at_rest(&scene.reset_configuration());
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let handle_start = features(&scene, &frames, &p, &s).handle_point;
    let dt = model.physics.control_dt as f32;
    let scale = dt * task.action_speed as f32;
    let mut plan = s.q_target;

    let mut rec = empty_recording(&scene, "(recorded demonstration)");
    let g = &scene.tree.dofs[scene.gripper_dof];
    let (g_lo, g_hi) = (g.lower, g.upper);
    let steps = (rc.duration / h).round() as usize;
    let mut next_sample = 0usize;
    let mut last_grip = f64::NAN;
    let mut kin = Kinematics::default();
    let mut a = [0.0f32; 8];
    let mut task = task.clone();
    if rc.short_of_stop {
        // The pull moves the gripper from the grasp waypoint; the drawer follows it by as much.
        let travel = scene.tree.dofs[scene.drawer_dof].upper as f64;
        task.demo.waypoints[2] = task.demo.waypoints[1] + travel - DRAWER_DONE_MARGIN;
    }
    let pull_end = task.demo.phase_steps.iter().sum::<usize>() + task.demo.close_steps;
    let mut released = false;
    for j in 0..=steps {
        let t = j as f64 * h;
        if j % model.physics.substeps == 0 {
            let f = features(&scene, &frames, &p, &s);
            let k = j / model.physics.substeps;
            if !rc.short_of_stop || k < pull_end + HOLD_AFTER_PULL {
                demo_action(&scene, &task, &roots, &plan, &f, handle_start, k, dt, &mut a);
            } else {
                if !released {
                    // Let go where the arm is, not where the pull told it to be: the bar holds the hand
                    // off its command, and a released hand would spring against the bar.
                    released = true;
                    for &d in &scene.arm_dofs {
                        plan[d] = s.q[d] + p.q_offset[d];
                    }
                }
                a = [0.0; 8];
                a[7] = 1.0;
            }
            for (i, &d) in scene.arm_dofs.iter().enumerate() {
                let dof = &scene.tree.dofs[d];
                plan[d] = (plan[d] + scale * a[i].clamp(-1.0, 1.0)).clamp(dof.lower, dof.upper);
            }
            plan[scene.gripper_dof] = g_lo + 0.5 * (a[7].clamp(-1.0, 1.0) + 1.0) * (g_hi - g_lo);
        }
        if t + 1e-9 >= next_sample as f64 / rc.rate {
            let stamp = rc.start + next_sample as f64 / rc.rate;
            measure(&scene, &s, &roots, reality, next_sample, stamp, &mut kin, &mut rec);
            // The command goes out with this sample and the drives act on it from now on.
            rec.command.push(stamp, scene.arm_dofs.iter().map(|&d| plan[d] as f64).collect());
            for &d in &scene.arm_dofs {
                s.q_target[d] = plan[d];
            }
            let grip = (100.0 * (plan[scene.gripper_dof] - g_lo) / (g_hi - g_lo)) as f64;
            if grip != last_grip {
                rec.gripper_command.push(stamp, vec![grip]);
                last_grip = grip;
                s.q_target[scene.gripper_dof] = plan[scene.gripper_dof];
            }
            next_sample += 1;
            tick();
        }
        if j == steps {
            break;
        }
        control_step(&scene, &p, &mut s, h as f32, 1).map_err(|e| {
            anyhow::anyhow!("the recorded robot's solver failed at t = {t:.3} s: {e}; check the reality's effects")
        })?;
    }
    Ok(rec)
}

/// Appends what the robot reports at sample `index` (stamp `stamp`): joint states through the
/// reality's sensor effects and noise, the estimated wrench, the drawer and the end-effector pose.
#[allow(clippy::too_many_arguments)]
fn measure(
    scene: &crate::physics::Scene<f32>,
    s: &State<f32>,
    roots: &[crate::physics::math::Transform<f32>; 2],
    reality: &Reality,
    index: usize,
    stamp: f64,
    kin: &mut Kinematics<f32>,
    rec: &mut Recording,
) {
    let dofs: Vec<usize> = scene.arm_dofs.iter().copied().chain([scene.gripper_dof]).collect();
    let mut m = Sample {
        position: dofs.iter().map(|&d| s.q[d] as f64).collect(),
        velocity: dofs.iter().map(|&d| s.qd[d] as f64).collect(),
        effort: dofs.iter().map(|&d| s.tau_actuator[d] as f64).collect(),
        wrench: s.estimated_wrench.map(|x| x as f64),
        drawer: Some(s.q[scene.drawer_dof] as f64),
    };
    reality.apply_to_sample(index as u64, &mut m);
    rec.position.push(stamp, m.position);
    rec.velocity.push(stamp, m.velocity);
    rec.effort.push(stamp, m.effort);
    rec.wrench.push(stamp, m.wrench.to_vec());
    rec.drawer.push(stamp, vec![m.drawer.unwrap_or(0.0)]);
    forward_kinematics(&scene.tree, roots, &s.q, kin);
    rec.pose.push(stamp, endpoint_pose(scene, kin, &roots[0]));
}

/// Seconds [`record_commands`] holds the first command before recording.
pub const SETTLE: f64 = 2.0;

/// Plays arm position commands (`commands[k]` sent with sample `k`, at `rc.rate`, arm joints in the
/// model's order) on the robot `reality` describes, the gripper held open, and records it as
/// [`record_demo`] does. An excitation sweep ([`super::excite`]) recorded without ROS.
pub fn record_commands(
    model: &ModelConfig,
    reality: &Reality,
    commands: &[Vec<f64>],
    rc: &RecordConfig,
    tick: &dyn Fn(),
) -> anyhow::Result<Recording> {
    anyhow::ensure!(rc.rate > 0.0, "the recording needs a positive rate");
    anyhow::ensure!(!commands.is_empty(), "no commands to play");
    let (scene, nominal) = model.build()?;
    let h = model.physics.physics_dt();
    let mut p = nominal;
    reality.apply_to_params(&scene, h, &mut p)?;
    let n = scene.arm_dofs.len();
    if let Some((k, c)) = commands.iter().enumerate().find(|(_, c)| c.len() != n || c.iter().any(|x| !x.is_finite())) {
        anyhow::bail!("command {k} has {} values (finite ones needed for the {n} arm joints)", c.len());
    }
    let mut q = scene.reset_configuration();
    for (k, &d) in scene.arm_dofs.iter().enumerate() {
        q[d] = commands[0][k] as f32;
    }
    let mut s = State::at_rest(&q);
    s.q_target = s.q;
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let mut rec = empty_recording(&scene, "(recorded commands)");
    // A robot is recorded settled at its first command, not released there: hold it for a while
    // first (a load the model does not know sags the arm).
    for _ in 0..(SETTLE / h).round() as usize {
        control_step(&scene, &p, &mut s, h as f32, 1)
            .map_err(|e| anyhow::anyhow!("the recorded robot's solver failed settling: {e}"))?;
    }
    let mut kin = Kinematics::default();
    let per_sample = 1.0 / (rc.rate * h);
    let mut step = 0usize;
    for (k, c) in commands.iter().enumerate() {
        let stamp = rc.start + k as f64 / rc.rate;
        measure(&scene, &s, &roots, reality, k, stamp, &mut kin, &mut rec);
        rec.command.push(stamp, c.clone());
        for (i, &d) in scene.arm_dofs.iter().enumerate() {
            let dof = &scene.tree.dofs[d];
            s.q_target[d] = (c[i] as f32).clamp(dof.lower, dof.upper);
        }
        tick();
        if k + 1 == commands.len() {
            break;
        }
        // Physics steps up to the next sample's time.
        let until = ((k + 1) as f64 * per_sample).round() as usize;
        while step < until {
            control_step(&scene, &p, &mut s, h as f32, 1).map_err(|e| {
                anyhow::anyhow!(
                    "the recorded robot's solver failed at t = {:.3} s: {e}; check the reality's effects",
                    step as f64 * h
                )
            })?;
            step += 1;
        }
    }
    Ok(rec)
}

/// The end-effector position and orientation (x y z w) in the robot base frame.
fn endpoint_pose(
    scene: &crate::physics::Scene<f32>,
    kin: &Kinematics<f32>,
    base: &crate::physics::math::Transform<f32>,
) -> Vec<f64> {
    let x = &kin.x[scene.endpoint_body];
    let p = base.inv_point(x.point(scene.endpoint_local));
    let r = base.rot.transpose().mul_mat(&x.rot);
    let m = |i: usize, j: usize| r.rows[i].get(j) as f64;
    // Shepperd's method, robust for every rotation.
    let tr = m(0, 0) + m(1, 1) + m(2, 2);
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [(m(2, 1) - m(1, 2)) / s, (m(0, 2) - m(2, 0)) / s, (m(1, 0) - m(0, 1)) / s, 0.25 * s]
    } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
        let s = (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt() * 2.0;
        [0.25 * s, (m(0, 1) + m(1, 0)) / s, (m(0, 2) + m(2, 0)) / s, (m(2, 1) - m(1, 2)) / s]
    } else if m(1, 1) > m(2, 2) {
        let s = (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt() * 2.0;
        [(m(0, 1) + m(1, 0)) / s, 0.25 * s, (m(1, 2) + m(2, 1)) / s, (m(0, 2) - m(2, 0)) / s]
    } else {
        let s = (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt() * 2.0;
        [(m(0, 2) + m(2, 0)) / s, (m(1, 2) + m(2, 1)) / s, 0.25 * s, (m(1, 0) - m(0, 1)) / s]
    };
    vec![p.x as f64, p.y as f64, p.z as f64, q[0], q[1], q[2], q[3]]
}
