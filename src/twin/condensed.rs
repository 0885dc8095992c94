//! The Twin-Net's condensed observation o(t) = {Fx, Fy, Fz, s(t)}: what a robot measures without
//! knowing where the handle is.
//!
//! - F: the end-effector force Baxter reports (estimated from joint torques), robot base frame (N);
//! - s(t), the robot's own state, five numbers: the end-effector point's linear velocity in the robot
//!   base frame (m/s, from the measured joint positions and velocities through the model's kinematics),
//!   the gripper's measured opening and its commanded opening (fractions of the stroke, 0 closed, 1
//!   open).
//!
//! Force tells touch from free motion; the gripper's opening tells a hand closed on the bar from one
//! closed on air (the force on a held, unmoving drawer is near zero either way); the velocity tells a
//! pull that moves the drawer from one that does not. Joint angles are left out on purpose: where the
//! arm is depends on where the cabinet stands, which is exactly what the Twin module doubts.
//!
//! The simulator (the Twin-Net's dataset) and the robot (the Twin module) condense through this one
//! function, so that the network sees the same quantities in both.

use crate::physics::kinematics::{forward_kinematics, point_velocity, Kinematics};
use crate::physics::math::Vec3;
use crate::physics::step::base_transform;
use crate::physics::tree::MAX_DOFS;
use crate::physics::{Params, Scene};

pub const CONDENSED_DIM: usize = 8;
/// The paper's history length T.
pub const HISTORY: usize = 8;

/// Scales that bring each component to order one before the network: 20 N, 0.2 m/s, the fractions as
/// they are (centred).
pub fn normalise(o: &[f32; CONDENSED_DIM]) -> [f32; CONDENSED_DIM] {
    let mut n = [0.0; CONDENSED_DIM];
    for i in 0..3 {
        n[i] = o[i] / 20.0;
        n[3 + i] = o[3 + i] / 0.2;
    }
    n[6] = 2.0 * o[6] - 1.0;
    n[7] = 2.0 * o[7] - 1.0;
    n
}

/// What one measurement is made of, in the model's terms.
pub struct Measured<'a> {
    /// Force on the end effector, robot base frame (N).
    pub force: [f64; 3],
    /// Arm joint positions and velocities in the model's arm order (rad, rad/s).
    pub arm_q: &'a [f64],
    pub arm_qd: &'a [f64],
    /// The gripper's measured and commanded opening (fractions of the stroke, 0 closed .. 1 open): Baxter
    /// reports the measured one in percent on the gripper's state; a simulator has it from the finger
    /// joint ([`Condenser::gripper_fraction`]).
    pub gripper_opening: f64,
    pub gripper_command: f64,
}

pub struct Condenser {
    scene: std::sync::Arc<Scene<f32>>,
    robot_base: [f32; 4],
    cabinet_base: [f32; 4],
}

impl Condenser {
    /// The robot base comes from `params`; the cabinet's position does not enter.
    pub fn new(scene: std::sync::Arc<Scene<f32>>, params: &Params<f32>) -> Condenser {
        Condenser { scene, robot_base: params.robot_base, cabinet_base: params.cabinet_base }
    }

    pub fn gripper_fraction(&self, q: f64) -> f64 {
        let g = &self.scene.tree.dofs[self.scene.gripper_dof];
        ((q - g.lower as f64) / (g.upper - g.lower) as f64).clamp(0.0, 1.0)
    }

    pub fn condense(&self, m: &Measured) -> [f32; CONDENSED_DIM] {
        let scene = &self.scene;
        let (mut q, mut qd) = ([0.0f32; MAX_DOFS], [0.0f32; MAX_DOFS]);
        for (i, &d) in scene.arm_dofs.iter().enumerate() {
            q[d] = m.arm_q[i] as f32;
            qd[d] = m.arm_qd[i] as f32;
        }
        let roots = [base_transform(&self.robot_base), base_transform(&self.cabinet_base)];
        let mut kin = Kinematics::default();
        forward_kinematics(&scene.tree, &roots, &q, &mut kin);
        let point: Vec3<f32> = kin.x[scene.endpoint_body].point(scene.endpoint_local);
        let v = roots[0].rot.tmul_vec(point_velocity(&scene.tree, &kin, scene.endpoint_body, point, &qd));
        [
            m.force[0] as f32,
            m.force[1] as f32,
            m.force[2] as f32,
            v.x,
            v.y,
            v.z,
            m.gripper_opening.clamp(0.0, 1.0) as f32,
            m.gripper_command.clamp(0.0, 1.0) as f32,
        ]
    }
}

/// The network's input for the last `HISTORY` condensed observations (oldest first), normalised; a
/// history shorter than T is padded at the front with its oldest entry.
pub fn window(history: &[[f32; CONDENSED_DIM]]) -> Vec<f32> {
    let mut out = Vec::with_capacity(HISTORY * CONDENSED_DIM);
    let n = history.len();
    for k in 0..HISTORY {
        let i = (n + k).saturating_sub(HISTORY).min(n.saturating_sub(1));
        out.extend_from_slice(&normalise(&history[i]));
    }
    out
}
