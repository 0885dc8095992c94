//! The rigid-body algorithms against each other and against finite differences: the CRBA mass matrix
//! equals the one built column by column from RNEA, it is symmetric positive definite, the gravity
//! torques equal RNEA at rest, Jacobians equal finite differences of forward kinematics, and f32 stays
//! within a stated distance of f64.

use simtwin::model;
use simtwin::physics::dynamics::*;
use simtwin::physics::kinematics::*;
use simtwin::physics::math::{Real, Transform, Vec3};
use simtwin::physics::tree::{BodyInertia, Mimics, Tree, MAX_BODIES, MAX_DOFS};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn trees<T: Real>(mimics: Mimics) -> Tree<T> {
    let robot = model::baxter().unwrap();
    let cabinet = model::cabinet().unwrap();
    Tree::build(&[&robot, &cabinet], mimics).unwrap()
}

fn roots<T: Real>() -> [Transform<T>; 2] {
    let r = simtwin::physics::scene::yaw_pose([1.4, 0.0, 1.0], std::f64::consts::PI);
    let c = simtwin::physics::scene::yaw_pose([0.0, 0.0, 0.87], 0.0);
    [r, c]
}

fn random_state<T: Real>(tree: &Tree<T>, rng: &mut Lcg) -> (Vec<T>, Vec<T>) {
    let q = tree.dofs.iter().map(|d| T::of(rng.range(d.lower.to_f64().max(-3.0), d.upper.to_f64().min(3.0)))).collect();
    let qd = tree.dofs.iter().map(|_| T::of(rng.range(-2.0, 2.0))).collect();
    (q, qd)
}

fn setup<T: Real>(tree: &Tree<T>, q: &[T]) -> (Kinematics<T>, [WorldInertia<T>; MAX_BODIES]) {
    let mut kin = Kinematics::default();
    forward_kinematics(tree, &roots(), q, &mut kin);
    let inertias: Vec<BodyInertia<T>> = tree.bodies.iter().map(|b| b.inertia).collect();
    let mut world = [WorldInertia::default(); MAX_BODIES];
    world_inertias(tree, &kin, &inertias, &mut world);
    (kin, world)
}

fn gravity<T: Real>() -> Vec3<T> {
    Vec3::new(T::ZERO, T::ZERO, T::of(-9.81))
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    for mimics in [Mimics::Coupled, Mimics::Independent] {
        let tree: Tree<f64> = trees(mimics);
        let n = tree.n_dofs();
        let mut rng = Lcg(1);
        for _ in 0..500 {
            let (q, _) = random_state(&tree, &mut rng);
            let (kin, world) = setup(&tree, &q);
            let mut m = [0.0; MAX_DOFS * MAX_DOFS];
            mass_matrix(&tree, &kin, &world, &mut m);
            for r in 0..n {
                for c in 0..n {
                    let (a, b) = (m[r * STRIDE + c], m[c * STRIDE + r]);
                    assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "M[{r}][{c}] = {a} but M[{c}][{r}] = {b}");
                }
            }
            let mut l = m;
            assert!(simtwin::physics::math::cholesky_in_place(&mut l, n, STRIDE), "M is not positive definite at {q:?}");
            // The smallest pivot stays well above rounding: the finger DOF carries 0.02-0.04 kg.
            let min_pivot = (0..n).map(|i| l[i * STRIDE + i] * l[i * STRIDE + i]).fold(f64::MAX, f64::min);
            assert!(min_pivot > 1e-5, "near-singular M: smallest pivot {min_pivot}");
        }
    }
}

