//! Contact forces between the gripper and the drawer: a compliant normal spring-damper and, per contact
//! slot, a tangential spring whose stretch is capped at the Coulomb limit (Cundall-Strack). A regularised
//! Coulomb law creeps under a steady pull; the spring holds a grasp without drift.
//!
//! Both laws are linearised into the implicit velocity step: a stiffness `k` along the contact Jacobian
//! `J` adds `(h c + h^2 k) J^T J` to the system matrix, so stiff contacts on light fingers stay stable.

use super::collision::{self, Contact};
use super::dynamics::STRIDE;
use super::kinematics::{point_jacobian, Kinematics};
use super::math::{Real, Transform, Vec3};
use super::scene::{Scene, ShapeT, MAX_CONTACTS};
use super::state::{Params, State};
use super::tree::MAX_DOFS;

/// An active contact during one physics step.
#[derive(Clone, Copy, Debug)]
pub struct ActiveContact<T> {
    pub slot: usize,
    /// Unit normal, world, from the cabinet side towards the robot side.
    pub normal: Vec3<T>,
    /// The contact point (midway between the surfaces), world.
    pub point: Vec3<T>,
    pub penetration: T,
    /// Relative-velocity Jacobian of the robot point with respect to the cabinet point, one column per DOF.
    pub jac: [Vec3<T>; MAX_DOFS],
    /// Tangential spring stretch at the start of the step (in the tangent plane).
    pub spring: Vec3<T>,
    /// The tangential force is explicit (slipping) rather than implicit (sticking).
    pub slipping: bool,
    pub slip_force: Vec3<T>,
}

pub struct Contacts<T> {
    pub active: [Option<ActiveContact<T>>; MAX_CONTACTS],
    pub count: usize,
}

fn shape_of<T: Real>(scene: &Scene<T>, p: &Params<T>, c: usize) -> ShapeT<T> {
    match scene.colliders[c].shape {
        ShapeT::Capsule { .. } if Some(c) == scene.handle_collider => {
            ShapeT::Capsule { radius: p.handle_radius, half_length: p.handle_half_length }
        }
        s => s,
    }
}

/// Narrow phase of one slot: the contact between its robot-side shape (A) and cabinet-side shape (B).
pub fn slot_geometry<T: Real>(scene: &Scene<T>, p: &Params<T>, kin: &Kinematics<T>, slot: usize) -> Contact<T> {
    let s = scene.slots[slot];
    let (ca, cb) = (&scene.colliders[s.a], &scene.colliders[s.b]);
    let xa: Transform<T> = kin.x[ca.body].compose(&ca.pose);
    let xb: Transform<T> = kin.x[cb.body].compose(&cb.pose);
    match (shape_of(scene, p, s.a), shape_of(scene, p, s.b), s.corner) {
        (ShapeT::Box { half: ha }, ShapeT::Box { half: hb }, Some(k)) => {
            let sign = |bit: u8| if k & bit != 0 { T::ONE } else { -T::ONE };
            let corner = Vec3::new(ha.x * sign(1), ha.y * sign(2), ha.z * sign(4));
            collision::point_box(xa.point(corner), &xb, hb)
        }
        (ShapeT::Box { half }, ShapeT::Capsule { radius, half_length }, _) => {
            collision::box_capsule(&xa, half, &xb, radius, half_length)
        }
        (ShapeT::Capsule { radius, half_length }, ShapeT::Box { half }, _) => {
            collision::capsule_box(&xa, radius, half_length, &xb, half)
        }
        (ShapeT::Sphere { radius }, ShapeT::Box { half }, _) => collision::sphere_box(xa.pos, radius, &xb, half),
        (ShapeT::Capsule { radius: ra, half_length: la }, ShapeT::Capsule { radius: rb, half_length: lb }, _) => {
            collision::capsule_capsule(&xa, ra, la, &xb, rb, lb)
        }
        (ShapeT::Sphere { radius: ra }, ShapeT::Capsule { radius: rb, half_length: lb }, _) => {
            collision::capsule_capsule(&xa, ra, T::ZERO, &xb, rb, lb)
        }
        _ => unreachable!("the scene builder admits only the pairs above"),
    }
}

fn boxes_apart<T: Real>(scene: &Scene<T>, kin: &Kinematics<T>, slot: usize) -> bool {
    let s = scene.slots[slot];
    let (ca, cb) = (&scene.colliders[s.a], &scene.colliders[s.b]);
    let (ShapeT::Box { half: ha }, ShapeT::Box { half: hb }) = (ca.shape, cb.shape) else { return false };
    let centre = kin.x[ca.body].point(ca.pose.pos);
    let xb: Transform<T> = kin.x[cb.body].compose(&cb.pose);
    collision::point_box(centre, &xb, hb).distance > ha.length()
}

