//! What the task reads off the simulator: the points and frames of the released code (finger points,
//! grasp point, handle grasp point, gripper and drawer axes) and the two observation presets, positions
//! in the robot base frame.

use super::config::Preset;
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::math::{Transform, Vec3};
use crate::physics::scene::{Scene, ROBOT};
use crate::physics::step::base_transform;
use crate::physics::{Params, State};

pub const OBS_DIM: usize = 16;

/// Scene indices the task needs, looked up once by name.
#[derive(Clone, Debug)]
pub struct TaskFrames {
    pub left_finger: usize,
    pub right_finger: usize,
    pub wrist: usize,
    pub right_finger_dof_gain: f32,
    /// The handle bar's centre in the drawer body frame.
    pub handle_body: usize,
    pub handle_local: Transform<f32>,
    pub drawer_body: usize,
    /// Arm DOFs the paper preset drives (all but e0, which it holds at its reset angle).
    pub paper_dofs: Vec<usize>,
}

impl TaskFrames {
    pub fn new(scene: &Scene<f32>) -> anyhow::Result<TaskFrames> {
        let link = |name: &str| {
            scene.tree.link(ROBOT, name).map(|(b, _)| b).ok_or_else(|| anyhow::anyhow!("task: the robot has no link '{name}'"))
        };
        let h =
            scene.handle_collider.ok_or_else(|| anyhow::anyhow!("task: the scene has no handle (a capsule on the cabinet)"))?;
        let right_finger = link("right_gripper_r_finger")?;
        let e0 = scene.tree.dof_index("right_e0");
        Ok(TaskFrames {
            left_finger: link("right_gripper_l_finger")?,
            right_finger,
            wrist: link("right_wrist")?,
            right_finger_dof_gain: scene.tree.bodies[right_finger].gain,
            handle_body: scene.colliders[h].body,
            handle_local: scene.colliders[h].pose,
            drawer_body: scene.tree.dofs[scene.drawer_dof].body,
            paper_dofs: scene.arm_dofs.iter().copied().filter(|d| Some(*d) != e0).collect(),
        })
    }
}

/// The geometric quantities of one environment, world frame.
#[derive(Clone, Copy, Debug)]
pub struct Features {
    pub base: Transform<f32>,
    pub left_point: Vec3<f32>,
    pub right_point: Vec3<f32>,
    pub grasp_point: Vec3<f32>,
    pub handle_point: Vec3<f32>,
    /// Gripper axes (end-effector body) and drawer axes.
    pub gripper_y: Vec3<f32>,
    pub gripper_z: Vec3<f32>,
    pub drawer_x: Vec3<f32>,
    pub drawer_z: Vec3<f32>,
    pub opening: f32,
    pub opening_rate: f32,
}

pub fn features(scene: &Scene<f32>, frames: &TaskFrames, p: &Params<f32>, s: &State<f32>) -> Features {
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let mut kin = Kinematics::default();
    forward_kinematics(&scene.tree, &roots, &s.q, &mut kin);
    let wrist = kin.x[frames.wrist].pos;
    // The released code's finger points: 1.55 of the way from the wrist to each finger link.
    let point = |b: usize| kin.x[b].pos * 1.55 - wrist * 0.55;
    let (left_point, right_point) = (point(frames.left_finger), point(frames.right_finger));
    let e = &kin.x[scene.endpoint_body].rot;
    let d = &kin.x[frames.drawer_body].rot;
    Features {
        base: roots[0],
        left_point,
        right_point,
        grasp_point: (left_point + right_point) * 0.5,
        handle_point: kin.x[frames.handle_body].compose(&frames.handle_local).pos,
        gripper_y: e.col(1),
        gripper_z: e.col(2),
        drawer_x: d.col(0),
        drawer_z: d.col(2),
        opening: s.q[scene.drawer_dof],
        opening_rate: s.qd[scene.drawer_dof],
    }
}

/// The observation vector of a preset (before sensor noise).
pub fn observe(preset: Preset, scene: &Scene<f32>, frames: &TaskFrames, s: &State<f32>, f: &Features) -> [f32; OBS_DIM] {
    let mut o = [0.0f32; OBS_DIM];
    let in_base = |v: Vec3<f32>| f.base.rot.tmul_vec(v);
    let at_base = |v: Vec3<f32>| f.base.inv_point(v);
    match preset {
        Preset::Released => {
            // Nine joint positions scaled to [-1, 1] by their limits: seven arm joints, both fingers.
            let scaled = |q: f32, lo: f32, hi: f32| 2.0 * (q - lo) / (hi - lo) - 1.0;
            for (i, &d) in scene.arm_dofs.iter().enumerate() {
                let dof = &scene.tree.dofs[d];
                o[i] = scaled(s.q[d], dof.lower, dof.upper);
            }
            let g = &scene.tree.dofs[scene.gripper_dof];
            let qg = s.q[scene.gripper_dof];
            o[7] = scaled(qg, g.lower, g.upper);
            // The mirrored finger moves over the mirrored range.
            let qr = frames.right_finger_dof_gain * qg;
            let (lo, hi) = (frames.right_finger_dof_gain * g.upper, frames.right_finger_dof_gain * g.lower);
            o[8] = scaled(qr, lo.min(hi), lo.max(hi));
            o[9..12].copy_from_slice(&in_base(f.handle_point - f.grasp_point).to_array());
            o[12..15].copy_from_slice(&in_base(f.left_point - f.right_point).to_array());
            o[15] = f.opening;
        }
        Preset::Paper => {
            for (i, &d) in frames.paper_dofs.iter().enumerate().take(6) {
                o[i] = s.q[d];
            }
            o[6..9].copy_from_slice(&at_base(f.handle_point).to_array());
            o[9..12].copy_from_slice(&at_base(f.left_point).to_array());
            o[12..15].copy_from_slice(&at_base(f.right_point).to_array());
            o[15] = f.opening;
        }
    }
    o
}

/// The observation a policy would get if the handle stood `handle_error` (world frame, m) from where
/// it is: the handle components of a preset move, nothing else does (what a mistaken belief about the
/// cabinet's position changes).
pub fn shift_handle(preset: Preset, base: &Transform<f32>, handle_error: Vec3<f32>, o: &mut [f32; OBS_DIM]) {
    let d = base.rot.tmul_vec(handle_error).to_array();
    let first = match preset {
        Preset::Released => 9,
        Preset::Paper => 6,
    };
    for i in 0..3 {
        o[first + i] += d[i];
    }
}
