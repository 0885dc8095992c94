//! The grasp: the closed gripper holds the handle under a 30 N pull without slipping (the tangential
//! contact springs), lets go of a pull beyond its friction capacity, and opens the drawer to 0.3 m when
//! the arm pulls back in position mode.

mod common;
use common::World;
use simtwin::physics::kinematics::{solve_ik, IkTarget};
use simtwin::physics::math::Vec3;
use simtwin::physics::tree::MAX_DOFS;

/// Slip of the handle in the gripper frame (m) while a force pulls the limp, compensated arm away from a
/// locked drawer along the drawer's axis.
fn slip_under_pull(w: &World, pull: f32) -> f32 {
    let s0 = w.grasp(&w.params, 0.5);
    let grip: f32 = s0.contact_force[..2].iter().sum();
    assert!(grip > 30.0, "the closed gripper squeezes the handle with only {grip} N");
    let mut p = w.params;
    p.kp = [0.0; MAX_DOFS];
    p.kd = [0.0; MAX_DOFS];
    p.kp[w.scene.gripper_dof] = w.params.kp[w.scene.gripper_dof];
    p.kd[w.scene.gripper_dof] = w.params.kd[w.scene.gripper_dof];
    p.friction[w.scene.drawer_dof] = 1e4;
    let mut s = s0;
    let r0 = w.handle_in_gripper(&p, &s.q);
    // The world pull axis of the drawer is +x in this scene.
    for i in 0..w.seconds(2.0) {
        let ramp = ((i + 1) as f32 / 30.0).min(1.0);
        s.ext_force = [pull * ramp, 0.0, 0.0];
        w.steps(&p, &mut s, 1);
    }
    assert!(s.q[w.scene.drawer_dof].abs() < 1e-4, "the locked drawer moved");
    (w.handle_in_gripper(&p, &s.q) - r0).length()
}

#[test]
fn closed_grasp_holds_under_a_30_newton_pull() {
    let w = World::new();
    let slip = slip_under_pull(&w, 30.0);
    eprintln!("slip under 30 N: {:.3} mm", slip * 1e3);
    assert!(slip < 2e-3, "the handle slipped {:.2} mm under 30 N", slip * 1e3);
}

#[test]
fn grasp_lets_go_beyond_its_friction_capacity() {
    // Two pads at 20 N each with friction 1 hold at most 40 N: 80 N must pull the gripper off.
    let w = World::new();
    let slip = slip_under_pull(&w, 80.0);
    eprintln!("slip under 80 N: {:.1} mm", slip * 1e3);
    assert!(slip > 1e-2, "80 N slipped only {:.2} mm: friction is not capped at mu N", slip * 1e3);
}

#[test]
fn arm_pulling_back_opens_the_drawer_to_0_3_m() {
    let w = World::new();
    let p = w.params;
    let mut s = w.grasp(&p, 0.5);
    let roots = w.roots(&p);
    let kin = w.kinematics(&p, &s.q);
    let e = w.scene.endpoint_body;
    let start = kin.x[e].point(w.scene.endpoint_local);
    let rotation = kin.x[e].rot;
    let r0 = w.handle_in_gripper(&p, &s.q);
    let speed = 0.1; // m/s along the pull axis (+x)
    let mut q_target = s.q.to_vec();
    let mut worst_slip: f32 = 0.0;
    for i in 0..w.seconds(4.0) {
        let t = (i + 1) as f32 * w.cfg.model.physics.control_dt as f32;
        let goal = start + Vec3::new((speed * t).min(0.34), 0.0, 0.0);
        let target = IkTarget { body: e, local: w.scene.endpoint_local, position: goal, rotation: Some(rotation) };
        solve_ik(&w.scene.tree, &roots, &mut q_target, &w.scene.arm_dofs, &target, 0.05, 20);
        for &d in &w.scene.arm_dofs {
            s.q_target[d] = q_target[d];
        }
        w.steps(&p, &mut s, 1);
        worst_slip = worst_slip.max((w.handle_in_gripper(&p, &s.q) - r0).length());
    }
    let opening = s.q[w.scene.drawer_dof];
    eprintln!("opening {opening:.3} m, worst slip {:.3} mm", worst_slip * 1e3);
    assert!(opening >= 0.3, "the drawer opened only {opening:.3} m");
    assert!(worst_slip < 5e-3, "the handle moved {:.2} mm in the gripper while pulling", worst_slip * 1e3);
}

#[test]
fn fingertips_stop_at_the_closed_drawer_front() {
    // The open gripper is driven 3 cm past the drawer front: the pad corners must meet the drawer box,
    // hold the arm off it (penetration of a few tenths of a millimetre) and push the drawer against its
    // closed stop.
    let w = World::new();
    let p = w.params;
    let roots = w.roots(&p);
    let (mut q, _, _) = w.scene.grasp_configuration(&roots, &w.scene.reset_configuration(), 0.015);
    let mut s = simtwin::physics::State::at_rest(&q);
    let kin = w.kinematics(&p, &s.q);
    let e = w.scene.endpoint_body;
    let start = kin.x[e].point(w.scene.endpoint_local);
    let target = IkTarget {
        body: e,
        local: w.scene.endpoint_local,
        position: start - Vec3::new(0.03, 0.0, 0.0),
        rotation: Some(kin.x[e].rot),
    };
    solve_ik(&w.scene.tree, &roots, &mut q, &w.scene.arm_dofs, &target, 0.05, 100);
    for &d in &w.scene.arm_dofs {
        s.q_target[d] = q[d];
    }
    w.steps(&p, &mut s, w.seconds(1.5));
    let corner_slots: Vec<usize> = (0..w.scene.slots.len()).filter(|&k| w.scene.slots[k].corner.is_some()).collect();
    let push: f32 = corner_slots.iter().map(|&k| s.contact_force[k]).sum();
    assert!(push > 5.0, "the pad corners carry only {push} N against the drawer front");
    let kin = w.kinematics(&p, &s.q);
    let mut deepest: f32 = 0.0;
    for &k in &corner_slots {
        let c = simtwin::physics::contacts::slot_geometry(&w.scene, &p, &kin, k);
        deepest = deepest.max(-c.distance);
    }
    assert!(deepest < 2e-3, "a pad corner sank {:.2} mm into the drawer front", deepest * 1e3);
    assert!(s.q[w.scene.drawer_dof] > -1e-4, "the drawer went through its closed stop: {}", s.q[w.scene.drawer_dof]);
    eprintln!("push {push:.1} N, deepest corner {:.3} mm", deepest * 1e3);
}