/// Finds the touching slots and adds their linearised forces to `a` and `rhs`.
#[allow(clippy::too_many_arguments)]
pub fn add_contacts<T: Real>(
    scene: &Scene<T>,
    p: &Params<T>,
    kin: &Kinematics<T>,
    state: &State<T>,
    h: T,
    a: &mut [T],
    rhs: &mut [T],
    out: &mut Contacts<T>,
) {
    let n = scene.n_dofs();
    let cp = &p.contact;
    out.count = 0;
    let mut lin_b = [Vec3::zero(); MAX_DOFS];
    let mut ang = [Vec3::zero(); MAX_DOFS];
    // Corner slots come in groups of eight on one box pair: one query of the box's centre against the
    // other box, inflated by the half diagonal, rules out all eight at once.
    let mut corners_apart = false;
    for slot in 0..scene.slots.len() {
        out.active[slot] = None;
        if let Some(k) = scene.slots[slot].corner {
            if k == 0 {
                corners_apart = boxes_apart(scene, kin, slot);
            }
            if corners_apart {
                continue;
            }
        }
        let geo = slot_geometry(scene, p, kin, slot);
        if !(geo.distance < T::ZERO) {
            continue;
        }
        let s = scene.slots[slot];
        let point = (geo.point_a + geo.point_b) * T::of(0.5);
        let mut jac = [Vec3::zero(); MAX_DOFS];
        point_jacobian(&scene.tree, kin, scene.colliders[s.a].body, point, &mut jac, &mut ang);
        point_jacobian(&scene.tree, kin, scene.colliders[s.b].body, point, &mut lin_b, &mut ang);
        let mut v = Vec3::zero();
        for d in 0..n {
            jac[d] -= lin_b[d];
            v += jac[d] * state.qd[d];
        }
        let nrm = geo.normal;
        let pen = -geo.distance;
        let vn = nrm.dot(v);
        let fn_trial = cp.stiffness * pen - cp.damping * vn;
        if !(fn_trial > T::ZERO) {
            continue;
        }
        let u0 = Vec3::from_array(state.spring[slot]);
        let spring = u0 - nrm * nrm.dot(u0);
        let vt = v - nrm * vn;
        let ft_trial = -(spring * cp.tangential_stiffness) - vt * cp.tangential_damping;
        let cap = cp.friction * fn_trial;
        let ft_mag = ft_trial.length();
        let slipping = ft_mag > cap;
        let slip_force = if slipping { ft_trial * (cap / ft_mag) } else { Vec3::zero() };

        // Normal: A += (h c + h^2 k) J^T n n^T J, rhs += h J^T n f_n - h^2 k J^T n v_n.
        let gn = h * cp.damping + h * h * cp.stiffness;
        let gt = h * cp.tangential_damping + h * h * cp.tangential_stiffness;
        let mut jn = [T::ZERO; MAX_DOFS];
        for d in 0..n {
            jn[d] = nrm.dot(jac[d]);
        }
        for r in 0..n {
            rhs[r] += h * jn[r] * fn_trial - h * h * cp.stiffness * jn[r] * vn;
            if slipping {
                rhs[r] += h * jac[r].dot(slip_force);
            } else {
                rhs[r] += h * jac[r].dot(ft_trial) - h * h * cp.tangential_stiffness * jac[r].dot(vt);
            }
            for c in 0..n {
                let nn = jn[r] * jn[c];
                let mut v = gn * nn;
                if !slipping {
                    // J^T (I - n n^T) J
                    v += gt * (jac[r].dot(jac[c]) - nn);
                }
                a[r * STRIDE + c] += v;
            }
        }
        out.active[slot] = Some(ActiveContact { slot, normal: nrm, point, penetration: pen, jac, spring, slipping, slip_force });
        out.count += 1;
    }
}

/// After the velocity solve: the forces the step applied, the new spring stretches (capped at the
/// Coulomb limit) and the normal force per slot. Returns the total force and the points for sensing.
pub fn finish_contacts<T: Real>(
    scene: &Scene<T>,
    p: &Params<T>,
    contacts: &Contacts<T>,
    h: T,
    qd: &[T],
    state: &mut State<T>,
    forces: &mut [(Vec3<T>, Vec3<T>); MAX_CONTACTS],
) -> usize {
    let cp = &p.contact;
    let n = scene.n_dofs();
    let mut k = 0;
    for slot in 0..scene.slots.len() {
        let Some(c) = &contacts.active[slot] else {
            state.spring[slot] = [T::ZERO; 3];
            state.contact_force[slot] = T::ZERO;
            continue;
        };
        let mut v = Vec3::zero();
        for d in 0..n {
            v += c.jac[d] * qd[d];
        }
        let vn = c.normal.dot(v);
        let fn_ = (cp.stiffness * c.penetration - (cp.damping + h * cp.stiffness) * vn).max(T::ZERO);
        let vt = v - c.normal * vn;
        let cap = cp.friction * fn_;
        let (ft, spring) = if c.slipping {
            let dir = c.slip_force.normalize_or_zero();
            (dir * cap, -(dir * (cap / cp.tangential_stiffness)))
        } else {
            let u = c.spring + vt * h;
            let ft = -(u * cp.tangential_stiffness) - vt * cp.tangential_damping;
            let mag = ft.length();
            if mag > cap {
                let dir = ft * (T::ONE / mag);
                (dir * cap, -(dir * (cap / cp.tangential_stiffness)))
            } else {
                (ft, u)
            }
        };
        state.spring[slot] = spring.to_array();
        state.contact_force[slot] = fn_;
        forces[k] = (c.normal * fn_ + ft, c.point);
        k += 1;
    }
    k
}
