//! Rigid-body dynamics in the world frame: the joint-space mass matrix by the composite-rigid-body
//! algorithm (CRBA), bias forces by recursive Newton-Euler (RNEA), gravity torques, forward dynamics.
//! Moment arms are taken about each body's own joint or its subtree's centre of mass, never about the
//! world origin, so that f32 keeps its digits for the small wrist terms.

use super::kinematics::{joint_coordinate, Kinematics};
use super::math::{cholesky_in_place, cholesky_solve, Mat3, Real, Vec3};
use super::tree::{BodyInertia, Tree, MAX_BODIES, MAX_DOFS};
use crate::model::JointKind;

/// Row stride of the dense DOF matrices.
pub const STRIDE: usize = MAX_DOFS;
pub type DofMatrix<T> = [T; MAX_DOFS * MAX_DOFS];

/// A body's mass in the world frame: mass, centre of mass, inertia about the centre of mass.
#[derive(Clone, Copy, Debug, Default)]
pub struct WorldInertia<T> {
    pub mass: T,
    pub com: Vec3<T>,
    pub inertia: Mat3<T>,
}

impl<T: Real> WorldInertia<T> {
    /// Two bodies as one (parallel-axis theorem about the combined centre of mass).
    pub fn combine(&self, o: &Self) -> Self {
        let mass = self.mass + o.mass;
        if !(mass > T::ZERO) {
            return *self;
        }
        let com = (self.com * self.mass + o.com * o.mass) * (T::ONE / mass);
        let inertia = self
            .inertia
            .add(&Mat3::parallel_axis(self.mass, self.com - com))
            .add(&o.inertia)
            .add(&Mat3::parallel_axis(o.mass, o.com - com));
        WorldInertia { mass, com, inertia }
    }
}

pub fn world_inertias<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    inertias: &[BodyInertia<T>],
    out: &mut [WorldInertia<T>; MAX_BODIES],
) {
    for b in 0..tree.n_bodies() {
        let i = &inertias[b];
        let x = &kin.x[b];
        out[b] = WorldInertia { mass: i.mass, com: x.point(i.com), inertia: Mat3::rotate_tensor(&x.rot, &i.inertia) };
    }
}

/// Joint-space mass matrix `M` (row stride [`STRIDE`]) over the tree's DOFs. For a joint `j` and an
/// ancestor-or-self joint `i`, `M_ij` is the generalised force at `i` of the momentum that the composite
/// body below `j` gets from a unit rate of `j`; mimic joints add with their gains.
pub fn mass_matrix<T: Real>(tree: &Tree<T>, kin: &Kinematics<T>, world: &[WorldInertia<T>; MAX_BODIES], m: &mut DofMatrix<T>) {
    let n = tree.n_dofs();
    for r in 0..n {
        for c in 0..n {
            m[r * STRIDE + c] = T::ZERO;
        }
    }
    let mut composite = *world;
    for b in (0..tree.n_bodies()).rev() {
        if let Some(p) = tree.bodies[b].parent {
            composite[p] = composite[p].combine(&composite[b]);
        }
    }
    for j in 0..tree.n_bodies() {
        let bj = &tree.bodies[j];
        if bj.parent.is_none() {
            continue;
        }
        let s = &composite[j];
        let aj = kin.axis[j];
        let (lin_momentum, ang_momentum_com) = match bj.kind.unwrap() {
            JointKind::Revolute => (aj.cross(s.com - kin.x[j].pos) * s.mass, s.inertia.mul_vec(aj)),
            JointKind::Prismatic => (aj * s.mass, Vec3::zero()),
        };
        let mut i = j;
        loop {
            let bi = &tree.bodies[i];
            let Some(parent) = bi.parent else { break };
            let ai = kin.axis[i];
            let mij = match bi.kind.unwrap() {
                JointKind::Revolute => ai.dot(ang_momentum_com + (s.com - kin.x[i].pos).cross(lin_momentum)),
                JointKind::Prismatic => ai.dot(lin_momentum),
            };
            let v = mij * bi.gain * bj.gain;
            m[bi.dof * STRIDE + bj.dof] += v;
            if i != j {
                m[bj.dof * STRIDE + bi.dof] += v;
            }
            i = parent;
        }
    }
}

