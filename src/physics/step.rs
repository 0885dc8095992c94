//! One physics step and one control step of one environment, the stages in MuJoCo's order: kinematics,
//! dynamics, drives, contacts, the implicit velocity solve with joint constraints, integration, sensing.

use super::contacts::{add_contacts, finish_contacts, Contacts};
use super::drives::{add_drives, applied_torque, filter_velocity, integrate_error, joint_rows, JointRow};
use super::dynamics::{bias_forces, gravity_model, mass_matrix, world_inertias, WorldInertia};
use super::integration::{integrate_positions, project_joint_rows, solve_velocity};
use super::kinematics::{forward_kinematics, point_jacobian, Kinematics};
use super::math::{Mat3, Real, Transform, Vec3};
use super::scene::{Scene, MAX_CONTACTS};
use super::sensing::{contact_wrench, estimated_wrench};
use super::state::{Params, State, MAX_DELAY};
use super::tree::{BodyInertia, MAX_BODIES, MAX_DOFS};

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StepError {
    #[error("an input (target, applied force or external force) is NaN or infinite")]
    NonFiniteInput,
    #[error("the state is no longer finite (an explosion)")]
    NotFinite,
    #[error("the system matrix lost positive definiteness (a broken parameter such as a negative mass or gain)")]
    NotPositiveDefinite,
}

pub fn base_transform<T: Real>(b: &[T; 4]) -> Transform<T> {
    let z = Vec3::new(T::ZERO, T::ZERO, T::ONE);
    Transform { rot: Mat3::from_axis_angle(z, b[3]), pos: Vec3::new(b[0], b[1], b[2]) }
}

/// The bodies as they are (masses and inertias scaled by the parameters, the payload on the
/// end-effector body) in the world frame at `kin`; `step.wgsl` does the same in `world_inertias` and
/// after it. The robot's own model of them is [`gravity_model`].
pub fn true_bodies<T: Real>(scene: &Scene<T>, p: &Params<T>, kin: &Kinematics<T>) -> [WorldInertia<T>; MAX_BODIES] {
    let tree = &scene.tree;
    let mut inertias = [BodyInertia::default(); MAX_BODIES];
    for (b, body) in tree.bodies.iter().enumerate() {
        let i = &body.inertia;
        let ms = p.mass_scale[b];
        inertias[b] = BodyInertia { mass: i.mass * ms, com: i.com, inertia: i.inertia.scale(ms * p.inertia_scale[b]) };
    }
    let mut world = [WorldInertia::default(); MAX_BODIES];
    world_inertias(tree, kin, &inertias, &mut world);
    if p.payload_mass > T::ZERO {
        let e = scene.endpoint_body;
        let point =
            WorldInertia { mass: p.payload_mass, com: kin.x[e].point(Vec3::from_array(p.payload_com)), inertia: Mat3::zero() };
        world[e] = world[e].combine(&point);
    }
    world
}

/// Advances one control step: `substeps` physics steps of `h`; the sensors are read on the last.
pub fn control_step<T: Real>(scene: &Scene<T>, p: &Params<T>, s: &mut State<T>, h: T, substeps: usize) -> Result<(), StepError> {
    for k in 0..substeps {
        physics_step(scene, p, s, h, k + 1 == substeps)?;
    }
    Ok(())
}

