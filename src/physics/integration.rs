//! The linearly implicit velocity step `A dv = rhs` with `A = M + h D + h^2 K`, the joint-space
//! constraints solved on top of it by projected Gauss-Seidel, and the semi-implicit position update
//! `q += h qd_new`.

use super::drives::JointRow;
use super::dynamics::STRIDE;
use super::math::{cholesky_in_place, cholesky_solve, Real};
use super::tree::MAX_DOFS;

/// Gauss-Seidel sweeps over the joint rows; the rows couple only through `A^-1`, and a few sweeps settle
/// a limit and a friction row on the same chain.
pub const JOINT_ITERATIONS: usize = 4;

/// Factorises `a` in place and solves for the velocity change. Returns false if `a` is not positive
/// definite (a broken state; the caller reports it).
pub fn solve_velocity<T: Real>(a: &mut [T], n: usize, rhs: &mut [T]) -> bool {
    if !cholesky_in_place(a, n, STRIDE) {
        return false;
    }
    cholesky_solve(a, n, STRIDE, rhs);
    true
}

/// Applies the joint rows to `qd` (already holding the smooth solution), using the factor `l` of `A`.
pub fn project_joint_rows<T: Real>(l: &[T], n: usize, rows: &[JointRow<T>], qd: &mut [T]) {
    if rows.is_empty() {
        return;
    }
    // Column d of A^-1 for every row's DOF, and its diagonal entry (the row's effective inverse mass).
    let mut cols = [[T::ZERO; MAX_DOFS]; 2 * MAX_DOFS];
    let mut impulse = [T::ZERO; 2 * MAX_DOFS];
    for (r, row) in rows.iter().enumerate() {
        cols[r][row.dof] = T::ONE;
        cholesky_solve(l, n, STRIDE, &mut cols[r]);
    }
    for _ in 0..JOINT_ITERATIONS {
        for (r, row) in rows.iter().enumerate() {
            let w = cols[r][row.dof];
            let next = (impulse[r] + (row.target_velocity - qd[row.dof]) / w).clamp(row.lo, row.hi);
            let delta = next - impulse[r];
            impulse[r] = next;
            if delta != T::ZERO {
                for d in 0..n {
                    qd[d] += cols[r][d] * delta;
                }
            }
        }
    }
}

pub fn integrate_positions<T: Real>(q: &mut [T], qd: &[T], n: usize, h: T) {
    for d in 0..n {
        q[d] += h * qd[d];
    }
}
