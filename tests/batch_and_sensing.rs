//! The batched container against single-environment stepping, and the two force sensors against each
//! other at rest.

mod common;
use common::World;
use simtwin::backend::cpu::CpuBatch;
use simtwin::backend::layout::Soa;
use simtwin::physics::State;
use std::sync::Arc;

#[test]
fn soa_round_trips_and_is_word_major() {
    let w = World::new();
    let mut a = State::at_rest(&w.scene.reset_configuration());
    let mut soa = Soa::new(5, &a);
    a.q[0] = 42.0;
    soa.set(3, &a);
    assert_eq!(soa.get(3).q[0], 42.0);
    assert_eq!(soa.get(2).q[0], w.scene.reset_configuration()[0]);
    // q[0] is word 0: environment 3's copy sits at index 3.
    assert_eq!(soa.words()[3], 42.0);
    assert_eq!(Soa::<State<f32>>::WORDS * 4, std::mem::size_of::<State<f32>>());
}

#[test]
fn batch_matches_single_environment_stepping_bit_for_bit() {
    let w = World::new();
    let scene = Arc::new(w.scene.clone());
    let start = w.grasp(&w.params, 0.3);
    let envs = 37;
    let mut batch = CpuBatch::new(scene.clone(), &w.params, &start, envs, w.h, w.cfg.model.physics.substeps);
    let mut singles = vec![start; envs];
    let mut params = Vec::new();
    for e in 0..envs {
        let mut p = w.params;
        p.damping[w.scene.drawer_dof] *= 1.0 + 0.02 * e as f32;
        p.cabinet_base[0] += 0.001 * (e % 5) as f32;
        batch.params.set(e, &p);
        params.push(p);
    }
    for k in 0..60 {
        for e in 0..envs {
            let mut s = batch.state.get(e);
            for (i, &d) in w.scene.arm_dofs.iter().enumerate() {
                let delta = 0.002 * (((k * 7 + e * 3 + i) % 11) as f32 - 5.0);
                s.q_target[d] += delta;
                singles[e].q_target[d] += delta;
            }
            batch.state.set(e, &s);
        }
        batch.step();
        for e in 0..envs {
            w.steps(&params[e], &mut singles[e], 1);
        }
    }
    for e in 0..envs {
        let b = batch.state.get(e);
        assert!(batch.failed[e].is_none());
        assert_eq!(b.q, singles[e].q, "env {e}: the batch diverged from single stepping");
        assert_eq!(b.qd, singles[e].qd);
        assert_eq!(b.spring, singles[e].spring);
    }
    // The parameters matter: different cabinets give different drawers.
    assert_ne!(batch.state.get(0).q, batch.state.get(1).q);
}

#[test]
fn the_guard_resets_a_failed_environment_and_counts_it() {
    let w = World::new();
    let start = State::at_rest(&w.scene.reset_configuration());
    let mut batch = CpuBatch::new(Arc::new(w.scene.clone()), &w.params, &start, 4, w.h, w.cfg.model.physics.substeps);
    let mut s = batch.state.get(2);
    s.q_target[0] = f32::NAN;
    s.q[1] += 0.3;
    batch.state.set(2, &s);
    batch.step();
    assert_eq!(batch.failed[2], Some(simtwin::physics::StepError::NonFiniteInput));
    assert_eq!(batch.guard_resets, vec![0, 0, 1, 0]);
    assert_eq!(batch.state.get(2).q, start.q, "the failed environment is back at the reset state");
    batch.step();
    assert_eq!(batch.guard_resets, vec![0, 0, 1, 0], "after the reset it steps normally");
    assert!(batch.failed.iter().enumerate().all(|(e, f)| e == 2 || f.is_none()));
}

#[test]
fn estimated_wrench_agrees_with_the_contact_wrench_at_rest() {
    // The arm holds a locked drawer and pulls it by a position offset: at rest, the wrench Baxter
    // infers from its joint torques must equal the contact wrench on the gripper (base frame).
    let w = World::new();
    let mut p = w.params;
    p.friction[w.scene.drawer_dof] = 1e4;
    let mut s = w.grasp(&p, 0.5);
    let mut q_target = s.q;
    // Pull back: shoulder and elbow targets nudged so the arm leans away from the cabinet.
    q_target[w.scene.arm_dofs[1]] -= 0.02;
    q_target[w.scene.arm_dofs[3]] -= 0.02;
    s.q_target = q_target;
    s.q_target[w.scene.gripper_dof] = 0.0;
    w.steps(&p, &mut s, w.seconds(2.0));
    let c = s.contact_wrench;
    let e = s.estimated_wrench;
    let force = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    eprintln!("contact wrench {c:?}\nestimated      {e:?}");
    assert!(force > 5.0, "the pull should load the grasp, contact force only {force} N");
    for i in 0..3 {
        assert!((c[i] - e[i]).abs() < 0.01 * force + 0.05, "force axis {i}: contact {:?} vs estimate {:?}", &c[..3], &e[..3]);
    }
    for i in 3..6 {
        assert!((c[i] - e[i]).abs() < 0.01, "torque axis {i}: contact {:?} vs estimate {:?}", &c[3..], &e[3..]);
    }
}