pub fn physics_step<T: Real>(scene: &Scene<T>, p: &Params<T>, s: &mut State<T>, h: T, sense: bool) -> Result<(), StepError> {
    let tree = &scene.tree;
    let n = tree.n_dofs();
    if !(0..n).all(|d| s.q_target[d].is_finite() && s.applied[d].is_finite()) || !s.ext_force.iter().all(|f| f.is_finite()) {
        return Err(StepError::NonFiniteInput);
    }

    // Actuation delay: the drives see the target written `delay` physics steps ago.
    let head = (s.head.to_f64() as usize + 1) % MAX_DELAY;
    s.head = T::of(head as f64);
    s.history[head] = s.q_target;
    let delay = (p.delay.to_f64().max(0.0) as usize).min(MAX_DELAY - 1);
    let delayed = s.history[(head + MAX_DELAY - delay) % MAX_DELAY];

    // Kinematics.
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let mut kin = Kinematics::default();
    forward_kinematics(tree, &roots, &s.q, &mut kin);

    // Dynamics: the true bodies (scaled, with the payload) and the robot's own nominal gravity model.
    let world = true_bodies(scene, p, &kin);
    let mut a = [T::ZERO; MAX_DOFS * MAX_DOFS];
    mass_matrix(tree, &kin, &world, &mut a);
    let mut bias = [T::ZERO; MAX_DOFS];
    bias_forces(tree, &kin, &world, &s.qd, scene.gravity, &mut bias);
    let mut g_model = [T::ZERO; MAX_DOFS];
    gravity_model(tree, &kin, scene.gravity, &mut g_model);
    let mut comp = [T::ZERO; MAX_DOFS];
    for &d in &scene.robot_dofs {
        comp[d] = p.gravity_comp * g_model[d];
    }

    let mut rhs = [T::ZERO; MAX_DOFS];
    for d in 0..n {
        rhs[d] = h * (s.applied[d] - bias[d]);
    }
    let endpoint = kin.x[scene.endpoint_body].point(scene.endpoint_local);
    let ext = Vec3::from_array(s.ext_force);
    if ext.length_squared() > T::ZERO {
        let mut lin = [Vec3::zero(); MAX_DOFS];
        let mut ang = [Vec3::zero(); MAX_DOFS];
        point_jacobian(tree, &kin, scene.endpoint_body, endpoint, &mut lin, &mut ang);
        for d in 0..n {
            rhs[d] += h * lin[d].dot(ext);
        }
    }

    // Drives and contacts, linearised into A and rhs.
    let drives = add_drives(scene, p, &s.q, &s.qd, &s.qd_filtered, &s.integral, &delayed, &comp, h, &mut a, &mut rhs);
    let mut contacts = Contacts { active: [None; MAX_CONTACTS], count: 0 };
    add_contacts(scene, p, &kin, s, h, &mut a, &mut rhs, &mut contacts);

    // Velocity solve, joint constraints, integration.
    if !solve_velocity(&mut a, n, &mut rhs) {
        return Err(StepError::NotPositiveDefinite);
    }
    let qd_old = s.qd;
    let mut qd = [T::ZERO; MAX_DOFS];
    for d in 0..n {
        qd[d] = s.qd[d] + rhs[d];
    }
    let mut rows = [JointRow { dof: 0, lo: T::ZERO, hi: T::ZERO, target_velocity: T::ZERO }; 2 * MAX_DOFS];
    let nrows = joint_rows(scene, p, &s.q, &qd, h, &mut rows);
    project_joint_rows(&a, n, &rows[..nrows], &mut qd);
    let mut forces = [(Vec3::zero(), Vec3::zero()); MAX_CONTACTS];
    let nforces = finish_contacts(scene, p, &contacts, h, &qd, s, &mut forces);
    applied_torque(scene, p, &drives, &qd_old, &qd, h, &mut s.tau_actuator);
    filter_velocity(p, h, &qd, &mut s.qd_filtered);
    s.qd = qd;
    integrate_positions(&mut s.q, &qd, n, h);
    integrate_error(scene, p, h, &delayed, &s.q, &mut s.integral);
    if !(0..n).all(|d| s.q[d].is_finite() && s.qd[d].is_finite()) {
        return Err(StepError::NotFinite);
    }

    if sense {
        s.contact_wrench = contact_wrench(&roots[0], endpoint, &forces, nforces);
        s.estimated_wrench = estimated_wrench(scene, &kin, &roots[0], endpoint, &g_model, &s.tau_actuator);
    }
    Ok(())
}