#[test]
fn crba_equals_rnea_columns() {
    let tree: Tree<f64> = trees(Mimics::Coupled);
    let n = tree.n_dofs();
    let mut rng = Lcg(2);
    let zero = vec![0.0; n];
    for _ in 0..200 {
        let (q, _) = random_state(&tree, &mut rng);
        let (kin, world) = setup(&tree, &q);
        let mut m = [0.0; MAX_DOFS * MAX_DOFS];
        mass_matrix(&tree, &kin, &world, &mut m);
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            let mut col = vec![0.0; n];
            // Without velocity and gravity, inverse dynamics of a unit acceleration is column j of M.
            inverse_dynamics(&tree, &kin, &world, &zero, &e, Vec3::zero(), &mut col);
            for i in 0..n {
                let scale = m[i * STRIDE + i].abs().max(m[j * STRIDE + j].abs());
                assert!(
                    (col[i] - m[i * STRIDE + j]).abs() <= 1e-12 * scale.max(1.0),
                    "M[{i}][{j}]: CRBA {} vs RNEA {}",
                    m[i * STRIDE + j],
                    col[i]
                );
            }
        }
    }
}

#[test]
fn gravity_torques_equal_rnea_at_rest() {
    let tree: Tree<f64> = trees(Mimics::Coupled);
    let n = tree.n_dofs();
    let mut rng = Lcg(3);
    let zero = vec![0.0; n];
    let mut shoulder = 0.0;
    for _ in 0..200 {
        let (q, _) = random_state(&tree, &mut rng);
        let (kin, world) = setup(&tree, &q);
        let (mut g, mut b) = (vec![0.0; n], vec![0.0; n]);
        gravity_torques(&tree, &kin, &world, gravity(), &mut g);
        bias_forces(&tree, &kin, &world, &zero, gravity(), &mut b);
        for d in 0..n {
            assert!((g[d] - b[d]).abs() < 1e-10 * (1.0 + b[d].abs()), "dof {d}: gravity {} vs RNEA {}", g[d], b[d]);
        }
        shoulder += g[1].abs() / 200.0;
    }
    // Not a vacuous agreement: the shoulder pitch carries the arm's weight (tens of N m).
    assert!(shoulder > 5.0, "mean |g| at right_s1 is only {shoulder} N m");
}

#[test]
fn jacobians_equal_finite_differences() {
    let tree: Tree<f64> = trees(Mimics::Coupled);
    let n = tree.n_dofs();
    let mut rng = Lcg(4);
    let eps = 1e-6;
    for _ in 0..100 {
        let (q, _) = random_state(&tree, &mut rng);
        for body in 1..tree.n_bodies() {
            let local = Vec3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), rng.range(-0.1, 0.1));
            let mut kin = Kinematics::default();
            forward_kinematics(&tree, &roots(), &q, &mut kin);
            let p = kin.x[body].point(local);
            let mut lin = [Vec3::zero(); MAX_DOFS];
            let mut ang = [Vec3::zero(); MAX_DOFS];
            point_jacobian(&tree, &kin, body, p, &mut lin, &mut ang);
            for d in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[d] += eps;
                qm[d] -= eps;
                let (mut kp, mut km) = (Kinematics::default(), Kinematics::default());
                forward_kinematics(&tree, &roots(), &qp, &mut kp);
                forward_kinematics(&tree, &roots(), &qm, &mut km);
                let dp = (kp.x[body].point(local) - km.x[body].point(local)) * (0.5 / eps);
                assert!((dp - lin[d]).length() < 1e-7, "body {body} dof {d}: linear {:?} vs FD {:?}", lin[d], dp);
                // Angular: the skew part of dR R^T.
                let dr = kp.x[body].rot.mul_mat(&km.x[body].rot.transpose());
                let w = Vec3::new(dr.rows[2].y - dr.rows[1].z, dr.rows[0].z - dr.rows[2].x, dr.rows[1].x - dr.rows[0].y)
                    * (0.5 / (2.0 * eps));
                assert!((w - ang[d]).length() < 1e-6, "body {body} dof {d}: angular {:?} vs FD {:?}", ang[d], w);
            }
        }
    }
}

