//! The full physics step against closed-form solutions: a pendulum's period, the energy of a free arm,
//! a drawer pulled by a constant force against viscous and Coulomb friction and its end stop; and the
//! drives: joint limits under full effort, gravity compensation, the actuation delay.

mod common;
use common::World;
use simtwin::config::Config;
use simtwin::model::{self, SceneSpec};
use simtwin::physics::dynamics::{mass_matrix, world_inertias, WorldInertia, STRIDE};
use simtwin::physics::tree::{BodyInertia, MAX_BODIES, MAX_DOFS};
use simtwin::physics::{control_step, physics_step, Params, Scene, State};
use std::path::Path;

/// A compound pendulum (a 1 kg bob 0.5 m below a hinge about y) standing in for the robot, so that the
/// whole step (dynamics, implicit solve, joint rows, integration) runs on a system with a known period.
fn pendulum_scene(length: f64, mass: f64, ic: f64) -> (Scene<f64>, Params<f64>, f64) {
    let urdf = format!(
        r#"<robot name="pendulum">
  <link name="base"/>
  <joint name="hinge" type="continuous"><parent link="base"/><child link="bob"/><axis xyz="0 1 0"/></joint>
  <link name="bob"><inertial><origin xyz="0 0 -{length}"/><mass value="{mass}"/>
    <inertia ixx="{ic}" ixy="0" ixz="0" iyy="{ic}" iyz="0" izz="{ic}"/></inertial></link>
  <joint name="finger" type="prismatic"><parent link="bob"/><child link="finger"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0" effort="1" velocity="1"/></joint>
  <link name="finger"><inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
    <collision name="pad"><geometry><box size="0.01 0.01 0.01"/></geometry></collision></link>
</robot>"#
    );
    let robot = model::load_str(&urdf, Path::new("pendulum.urdf")).unwrap();
    let cabinet = model::cabinet().unwrap();
    let spec = SceneSpec {
        robot_urdf: String::new(),
        cabinet_urdf: String::new(),
        robot_base: [0.0, 0.0, 2.0],
        robot_yaw: 0.0,
        cabinet_base: [5.0, 0.0, 0.87],
        cabinet_yaw: 0.0,
        arm_joints: vec!["hinge".into()],
        gripper_joint: "finger".into(),
        drawer_joint: "drawer_top_joint".into(),
        endpoint_link: "bob".into(),
        contact_pairs: vec![],
    };
    let scene: Scene<f64> = Scene::build(&spec, &robot, &cabinet).unwrap();
    let mut cfg = Config::default_embedded().model.physics;
    cfg.drives.clear();
    cfg.gravity_comp = 0.0;
    let params = Params::nominal(&scene, &cfg).unwrap();
    (scene, params, cfg.physics_dt())
}

#[test]
fn pendulum_period_matches_closed_form() {
    let (l, m, ic) = (0.5, 1.0, 0.01);
    let (scene, params, h) = pendulum_scene(l, m, ic);
    let theta0: f64 = 0.1;
    let mut q = vec![0.0; scene.n_dofs()];
    q[0] = theta0;
    let mut s = State::at_rest(&q);
    // Zero crossings of the angle, linearly interpolated.
    let mut crossings = Vec::new();
    let (mut t, mut prev) = (0.0, theta0);
    while crossings.len() < 11 && t < 20.0 {
        physics_step(&scene, &params, &mut s, h, false).unwrap();
        t += h;
        if prev > 0.0 && s.q[0] <= 0.0 || prev < 0.0 && s.q[0] >= 0.0 {
            crossings.push(t - h * s.q[0] / (s.q[0] - prev));
        }
        prev = s.q[0];
    }
    let period = 2.0 * (crossings[10] - crossings[0]) / 10.0;
    // T = 2 pi sqrt(I_pivot / (m g l)) (1 + theta0^2/16 + 11 theta0^4/3072) for a compound pendulum.
    let t0 = 2.0 * std::f64::consts::PI * ((ic + m * l * l) / (m * 9.81 * l)).sqrt();
    let exact = t0 * (1.0 + theta0 * theta0 / 16.0 + 11.0 * theta0.powi(4) / 3072.0);
    assert!((period - exact).abs() / exact < 2e-3, "period {period} s, closed form {exact} s");
}

