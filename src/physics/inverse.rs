//! The drives inverted at rest: the position command under which the model's robot holds still at a
//! given pose. A robot whose gravity compensation misses part of its weight (a payload, a compensation
//! gain off 1, bodies heavier than the URDF's) or whose encoders are offset settles away from its
//! command; the twin loop sends this command so that the real arm stands where the twin's arm stands.
//!
//! At rest the drive's law (`drives::add_drives`) reads `kp (target - (q + q_offset)) + integral +
//! comp g_model(q) = g(q)`: the position loop (and the integral, where there is one) carries the weight
//! `g(q) - comp g_model(q)` that the compensation leaves over. Solved for the target, each term bounded
//! by the effort limit as the drive bounds it. With the nominal model every offset is zero, exactly.

use super::dynamics::{gravity_model, gravity_torques};
use super::kinematics::{forward_kinematics, Kinematics};
use super::math::Real;
use super::scene::Scene;
use super::state::Params;
use super::step::{base_transform, true_bodies};
use super::tree::MAX_DOFS;

/// The weight (N m or N per DOF) that the robot's gravity compensation leaves to its position loop at
/// pose `q`: the gravity torques of the true bodies less the compensation's share of the robot's own
/// model of them, both as the step computes them. The two sums take the same masses and centres where
/// nothing is scaled and no payload is carried, so that with a gain of 1 the difference is zero to
/// the bit.
pub fn uncompensated_weight<T: Real>(scene: &Scene<T>, p: &Params<T>, q: &[T]) -> [T; MAX_DOFS] {
    let tree = &scene.tree;
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let mut kin = Kinematics::default();
    forward_kinematics(tree, &roots, q, &mut kin);
    let (mut g_model, mut g_true) = ([T::ZERO; MAX_DOFS], [T::ZERO; MAX_DOFS]);
    gravity_model(tree, &kin, scene.gravity, &mut g_model);
    gravity_torques(tree, &kin, &true_bodies(scene, p, &kin), scene.gravity, &mut g_true);
    let mut left = [T::ZERO; MAX_DOFS];
    for &d in &scene.robot_dofs {
        left[d] = g_true[d] - p.gravity_comp * g_model[d];
    }
    left
}

/// The command minus the pose (rad or m per DOF) that holds the robot still at `q`: the encoder offset
/// the drive closes on, plus the position error whose `kp` carries the weight the compensation leaves
/// over (none where an integral term carries it, up to the effort limit). Zero for passive DOFs.
pub fn holding_offset<T: Real>(scene: &Scene<T>, p: &Params<T>, q: &[T]) -> [T; MAX_DOFS] {
    let weight = uncompensated_weight(scene, p, q);
    let mut offset = [T::ZERO; MAX_DOFS];
    for &d in &scene.robot_dofs {
        let effort = scene.tree.dofs[d].effort;
        let by_integral = if p.integral_rate > T::ZERO { weight[d].clamp(-effort, effort) } else { T::ZERO };
        let by_position = (weight[d] - by_integral).clamp(-effort, effort);
        let error = if p.kp[d] > T::ZERO && by_position != T::ZERO { by_position / p.kp[d] } else { T::ZERO };
        offset[d] = p.q_offset[d] + error;
    }
    offset
}