#[test]
fn bias_forces_equal_the_time_derivative_of_momentum() {
    // An independent route to the Coriolis terms: c(q, qd) = dM/dt qd - 1/2 d/dq (qd^T M qd),
    // by central differences of the CRBA mass matrix.
    let tree: Tree<f64> = trees(Mimics::Coupled);
    let n = tree.n_dofs();
    let mut rng = Lcg(5);
    let eps = 1e-6;
    let m_at = |q: &[f64]| {
        let (kin, world) = setup(&tree, q);
        let mut m = [0.0; MAX_DOFS * MAX_DOFS];
        mass_matrix(&tree, &kin, &world, &mut m);
        m
    };
    for _ in 0..50 {
        let (q, qd) = random_state(&tree, &mut rng);
        let (kin, world) = setup(&tree, &q);
        let mut c = vec![0.0; n];
        bias_forces(&tree, &kin, &world, &qd, Vec3::zero(), &mut c);
        let step = |s: f64| q.iter().zip(&qd).map(|(a, b)| a + s * b).collect::<Vec<_>>();
        let (mp, mm) = (m_at(&step(eps)), m_at(&step(-eps)));
        for i in 0..n {
            let mut mdot_qd = 0.0;
            for j in 0..n {
                mdot_qd += (mp[i * STRIDE + j] - mm[i * STRIDE + j]) / (2.0 * eps) * qd[j];
            }
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[i] += eps;
            qm[i] -= eps;
            let (a, b) = (m_at(&qp), m_at(&qm));
            let mut dk = 0.0;
            for r in 0..n {
                for s in 0..n {
                    dk += qd[r] * (a[r * STRIDE + s] - b[r * STRIDE + s]) / (2.0 * eps) * qd[s];
                }
            }
            let expected = mdot_qd - 0.5 * dk;
            assert!((c[i] - expected).abs() < 1e-5 * (1.0 + expected.abs()), "dof {i}: RNEA {} vs Lagrange {}", c[i], expected);
        }
    }
}

#[test]
fn f32_stays_close_to_f64() {
    // The simulator runs in f32 like the shaders: bound its error on the rigid-body terms.
    let t64: Tree<f64> = trees(Mimics::Coupled);
    let t32: Tree<f32> = trees(Mimics::Coupled);
    let n = t64.n_dofs();
    let mut rng = Lcg(6);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..300 {
        let (q, qd) = random_state(&t64, &mut rng);
        let (q32, qd32): (Vec<f32>, Vec<f32>) = (q.iter().map(|&v| v as f32).collect(), qd.iter().map(|&v| v as f32).collect());
        let q = q32.iter().map(|&v| v as f64).collect::<Vec<_>>();
        let qd = qd32.iter().map(|&v| v as f64).collect::<Vec<_>>();
        let (k64, w64) = setup(&t64, &q);
        let (k32, w32) = setup(&t32, &q32);
        let (mut m64, mut m32) = ([0.0f64; MAX_DOFS * MAX_DOFS], [0.0f32; MAX_DOFS * MAX_DOFS]);
        mass_matrix(&t64, &k64, &w64, &mut m64);
        mass_matrix(&t32, &k32, &w32, &mut m32);
        let mnorm = (0..n).map(|i| m64[i * STRIDE + i].abs()).fold(0.0, f64::max);
        for i in 0..n * STRIDE {
            worst.0 = worst.0.max((m32[i] as f64 - m64[i]).abs() / mnorm);
        }
        let (mut b64, mut b32) = (vec![0.0f64; n], vec![0.0f32; n]);
        bias_forces(&t64, &k64, &w64, &qd, gravity(), &mut b64);
        bias_forces(&t32, &k32, &w32, &qd32, gravity(), &mut b32);
        let bnorm = b64.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        for d in 0..n {
            worst.1 = worst.1.max((b32[d] as f64 - b64[d]).abs() / bnorm);
        }
    }
    assert!(worst.0 < 1e-5 && worst.1 < 1e-5, "f32 relative error: mass matrix {:.2e}, bias {:.2e}", worst.0, worst.1);
}