#[test]
fn pendulum_energy_stays_bounded() {
    let (l, m, ic) = (0.5, 1.0, 0.01);
    let (scene, params, h) = pendulum_scene(l, m, ic);
    let mut q = vec![0.0; scene.n_dofs()];
    q[0] = 1.2;
    let mut s = State::at_rest(&q);
    let energy = |s: &State<f64>| 0.5 * (ic + m * l * l) * s.qd[0] * s.qd[0] - m * 9.81 * l * s.q[0].cos();
    let e0 = energy(&s);
    let swing = m * 9.81 * l * (1.0 - 1.2f64.cos());
    let mut worst: f64 = 0.0;
    for _ in 0..(30.0 / h) as usize {
        physics_step(&scene, &params, &mut s, h, false).unwrap();
        worst = worst.max((energy(&s) - e0).abs());
    }
    // Semi-implicit Euler is symplectic: the energy error oscillates at O(h) and does not drift.
    assert!(worst < 0.01 * swing, "energy error {worst} J over 30 s against a swing of {swing} J");
}

/// Energy of the free Baxter arm (f64), kinetic from the mass matrix plus potential.
fn arm_energy(scene: &Scene<f64>, params: &Params<f64>, s: &State<f64>) -> f64 {
    use simtwin::physics::kinematics::{forward_kinematics, Kinematics};
    use simtwin::physics::step::base_transform;
    let tree = &scene.tree;
    let mut kin = Kinematics::default();
    forward_kinematics(tree, &[base_transform(&params.robot_base), base_transform(&params.cabinet_base)], &s.q, &mut kin);
    let inertias: Vec<BodyInertia<f64>> = tree.bodies.iter().map(|b| b.inertia).collect();
    let mut world = [WorldInertia::default(); MAX_BODIES];
    world_inertias(tree, &kin, &inertias, &mut world);
    let mut m = [0.0; MAX_DOFS * MAX_DOFS];
    mass_matrix(tree, &kin, &world, &mut m);
    let n = tree.n_dofs();
    let mut ke = 0.0;
    for r in 0..n {
        for c in 0..n {
            ke += 0.5 * s.qd[r] * m[r * STRIDE + c] * s.qd[c];
        }
    }
    let pe: f64 = (0..tree.n_bodies()).map(|b| world[b].mass * 9.81 * world[b].com.z).sum();
    ke + pe
}

#[test]
fn free_arm_energy_is_bounded() {
    // Baxter with drives, compensation and damping off swings freely under gravity. Joint-limit stops are
    // inelastic, so the energy may fall but must never rise beyond the integrator's small oscillation.
    let cfg = Config::default_embedded();
    let (robot, cabinet) = cfg.model.articulations().unwrap();
    let scene: Scene<f64> = Scene::build(&cfg.model.scene, &robot, &cabinet).unwrap();
    let mut pc = cfg.model.physics.clone();
    pc.drives.clear();
    pc.gravity_comp = 0.0;
    let mut params = Params::nominal(&scene, &pc).unwrap();
    params.damping = [0.0; MAX_DOFS];
    let h = pc.physics_dt();
    let mut s = State::at_rest(&scene.reset_configuration());
    let e0 = arm_energy(&scene, &params, &s);
    let mut max_rise: f64 = 0.0;
    let mut min_e = e0;
    for _ in 0..(2.0 / h) as usize {
        physics_step(&scene, &params, &mut s, h, false).unwrap();
        let e = arm_energy(&scene, &params, &s);
        max_rise = max_rise.max(e - e0);
        min_e = min_e.min(e);
    }
    let swing = e0 - min_e;
    assert!(swing > 1.0, "the arm barely moved (energy swing {swing} J): the test would not see a drift");
    assert!(max_rise < 0.01 * swing.max(1.0), "energy rose by {max_rise} J above its start (swing {swing} J)");
}

