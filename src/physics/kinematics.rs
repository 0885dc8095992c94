//! Forward kinematics, point Jacobians and damped-least-squares inverse kinematics (world frame).

use super::math::{Mat3, Real, Transform, Vec3};
use super::tree::{Tree, MAX_BODIES, MAX_DOFS};
use crate::model::JointKind;

/// Poses and joint axes of every body, in the world frame.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<T> {
    /// Body frames.
    pub x: [Transform<T>; MAX_BODIES],
    /// Joint axis of each non-root body; the joint passes through `x[b].pos`.
    pub axis: [Vec3<T>; MAX_BODIES],
}

impl<T: Real> Default for Kinematics<T> {
    fn default() -> Self {
        Kinematics { x: [Transform::identity(); MAX_BODIES], axis: [Vec3::zero(); MAX_BODIES] }
    }
}

/// Joint coordinate of body `b` from the DOF vector (mimics follow their DOF).
#[inline(always)]
pub fn joint_coordinate<T: Real>(tree: &Tree<T>, b: usize, q: &[T]) -> T {
    let body = &tree.bodies[b];
    body.gain * q[body.dof] + body.offset
}

/// Body frames from root poses and DOF positions.
pub fn forward_kinematics<T: Real>(tree: &Tree<T>, roots: &[Transform<T>], q: &[T], kin: &mut Kinematics<T>) {
    for (b, body) in tree.bodies.iter().enumerate() {
        let Some(parent) = body.parent else {
            kin.x[b] = roots[body.root.unwrap()];
            continue;
        };
        let frame = kin.x[parent].compose(&body.origin);
        let qj = joint_coordinate(tree, b, q);
        kin.axis[b] = frame.rot.mul_vec(body.axis);
        kin.x[b] = match body.kind.unwrap() {
            JointKind::Revolute => Transform { rot: frame.rot.mul_mat(&Mat3::from_axis_angle(body.axis, qj)), pos: frame.pos },
            JointKind::Prismatic => Transform { rot: frame.rot, pos: frame.pos + kin.axis[b] * qj },
        };
    }
}

/// Linear and angular Jacobian columns (one per DOF) of the world point `p` rigidly attached to `body`:
/// `v_p = sum_d lin[d] qd[d]`, `omega = sum_d ang[d] qd[d]`. Columns of DOFs that do not move the body are
/// zero.
pub fn point_jacobian<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    body: usize,
    p: Vec3<T>,
    lin: &mut [Vec3<T>; MAX_DOFS],
    ang: &mut [Vec3<T>; MAX_DOFS],
) {
    for d in 0..tree.n_dofs() {
        lin[d] = Vec3::zero();
        ang[d] = Vec3::zero();
    }
    let mut b = body;
    while let Some(parent) = tree.bodies[b].parent {
        let jb = &tree.bodies[b];
        let a = kin.axis[b];
        match jb.kind.unwrap() {
            JointKind::Revolute => {
                lin[jb.dof] += a.cross(p - kin.x[b].pos) * jb.gain;
                ang[jb.dof] += a * jb.gain;
            }
            JointKind::Prismatic => lin[jb.dof] += a * jb.gain,
        }
        b = parent;
    }
}

/// Velocity of the world point `p` on `body`.
pub fn point_velocity<T: Real>(tree: &Tree<T>, kin: &Kinematics<T>, body: usize, p: Vec3<T>, qd: &[T]) -> Vec3<T> {
    let mut v = Vec3::zero();
    let mut b = body;
    while let Some(parent) = tree.bodies[b].parent {
        let jb = &tree.bodies[b];
        let rate = qd[jb.dof] * jb.gain;
        match jb.kind.unwrap() {
            JointKind::Revolute => v += kin.axis[b].cross(p - kin.x[b].pos) * rate,
            JointKind::Prismatic => v += kin.axis[b] * rate,
        }
        b = parent;
    }
    v
}

/// A target for [`solve_ik`]: the point `local` of `body` at `position`; and, if given, the body's
/// orientation equal to `rotation` (world frame).
pub struct IkTarget<T> {
    pub body: usize,
    pub local: Vec3<T>,
    pub position: Vec3<T>,
    pub rotation: Option<Mat3<T>>,
}

/// Damped least squares (Levenberg-Marquardt in joint space): `dq = J^T (J J^T + lambda^2 I)^-1 e`,
/// over the DOFs in `active`, clamped to the joint limits after every iteration. Returns the final
/// position error (m) and orientation error (rad).
pub fn solve_ik<T: Real>(
    tree: &Tree<T>,
    roots: &[Transform<T>],
    q: &mut [T],
    active: &[usize],
    target: &IkTarget<T>,
    lambda: T,
    iterations: usize,
) -> (T, T) {
    let mut kin = Kinematics::default();
    let mut lin = [Vec3::zero(); MAX_DOFS];
    let mut ang = [Vec3::zero(); MAX_DOFS];
    let rows = if target.rotation.is_some() { 6 } else { 3 };
    let mut errors = (T::ZERO, T::ZERO);
    for _ in 0..=iterations {
        forward_kinematics(tree, roots, q, &mut kin);
        let x = kin.x[target.body];
        let p = x.point(target.local);
        let ep = target.position - p;
        // Orientation error as the rotation vector of R_target R^T (small-angle form from the skew part).
        let er = match &target.rotation {
            Some(r) => {
                let m = r.mul_mat(&x.rot.transpose());
                let v = Vec3::new(m.rows[2].y - m.rows[1].z, m.rows[0].z - m.rows[2].x, m.rows[1].x - m.rows[0].y) * T::of(0.5);
                let trace = m.rows[0].x + m.rows[1].y + m.rows[2].z;
                let angle = (v.length()).max(T::ZERO);
                // Near a half turn the skew part vanishes: push along any axis of the symmetric part.
                if trace < T::of(-0.99) && angle < T::of(0.1) {
                    Vec3::new(T::ONE, T::ZERO, T::ZERO)
                } else {
                    v
                }
            }
            None => Vec3::zero(),
        };
        errors = (ep.length(), er.length());
        if errors.0 < T::of(1e-7) && errors.1 < T::of(1e-7) {
            break;
        }
        point_jacobian(tree, &kin, target.body, p, &mut lin, &mut ang);
        let e = [ep.x, ep.y, ep.z, er.x, er.y, er.z];
        let row = |r: usize, d: usize| if r < 3 { lin[d].get(r) } else { ang[d].get(r - 3) };
        // A = J J^T + lambda^2 I (rows x rows), solve A y = e, dq = J^T y.
        let mut a = [T::ZERO; 36];
        for i in 0..rows {
            for j in 0..rows {
                let mut s = T::ZERO;
                for &d in active {
                    s += row(i, d) * row(j, d);
                }
                a[i * 6 + j] = s + if i == j { lambda * lambda } else { T::ZERO };
            }
        }
        let mut y = e;
        if !super::math::cholesky_in_place(&mut a, rows, 6) {
            break;
        }
        super::math::cholesky_solve(&a, rows, 6, &mut y);
        for &d in active {
            let mut dq = T::ZERO;
            for (r, yr) in y.iter().enumerate().take(rows) {
                dq += row(r, d) * *yr;
            }
            let dof = &tree.dofs[d];
            q[d] = (q[d] + dq).clamp(dof.lower, dof.upper);
        }
    }
    errors
}
