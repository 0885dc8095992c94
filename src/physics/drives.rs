//! Baxter's position mode as PD torques with effort limits, the robot's own gravity compensation (not
//! bounded by the effort limit),
//! passive joint damping, and the joint-space constraints (position limits, Coulomb friction).
//!
//! Stiff gains at a coarse physics step are kept stable by treating the PD and damping terms implicitly:
//! they enter the velocity solve as `h a Kd + h^2 Kp` on the diagonal of the system matrix, where `a` is
//! the share of the new velocity in the derivative term's filtered velocity (1 without a filter).

use super::dynamics::STRIDE;
use super::math::Real;
use super::scene::Scene;
use super::state::Params;
use super::tree::MAX_DOFS;

/// What the drives add to the linearly implicit velocity step `A dv = rhs`.
pub struct DriveTerms<T> {
    /// Whether each DOF's drive is within its effort limit (then implicit) or saturated (explicit).
    pub linear: [bool; MAX_DOFS],
    /// The explicit actuator torque (drive plus gravity compensation) at the start of the step.
    pub tau: [T; MAX_DOFS],
}

/// The share of the new velocity in the filtered one after a step of `h`: the backward-Euler
/// first-order low-pass `v_f' = (v - v_f) / T`, so `v_f(new) = (1 - a) v_f + a v(new)` with
/// `a = h / (T + h)`; exactly 1 without a filter.
pub fn filter_share<T: Real>(p: &Params<T>, h: T) -> T {
    h / (p.velocity_filter.max(T::ZERO) + h)
}

/// The integral term of DOF `d`'s drive: `rate kp` times the error's integral, bounded by the effort
/// limit (the integral stops counting there, [`integrate_error`]). Explicit: it changes at the
/// servo's slow rate, not the step's.
pub fn integral_term<T: Real>(scene: &Scene<T>, p: &Params<T>, integral: &[T], d: usize) -> T {
    let effort = scene.tree.dofs[d].effort;
    (p.integral_rate * p.kp[d] * integral[d]).clamp(-effort, effort)
}

/// The servo's error integral after the step, from the positions at its end; held where the term is
/// at the effort limit (anti-windup), and zero without an integral term.
pub fn integrate_error<T: Real>(scene: &Scene<T>, p: &Params<T>, h: T, target: &[T], q: &[T], integral: &mut [T]) {
    if p.integral_rate <= T::ZERO {
        return;
    }
    for &d in &scene.robot_dofs {
        let bound = scene.tree.dofs[d].effort / (p.integral_rate * p.kp[d]).max(T::of(1e-9));
        integral[d] = (integral[d] + h * (target[d] - (q[d] + p.q_offset[d]))).clamp(-bound, bound);
    }
}

/// Adds drives, gravity compensation and passive damping to `a` and `rhs`. `target` is the (delayed)
/// position target, `qd_filtered` the derivative term's filtered velocity before the step, `integral`
/// the servo's error integral and `gravity_comp` the robot's compensation torque per DOF.
#[allow(clippy::too_many_arguments)]
pub fn add_drives<T: Real>(
    scene: &Scene<T>,
    p: &Params<T>,
    q: &[T],
    qd: &[T],
    qd_filtered: &[T],
    integral: &[T],
    target: &[T],
    gravity_comp: &[T],
    h: T,
    a: &mut [T],
    rhs: &mut [T],
) -> DriveTerms<T> {
    let mut terms = DriveTerms { linear: [false; MAX_DOFS], tau: [T::ZERO; MAX_DOFS] };
    let share = filter_share(p, h);
    for &d in &scene.robot_dofs {
        let (kp, kd) = (p.kp[d], p.kd[d]);
        // The derivative term acts on the filtered velocity at the end of the step, whose part from
        // the new velocity is implicit like the rest of the drive.
        let filtered = (T::ONE - share) * qd_filtered[d] + share * qd[d];
        // The effort limit bounds the position loop; the gravity compensation comes on top (Baxter
        // carries its own weight with a spring on s1 and a feed-forward that the limit does not cut).
        let drive = kp * (target[d] - (q[d] + p.q_offset[d])) - kd * filtered + integral_term(scene, p, integral, d);
        let effort = scene.tree.dofs[d].effort;
        if drive.abs() <= effort {
            terms.linear[d] = true;
            a[d * STRIDE + d] += h * share * kd + h * h * kp;
            rhs[d] += h * (drive + gravity_comp[d]) - h * h * kp * qd[d];
            terms.tau[d] = drive + gravity_comp[d];
        } else {
            let sat = drive.clamp(-effort, effort) + gravity_comp[d];
            rhs[d] += h * sat;
            terms.tau[d] = sat;
        }
    }
    for d in 0..scene.n_dofs() {
        let c = p.damping[d];
        a[d * STRIDE + d] += h * c;
        rhs[d] -= h * c * qd[d];
    }
    terms
}

/// The actuator torque actually applied over the step, given the new velocity (for the sensors).
pub fn applied_torque<T: Real>(
    scene: &Scene<T>,
    p: &Params<T>,
    terms: &DriveTerms<T>,
    qd_old: &[T],
    qd_new: &[T],
    h: T,
    out: &mut [T],
) {
    let share = filter_share(p, h);
    for &d in &scene.robot_dofs {
        out[d] = if terms.linear[d] {
            terms.tau[d] - share * p.kd[d] * (qd_new[d] - qd_old[d]) - p.kp[d] * h * qd_new[d]
        } else {
            terms.tau[d]
        };
    }
}

/// The derivative term's filtered velocity after the step, from the step's new velocity.
pub fn filter_velocity<T: Real>(p: &Params<T>, h: T, qd_new: &[T], qd_filtered: &mut [T]) {
    let share = filter_share(p, h);
    for (f, &v) in qd_filtered.iter_mut().zip(qd_new) {
        *f = (T::ONE - share) * *f + share * v;
    }
}

/// A joint-space constraint row on one DOF, solved by projected Gauss-Seidel on the velocity step.
#[derive(Clone, Copy, Debug)]
pub struct JointRow<T> {
    pub dof: usize,
    /// The impulse (N m s or N s) is kept within `[lo, hi]`.
    pub lo: T,
    pub hi: T,
    /// Velocity the row drives the DOF towards when its impulse is not at a bound.
    pub target_velocity: T,
}

/// Position limits (one-sided rows that stop the DOF exactly at the limit at the end of the step) and
/// Coulomb friction (a row driving the velocity to zero with an impulse of at most `h * friction`).
/// `qd_trial` is the velocity the smooth forces alone would give.
pub fn joint_rows<T: Real>(
    scene: &Scene<T>,
    p: &Params<T>,
    q: &[T],
    qd_trial: &[T],
    h: T,
    rows: &mut [JointRow<T>; 2 * MAX_DOFS],
) -> usize {
    let mut n = 0;
    let inf = T::of(f64::MAX);
    for d in 0..scene.n_dofs() {
        let f = p.friction[d];
        if f > T::ZERO {
            rows[n] = JointRow { dof: d, lo: -h * f, hi: h * f, target_velocity: T::ZERO };
            n += 1;
        }
        let dof = &scene.tree.dofs[d];
        let next = q[d] + h * qd_trial[d];
        if next < dof.lower {
            rows[n] = JointRow { dof: d, lo: T::ZERO, hi: inf, target_velocity: (dof.lower - q[d]) / h };
            n += 1;
        } else if next > dof.upper {
            rows[n] = JointRow { dof: d, lo: -inf, hi: T::ZERO, target_velocity: (dof.upper - q[d]) / h };
            n += 1;
        }
    }
    n
}