/// x(t) of a mass m pulled by F against viscous c and Coulomb Fc from rest, while it moves forward.
fn drawer_closed_form(t: f64, m: f64, c: f64, f: f64, fc: f64) -> f64 {
    let v = (f - fc) / c;
    let tau = m / c;
    v * (t - tau * (1.0 - (-t / tau).exp()))
}

#[test]
fn drawer_under_constant_force_matches_closed_form_and_stops() {
    let w = World::new();
    let d = w.scene.drawer_dof;
    let p = w.params;
    let (c, fc) = (p.damping[d] as f64, p.friction[d] as f64);
    assert!(c > 0.0 && fc > 0.0, "the drawer needs both frictions for this test");
    let m = 2.1; // drawer 2.0 kg + handle 0.1 kg, from the asset
    let force = 5.0;
    let mut s = State::at_rest(&w.scene.reset_configuration());
    s.applied[d] = force as f32;
    let dt = w.cfg.model.physics.control_dt;
    let mut t = 0.0;
    let mut checked = 0;
    let mut max_opening: f32 = 0.0;
    for _ in 0..w.seconds(3.0) {
        w.steps(&p, &mut s, 1);
        t += dt;
        let x = s.q[d] as f64;
        max_opening = max_opening.max(s.q[d]);
        let exact = drawer_closed_form(t, m, c, force, fc);
        if exact < 0.39 {
            assert!((x - exact).abs() < 5e-4 + 0.01 * exact, "t = {t:.3} s: drawer at {x:.5} m, closed form {exact:.5} m");
            checked += 1;
        }
    }
    assert!(checked > 30);
    let upper = w.scene.tree.dofs[d].upper;
    assert!(max_opening <= upper + 1e-4, "the drawer passed its end stop: {max_opening} > {upper}");
    assert!(
        (s.q[d] - upper).abs() < 1e-3 && s.qd[d].abs() < 1e-3,
        "the drawer should rest at its stop: q = {}, qd = {}",
        s.q[d],
        s.qd[d]
    );
}

#[test]
fn drawer_sticks_below_coulomb_friction_and_against_its_closed_stop() {
    let w = World::new();
    let d = w.scene.drawer_dof;
    let fc = w.params.friction[d];
    for force in [0.8 * fc, -5.0] {
        let mut s = State::at_rest(&w.scene.reset_configuration());
        s.applied[d] = force;
        w.steps(&w.params, &mut s, w.seconds(1.0));
        assert!(s.q[d].abs() < 1e-5, "force {force} N moved the drawer to {} m", s.q[d]);
    }
}

#[test]
fn joint_limits_hold_under_full_effort() {
    let w = World::new();
    for &d in &w.scene.arm_dofs {
        let dof = &w.scene.tree.dofs[d];
        for (target, limit) in [(dof.upper + 2.0, dof.upper), (dof.lower - 2.0, dof.lower)] {
            let mut s = State::at_rest(&w.scene.reset_configuration());
            s.q_target[d] = target;
            let mut worst = f32::MIN;
            for _ in 0..w.seconds(3.0) {
                w.steps(&w.params, &mut s, 1);
                worst = worst.max(if target > limit { s.q[d] - limit } else { limit - s.q[d] });
                // The premise: the position loop demands more than the effort limit all along.
                assert!(w.params.kp[d] * (target - s.q[d]).abs() > dof.effort, "{}: the drive is not saturated", dof.name);
            }
            assert!(worst < 1e-3, "{} passed its limit {limit} by {worst} rad", dof.name);
            assert!(worst > -1e-3, "{} never reached its limit {limit} (stopped {} rad short)", dof.name, -worst);
        }
    }
}

#[test]
fn gravity_compensation_holds_the_limp_arm_still() {
    let w = World::new();
    let mut p = w.params;
    p.kp = [0.0; MAX_DOFS];
    p.kd = [0.0; MAX_DOFS];
    let q0 = w.scene.reset_configuration();
    let drift = |p: &Params<f32>| {
        let mut s = State::at_rest(&q0);
        w.steps(p, &mut s, w.seconds(2.0));
        w.scene.arm_dofs.iter().map(|&d| (s.q[d] - q0[d]).abs()).fold(0.0f32, f32::max)
    };
    let held = drift(&p);
    assert!(held < 1e-3, "the compensated limp arm drifted {held} rad in 2 s");
    p.gravity_comp = 0.0;
    let fell = drift(&p);
    assert!(fell > 0.1, "without compensation the limp arm should fall, it moved only {fell} rad");
    // A 1 kg unmodelled payload sags the compensated arm: the effect the robot's model does not know.
    p.gravity_comp = 1.0;
    p.payload_mass = 1.0;
    let sag = drift(&p);
    assert!(sag > 0.05, "an unmodelled payload should make the limp arm sag, it moved {sag} rad");
}

