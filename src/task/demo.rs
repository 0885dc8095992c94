//! The scripted demonstration of the paper, made in simulation: damped-least-squares IK toward
//! end-effector waypoints in front of the handle, at it (the bar between the open fingers) and behind it,
//! the gripper closing at the handle; expressed in the policy's action space (joint-velocity actions
//! clipped to [-1, 1]) so that its transitions can go into the replay buffer.
//!
//! It knows where the handle truly is (simulator truth, including the randomised cabinet position): a
//! demonstration is made in simulation, not on the robot.

use super::config::{DemoConfig, Preset, TaskConfig};
use super::observation::Features;
use crate::physics::kinematics::{solve_ik, IkTarget};
use crate::physics::math::{Mat3, Transform, Vec3};
use crate::physics::Scene;

/// The demonstration's action for one environment at `step` of its episode. `q_target` is the position
/// target the drives currently hold (the action integrates onto it), `features` the current geometry.
pub fn demo_action(
    scene: &Scene<f32>,
    task: &TaskConfig,
    roots: &[Transform<f32>; 2],
    q_target: &[f32],
    features: &Features,
    handle_at_start: Vec3<f32>,
    step: usize,
    dt: f32,
    action: &mut [f32],
) {
    let c: &DemoConfig = &task.demo;
    let pull = features.drawer_x;
    let [approach, grasp, pull_steps] = c.phase_steps;
    let (waypoint, closed) = if step < approach {
        (handle_at_start + pull * c.waypoints[0] as f32, false)
    } else if step < approach + grasp {
        // A straight line from the pre-grasp point into the grasp over the first 60% of the phase, so
        // that the open fingers pass above and below the bar instead of landing on it.
        let t = ((step - approach) as f32 / (0.6 * grasp as f32).max(1.0)).min(1.0);
        let from = handle_at_start + pull * c.waypoints[0] as f32;
        let to = features.handle_point + pull * c.waypoints[1] as f32;
        (from + (to - from) * t, false)
    } else if step < approach + grasp + c.close_steps {
        (features.handle_point + pull * c.waypoints[1] as f32, true)
    } else {
        // Pull back along the drawer axis from where the handle started; the pull phase's length sets
        // the pace, the drawer's stop ends it.
        let t = ((step - approach - grasp - c.close_steps) as f32 / pull_steps.max(1) as f32).min(1.0);
        let from = handle_at_start + pull * c.waypoints[1] as f32;
        let to = handle_at_start + pull * c.waypoints[2] as f32;
        (from + (to - from) * t, true)
    };
    // Gripper: approach axis into the cabinet (against the pull), fingers above and below the bar.
    let z = -pull;
    let y = features.drawer_z;
    let x = y.cross(z);
    let rot = Mat3 { rows: [Vec3::new(x.x, y.x, z.x), Vec3::new(x.y, y.y, z.y), Vec3::new(x.z, y.z, z.z)] };
    let mut q = q_target.to_vec();
    let target = IkTarget { body: scene.endpoint_body, local: scene.endpoint_local, position: waypoint, rotation: Some(rot) };
    let active: Vec<usize> = match task.preset {
        Preset::Released => scene.arm_dofs.clone(),
        Preset::Paper => scene.arm_dofs.iter().copied().filter(|&d| scene.tree.dofs[d].name != "right_e0").collect(),
    };
    solve_ik(&scene.tree, roots, &mut q, &active, &target, c.lambda as f32, 30);
    // Scale the whole joint step down to the action bound rather than clipping each joint, so the arm
    // keeps the direction the IK chose (clipping joint by joint bends the path).
    let scale = dt * task.action_speed as f32;
    let largest = active.iter().map(|&d| ((q[d] - q_target[d]) / scale).abs()).fold(1.0f32, f32::max);
    for (i, &d) in active.iter().enumerate() {
        action[i] = ((q[d] - q_target[d]) / scale / largest).clamp(-1.0, 1.0);
    }
    if task.preset == Preset::Released {
        action[7] = if closed { -1.0 } else { 1.0 };
    }
}
