//! Force sensing at the end effector: the true contact wrench on the gripper, and an estimate made the
//! way Baxter makes its endpoint wrench, from joint torques through the Jacobian (it has no wrist sensor).

use super::kinematics::{point_jacobian, Kinematics};
use super::math::{cholesky_in_place, cholesky_solve, Real, Transform, Vec3};
use super::scene::{Scene, MAX_CONTACTS};
use super::tree::MAX_DOFS;

/// Sum of contact forces on the robot (force, and torque about the end-effector point), expressed in
/// the robot base frame.
pub fn contact_wrench<T: Real>(
    base: &Transform<T>,
    endpoint: Vec3<T>,
    forces: &[(Vec3<T>, Vec3<T>); MAX_CONTACTS],
    count: usize,
) -> [T; 6] {
    let mut f = Vec3::zero();
    let mut t = Vec3::zero();
    for (force, point) in forces.iter().take(count) {
        f += *force;
        t += (*point - endpoint).cross(*force);
    }
    let (f, t) = (base.rot.tmul_vec(f), base.rot.tmul_vec(t));
    [f.x, f.y, f.z, t.x, t.y, t.z]
}

/// Baxter-style estimate: the torque its model cannot explain, `tau_ext = g_model(q) - tau_actuator`
/// on the arm joints, mapped to a wrench by the damped pseudo-inverse of `J^T` at the end effector.
/// Inertial and damping torques are not modelled, as on the robot, so the estimate is exact only at rest.
pub fn estimated_wrench<T: Real>(
    scene: &Scene<T>,
    kin: &Kinematics<T>,
    base: &Transform<T>,
    endpoint: Vec3<T>,
    gravity_model: &[T],
    tau_actuator: &[T],
) -> [T; 6] {
    let mut lin = [Vec3::zero(); MAX_DOFS];
    let mut ang = [Vec3::zero(); MAX_DOFS];
    point_jacobian(&scene.tree, kin, scene.endpoint_body, endpoint, &mut lin, &mut ang);
    let row = |r: usize, d: usize| if r < 3 { lin[d].get(r) } else { ang[d].get(r - 3) };
    // F = (J J^T + lambda^2 I)^-1 J tau_ext over the arm DOFs.
    let lambda2 = T::of(1e-6);
    let mut a = [T::ZERO; 36];
    let mut y = [T::ZERO; 6];
    for r in 0..6 {
        for c in 0..6 {
            let mut s = T::ZERO;
            for &d in &scene.arm_dofs {
                s += row(r, d) * row(c, d);
            }
            a[r * 6 + c] = s + if r == c { lambda2 } else { T::ZERO };
        }
        for &d in &scene.arm_dofs {
            y[r] += row(r, d) * (gravity_model[d] - tau_actuator[d]);
        }
    }
    if !cholesky_in_place(&mut a, 6, 6) {
        return [T::ZERO; 6];
    }
    cholesky_solve(&a, 6, 6, &mut y);
    let f = base.rot.tmul_vec(Vec3::new(y[0], y[1], y[2]));
    let t = base.rot.tmul_vec(Vec3::new(y[3], y[4], y[5]));
    [f.x, f.y, f.z, t.x, t.y, t.z]
}