#[test]
fn position_mode_tracks_and_the_delay_shifts_the_response() {
    let w = World::new();
    let d = w.scene.arm_dofs[3];
    let q0 = w.scene.reset_configuration();
    let response = |delay: f32| {
        let mut p = w.params;
        p.delay = delay;
        let mut s = State::at_rest(&q0);
        s.q_target[d] = q0[d] + 0.2;
        let mut trace = Vec::new();
        for _ in 0..w.seconds(1.5) * w.cfg.model.physics.substeps {
            physics_step(&w.scene, &p, &mut s, w.h, false).unwrap();
            trace.push(s.q[d] - q0[d]);
        }
        trace
    };
    let fast = response(0.0);
    assert!((fast.last().unwrap() - 0.2).abs() < 0.01, "position mode settled at {} of a 0.2 rad step", fast.last().unwrap());
    let k = 12;
    let slow = response(k as f32);
    // With a delay of k physics steps the joint does exactly what it did k steps earlier.
    for i in 0..fast.len() - k {
        assert!((slow[i + k] - fast[i]).abs() < 1e-5, "step {i}: delayed {} vs undelayed {}", slow[i + k], fast[i]);
    }
    assert!(slow[..k].iter().all(|v| v.abs() < 1e-5), "the delayed joint moved before its delay elapsed");
}

#[test]
fn nan_targets_are_reported_not_propagated_silently() {
    let w = World::new();
    let mut s = State::at_rest(&w.scene.reset_configuration());
    s.q_target[w.scene.arm_dofs[0]] = f32::NAN;
    let r = control_step(&w.scene, &w.params, &mut s, w.h, w.cfg.model.physics.substeps);
    assert!(r.is_err(), "a NaN target must make the step fail");
}

/// A closed loop `x' = f(x)` from rest, integrated by RK4 at 10 us: the angle `x[0]` after each
/// physics step of `h`, for `seconds`.
fn closed_loop_angle(f: impl Fn([f64; 3]) -> [f64; 3], h: f64, seconds: f64) -> Vec<f64> {
    let dt = 1e-5;
    let per_step = (h / dt).round() as usize;
    let mut x = [0.0; 3];
    let mut out = Vec::new();
    for _ in 0..(seconds / h).round() as usize {
        for _ in 0..per_step {
            let k1 = f(x);
            let k2 = f(std::array::from_fn(|i| x[i] + 0.5 * dt * k1[i]));
            let k3 = f(std::array::from_fn(|i| x[i] + 0.5 * dt * k2[i]));
            let k4 = f(std::array::from_fn(|i| x[i] + dt * k3[i]));
            x = std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        }
        out.push(x[0]);
    }
    out
}