/// Recursive Newton-Euler: the DOF forces `tau` that give accelerations `qdd` at velocities `qd` under
/// `gravity` (world, m/s^2), that is `M qdd + c(q, qd) + g(q)`. With `qdd = 0` this is the bias force.
pub fn inverse_dynamics<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    world: &[WorldInertia<T>; MAX_BODIES],
    qd: &[T],
    qdd: &[T],
    gravity: Vec3<T>,
    tau: &mut [T],
) {
    let nb = tree.n_bodies();
    // Angular velocity, angular acceleration, and linear acceleration of the body origin; the roots
    // accelerate upwards at g, which stands for gravity acting on every body.
    let mut w = [Vec3::zero(); MAX_BODIES];
    let mut dw = [Vec3::zero(); MAX_BODIES];
    let mut acc = [Vec3::zero(); MAX_BODIES];
    let mut f = [Vec3::zero(); MAX_BODIES];
    let mut n = [Vec3::zero(); MAX_BODIES];
    for b in 0..nb {
        let body = &tree.bodies[b];
        let Some(p) = body.parent else {
            acc[b] = -gravity;
            continue;
        };
        let rate = qd[body.dof] * body.gain;
        let accel = qdd[body.dof] * body.gain;
        let a = kin.axis[b];
        let r = kin.x[b].pos - kin.x[p].pos;
        let base = acc[p] + dw[p].cross(r) + w[p].cross(w[p].cross(r));
        match body.kind.unwrap() {
            JointKind::Revolute => {
                w[b] = w[p] + a * rate;
                dw[b] = dw[p] + w[p].cross(a * rate) + a * accel;
                acc[b] = base;
            }
            JointKind::Prismatic => {
                w[b] = w[p];
                dw[b] = dw[p];
                acc[b] = base + a * accel + w[p].cross(a * rate) * T::of(2.0);
            }
        }
        let wi = &world[b];
        let rc = wi.com - kin.x[b].pos;
        let acom = acc[b] + dw[b].cross(rc) + w[b].cross(w[b].cross(rc));
        let force = acom * wi.mass;
        let iw = wi.inertia.mul_vec(w[b]);
        f[b] = force;
        n[b] = wi.inertia.mul_vec(dw[b]) + w[b].cross(iw) + rc.cross(force);
    }
    for d in tau.iter_mut().take(tree.n_dofs()) {
        *d = T::ZERO;
    }
    for b in (0..nb).rev() {
        let body = &tree.bodies[b];
        let Some(p) = body.parent else { continue };
        let a = kin.axis[b];
        let t = match body.kind.unwrap() {
            JointKind::Revolute => a.dot(n[b]),
            JointKind::Prismatic => a.dot(f[b]),
        };
        tau[body.dof] += t * body.gain;
        if tree.bodies[p].parent.is_some() {
            let r = kin.x[b].pos - kin.x[p].pos;
            let (fb, nb_) = (f[b], n[b]);
            f[p] += fb;
            n[p] += nb_ + r.cross(fb);
        }
    }
}

/// Bias forces `c(q, qd) + g(q)`: inverse dynamics at zero acceleration.
pub fn bias_forces<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    world: &[WorldInertia<T>; MAX_BODIES],
    qd: &[T],
    gravity: Vec3<T>,
    tau: &mut [T],
) {
    let zero = [T::ZERO; MAX_DOFS];
    inverse_dynamics(tree, kin, world, qd, &zero, gravity, tau);
}

/// Gravity torques `g(q)` alone (the joint forces that hold the bodies still), from subtree masses and
/// first moments: O(bodies), no velocities.
pub fn gravity_torques<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    world: &[WorldInertia<T>; MAX_BODIES],
    gravity: Vec3<T>,
    tau: &mut [T],
) {
    let mut mass = [T::ZERO; MAX_BODIES];
    let mut moment = [Vec3::zero(); MAX_BODIES];
    for b in 0..tree.n_bodies() {
        mass[b] = world[b].mass;
        moment[b] = world[b].com * world[b].mass;
    }
    for d in tau.iter_mut().take(tree.n_dofs()) {
        *d = T::ZERO;
    }
    for b in (0..tree.n_bodies()).rev() {
        let body = &tree.bodies[b];
        let Some(p) = body.parent else { continue };
        let a = kin.axis[b];
        let weight = -gravity;
        let t = match body.kind.unwrap() {
            JointKind::Revolute => a.dot((moment[b] - kin.x[b].pos * mass[b]).cross(weight)),
            JointKind::Prismatic => a.dot(weight * mass[b]),
        };
        tau[body.dof] += t * body.gain;
        let (mb, hb) = (mass[b], moment[b]);
        mass[p] += mb;
        moment[p] += hb;
    }
}

/// Gravity torques of the robot's own nominal model (masses unscaled, no payload: what its gravity
/// compensation assumes), as `gravity_model` in `dynamics.wgsl`.
pub fn gravity_model<T: Real>(tree: &Tree<T>, kin: &Kinematics<T>, gravity: Vec3<T>, tau: &mut [T]) {
    let mut nominal = [WorldInertia::default(); MAX_BODIES];
    for (b, body) in tree.bodies.iter().enumerate() {
        nominal[b] = WorldInertia { mass: body.inertia.mass, com: kin.x[b].point(body.inertia.com), inertia: Mat3::zero() };
    }
    gravity_torques(tree, kin, &nominal, gravity, tau);
}

/// Forward dynamics of the rigid bodies alone: `qdd = M^-1 (tau - c - g)`. Returns false if the mass
/// matrix is not positive definite.
pub fn forward_dynamics<T: Real>(
    tree: &Tree<T>,
    kin: &Kinematics<T>,
    world: &[WorldInertia<T>; MAX_BODIES],
    qd: &[T],
    tau: &[T],
    gravity: Vec3<T>,
    qdd: &mut [T],
) -> bool {
    let n = tree.n_dofs();
    let mut m = [T::ZERO; MAX_DOFS * MAX_DOFS];
    mass_matrix(tree, kin, world, &mut m);
    let mut bias = [T::ZERO; MAX_DOFS];
    bias_forces(tree, kin, world, qd, gravity, &mut bias);
    for d in 0..n {
        qdd[d] = tau[d] - bias[d];
    }
    if !cholesky_in_place(&mut m, n, STRIDE) {
        return false;
    }
    cholesky_solve(&m, n, STRIDE, qdd);
    true
}

/// Joint coordinate of every body (handy for reports): `q_joint[b]`, zero for roots.
pub fn joint_coordinates<T: Real>(tree: &Tree<T>, q: &[T]) -> [T; MAX_BODIES] {
    let mut out = [T::ZERO; MAX_BODIES];
    for b in 0..tree.n_bodies() {
        if tree.bodies[b].parent.is_some() {
            out[b] = joint_coordinate(tree, b, q);
        }
    }
    out
}