#[test]
fn a_payload_in_the_gripper_reads_as_its_weight_at_the_end_effector() {
    // A point mass the robot's gravity model does not know of, held in free space: at rest Baxter's
    // estimate must read exactly its weight, straight down, with no torque about the end-effector point
    // (the mass sits at that point; the base is only yawed, so "down" is -z in the base frame too).
    let w = World::new();
    let mut p = w.params;
    let mass = 1.5f32;
    p.payload_mass = mass;
    let mut s = State::at_rest(&w.scene.reset_configuration());
    w.steps(&p, &mut s, w.seconds(3.0));
    let e = s.estimated_wrench;
    let weight = mass * 9.81;
    eprintln!("estimated wrench {e:?}, weight {weight} N");
    assert!(s.contact_wrench.iter().all(|c| *c == 0.0), "the arm must hang free: {:?}", s.contact_wrench);
    assert!((e[2] + weight).abs() < 0.01 * weight, "fz {} against -{weight} N", e[2]);
    assert!(e[0].abs() < 0.01 * weight && e[1].abs() < 0.01 * weight, "horizontal force {:?}", &e[..2]);
    for (i, t) in e[3..].iter().enumerate() {
        assert!(t.abs() < 0.005, "torque axis {i} about the end effector: {t} N m");
    }
}

/// What a wrist sensor carries: the links merged into the end effector's body after its own (Baxter's
/// hand and gripper base, 0.19125 + 0.3 kg in the URDF), not the wrist link it sits on (0.35093 kg),
/// and the two fingers below it; the load's centre lies between the wrist and the end-effector point.
#[test]
fn the_wrist_load_is_the_hand_beyond_the_wrist_link() {
    let cfg = simtwin::config::Config::default_embedded();
    let (scene, _) = cfg.model.build().unwrap();
    let w = &scene.wrist_load;
    assert_eq!(w.body, scene.endpoint_body);
    assert!((w.mass - (0.19125 + 0.3)).abs() < 1e-5, "wrist load {} kg", w.mass);
    let mut below: Vec<&str> = w.below.iter().map(|&b| scene.tree.bodies[b].name.as_str()).collect();
    below.sort();
    assert_eq!(below, ["right_gripper_l_finger", "right_gripper_r_finger"]);
    let along = w.com.dot(scene.endpoint_local) / scene.endpoint_local.dot(scene.endpoint_local);
    assert!(along > 0.0 && along < 1.0, "the load's centre at {along:.2} of the way to the end-effector point");
}

/// The wrist sensor's load against a second computation: its weight is the hand's mass (with the
/// fingers and a payload) times gravity, and its momentum the mass-weighted velocity of the load's
/// centres taken by central differences of their positions (forward kinematics alone), not from the
/// joint-rate Jacobian the replay uses.
#[test]
fn the_wrist_load_weighs_the_hand_and_its_momentum_follows_its_positions() {
    use simtwin::physics::kinematics::{forward_kinematics, Kinematics};
    use simtwin::physics::step::base_transform;
    let cfg = simtwin::config::Config::default_embedded();
    let (scene, mut p) = cfg.model.build().unwrap();
    p.payload_mass = 0.7;
    let w = &scene.wrist_load;
    let mut q = [0.0f32; simtwin::physics::tree::MAX_DOFS];
    let mut qd = q;
    for (k, &d) in scene.arm_dofs.iter().enumerate() {
        q[d] = 0.3 - 0.1 * k as f32;
        qd[d] = 0.4 + 0.15 * k as f32 * if k % 2 == 0 { 1.0 } else { -1.0 };
    }
    let load = simtwin::sysid::replay::wrist_load(&scene, &p, &q, &qd);
    let fingers: f32 = w.below.iter().map(|&b| scene.tree.bodies[b].inertia.mass).sum();
    let mass = w.mass + fingers + 0.7;
    assert!((load[2] + 9.81 * mass as f64).abs() < 1e-4 && load[0].abs() < 1e-5 && load[1].abs() < 1e-5, "weight {load:?}");
    // Centres of the load's parts in the world at q + s qd.
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let centre = |s: f64| -> [f64; 3] {
        let mut qs = q;
        for d in 0..qs.len() {
            qs[d] = (q[d] as f64 + s * qd[d] as f64) as f32;
        }
        let mut kin = Kinematics::default();
        forward_kinematics(&scene.tree, &roots, &qs, &mut kin);
        let payload = simtwin::physics::math::Vec3::new(p.payload_com[0], p.payload_com[1], p.payload_com[2]);
        let mut sum = [0.0; 3];
        let parts = [(w.body, w.com, w.mass), (w.body, payload, 0.7)]
            .into_iter()
            .chain(w.below.iter().map(|&b| (b, scene.tree.bodies[b].inertia.com, scene.tree.bodies[b].inertia.mass)));
        for (b, c, m) in parts {
            let x = kin.x[b].point(c);
            let x = roots[0].rot.tmul_vec(x);
            for (s, v) in sum.iter_mut().zip([x.x, x.y, x.z]) {
                *s += (m * v) as f64;
            }
        }
        sum
    };
    let h = 1e-3;
    let (a, b) = (centre(-h), centre(h));
    for k in 0..3 {
        let fd = (b[k] - a[k]) / (2.0 * h);
        assert!(
            (load[3 + k] - fd).abs() < 2e-3 * (1.0 + fd.abs()),
            "momentum {k}: {} from the Jacobian, {fd} from positions",
            load[3 + k]
        );
    }
}