/// The drives' derivative term on a low-passed velocity (`velocity_filter`), against the linear
/// closed loop `I th'' = kp (r - th) - kd v_f`, `T v_f' = th' - v_f` integrated by RK4 at 10 us: the
/// pendulum with its gravity compensated exactly is a pure inertia on a PD servo. Without the
/// filter the same comparison holds the unfiltered drive.
#[test]
fn the_filtered_derivative_term_matches_the_linear_closed_loop() {
    let (l, m, ic) = (0.5, 1.0, 0.01);
    let (mut scene, mut params, h) = pendulum_scene(l, m, ic);
    scene.tree.dofs[0].effort = 1e6;
    let (kp, kd, step) = (50.0, 4.0, 0.2);
    params.kp[0] = kp;
    params.kd[0] = kd;
    params.gravity_comp = 1.0;
    let inertia = ic + m * l * l;
    let seconds = 1.5;
    let solver = |filter: f64| {
        let mut p = params;
        p.velocity_filter = filter;
        let mut s = State::at_rest(&vec![0.0; scene.n_dofs()]);
        s.q_target[0] = step;
        s.history = [s.q_target; simtwin::physics::state::MAX_DELAY];
        (0..(seconds / h).round() as usize)
            .map(|_| {
                physics_step(&scene, &p, &mut s, h, false).unwrap();
                s.q[0]
            })
            .collect::<Vec<f64>>()
    };
    let closed_loop = |filter: f64| {
        let f = |x: [f64; 3]| {
            let v_f = if filter > 0.0 { x[2] } else { x[1] };
            let dv_f = if filter > 0.0 { (x[1] - x[2]) / filter } else { 0.0 };
            [x[1], (kp * (step - x[0]) - kd * v_f) / inertia, dv_f]
        };
        closed_loop_angle(f, h, seconds)
    };
    let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let peak = |a: &[f64]| a.iter().cloned().fold(f64::MIN, f64::max);
    let filter = 0.02;
    let (plain, filtered) = (solver(0.0), solver(filter));
    let (plain_ref, filtered_ref) = (closed_loop(0.0), closed_loop(filter));
    let (e_plain, e_filtered) = (worst(&plain, &plain_ref), worst(&filtered, &filtered_ref));
    eprintln!(
        "peak {:.4} / {:.4} rad (unfiltered / filtered), closed loop {:.4} / {:.4}; worst error {e_plain:.2e} / {e_filtered:.2e} rad",
        peak(&plain),
        peak(&filtered),
        peak(&plain_ref),
        peak(&filtered_ref)
    );
    // Backward Euler at 1 ms on a 14 rad/s loop: within 2% of the step over the whole response.
    let tol = 0.02 * step;
    assert!(e_plain < tol && e_filtered < tol, "errors {e_plain} and {e_filtered} rad against {tol}");
    // What the filter changes, the solver changes as the closed loop does: the difference of the two
    // responses, where the discretisation's own error largely cancels.
    let effect: Vec<f64> = filtered_ref.iter().zip(&plain_ref).map(|(a, b)| a - b).collect();
    let solver_effect: Vec<f64> = filtered.iter().zip(&plain).map(|(a, b)| a - b).collect();
    let size = effect.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let off = worst(&solver_effect, &effect);
    eprintln!("the filter moves the response by up to {size:.2e} rad; the solver's change differs by {off:.2e}");
    assert!(size > 0.05 * step, "a 20 ms filter should change a 14 rad/s loop's step response: {size} rad");
    assert!(off < 0.1 * size, "the solver's change {off} rad off the closed loop's, of {size}");
    // Both settle at the target.
    assert!((plain.last().unwrap() - step).abs() < 1e-3 && (filtered.last().unwrap() - step).abs() < 1e-3);
}

/// The drives' integral term (`integral_rate`, `ki = rate kp`) against the linear closed loop
/// `I th'' = kp (r - th) - kd th' + ki z - tau_d`, `z' = r - th`, integrated by RK4 at 10 us, under a
/// constant disturbing torque: the pendulum with its gravity compensated exactly is a pure inertia. A
/// PD servo holds the disturbance with a standing error of `tau_d / kp`; the integral takes it away.
#[test]
fn the_integral_term_matches_the_linear_closed_loop_and_removes_the_standing_error() {
    let (l, m, ic) = (0.5, 1.0, 0.01);
    let (mut scene, mut params, h) = pendulum_scene(l, m, ic);
    scene.tree.dofs[0].effort = 1e6;
    let (kp, kd, step, disturbance) = (50.0, 4.0, 0.2, 2.0);
    params.kp[0] = kp;
    params.kd[0] = kd;
    params.gravity_comp = 1.0;
    let inertia = ic + m * l * l;
    let seconds = 6.0;
    let solver = |rate: f64| {
        let mut p = params;
        p.integral_rate = rate;
        let mut s = State::at_rest(&vec![0.0; scene.n_dofs()]);
        s.q_target[0] = step;
        s.history = [s.q_target; simtwin::physics::state::MAX_DELAY];
        s.applied[0] = -disturbance;
        (0..(seconds / h).round() as usize)
            .map(|_| {
                physics_step(&scene, &p, &mut s, h, false).unwrap();
                s.q[0]
            })
            .collect::<Vec<f64>>()
    };
    let closed_loop = |rate: f64| {
        let ki = rate * kp;
        let f = |x: [f64; 3]| [x[1], (kp * (step - x[0]) - kd * x[1] + ki * x[2] - disturbance) / inertia, step - x[0]];
        closed_loop_angle(f, h, seconds)
    };
    let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let rate = 2.0;
    let (pd, pid) = (solver(0.0), solver(rate));
    let (pd_ref, pid_ref) = (closed_loop(0.0), closed_loop(rate));
    let (e_pd, e_pid) = (worst(&pd, &pd_ref), worst(&pid, &pid_ref));
    eprintln!("worst error against the closed loop {e_pd:.2e} / {e_pid:.2e} rad (PD / PID)");
    // Backward Euler at 1 ms (the integral explicit) on a 14 rad/s loop: within 2% of the step.
    let tol = 0.02 * step;
    assert!(e_pd < tol && e_pid < tol, "errors {e_pd} and {e_pid} rad against {tol}");
    let standing = disturbance / kp;
    let (pd_end, pid_end) = (step - pd.last().unwrap(), step - pid.last().unwrap());
    assert!((pd_end - standing).abs() < 0.02 * standing, "the PD servo stands {pd_end} rad off, {standing} expected");
    // After 6 s, three integral time constants and more: within 5% of the PD's standing error.
    assert!(pid_end.abs() < 0.05 * standing, "the PID servo still stands {pid_end} rad off");
}

/// The drives solved at rest (`physics::inverse::holding_offset`) against the solver itself: under the
/// command it gives, the arm that a payload, a short compensation and an encoder offset would sag holds
/// its pose (within 2e-3 rad over 3 s, the f32 solver's settling), where the pose itself as the command
/// lets it sag by more than 0.02 rad; with an integral term the offset is the encoder's alone; with the
/// nominal parameters every offset is exactly zero at every pose tried.
#[test]
fn the_holding_offset_holds_the_arm_where_its_pose_as_the_command_lets_it_sag() {
    use simtwin::physics::inverse::holding_offset;
    let w = World::new();
    let q0 = w.scene.reset_configuration();
    let mut rng = common::Rng(7);
    for _ in 0..20 {
        let mut q = q0.clone();
        for &d in &w.scene.arm_dofs {
            q[d] += rng.range(-0.4, 0.4) as f32;
        }
        let zero = holding_offset(&w.scene, &w.params, &q);
        assert!(zero.iter().all(|&x| x == 0.0), "nominal parameters give a holding offset {zero:?}");
    }
    let mut p = w.params;
    p.gravity_comp = 0.7;
    p.payload_mass = 1.5;
    let e1 = w.scene.arm_dofs[3];
    p.q_offset[e1] = 0.03;
    let drift = |p: &Params<f32>, offset: &[f32; MAX_DOFS]| {
        let mut s = State::at_rest(&q0);
        for &d in &w.scene.robot_dofs {
            s.q_target[d] = q0[d] + offset[d];
        }
        w.steps(p, &mut s, w.seconds(3.0));
        w.scene.arm_dofs.iter().map(|&d| (s.q[d] - q0[d]).abs()).fold(0.0f32, f32::max)
    };
    let offset = holding_offset(&w.scene, &p, &q0);
    let held = drift(&p, &offset);
    let sagged = drift(&p, &[0.0; MAX_DOFS]);
    assert!(held < 2e-3, "under its holding command the arm moved {held} rad in 3 s");
    assert!(sagged > 0.02, "the pose as the command should let this arm sag, it moved only {sagged} rad");
    p.integral_rate = 2.0;
    let with_integral = holding_offset(&w.scene, &p, &q0);
    for &d in &w.scene.arm_dofs {
        assert_eq!(with_integral[d], p.q_offset[d], "with an integral term the offset is the encoder's alone");
    }
}
