use simtwin::config::Config;
use simtwin::physics::{control_step, State};
use simtwin::physics::step::base_transform;
fn main() {
    let cfg = Config::default_embedded();
    let (scene, p) = cfg.build().unwrap();
    let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
    let seed = scene.reset_configuration();
    let (q, ep, er) = scene.grasp_configuration(&roots, &seed, 0.015);
    println!("ik err {ep} {er} q {:?}", q);
    let mut s = State::at_rest(&q);
    let h = (cfg.physics.physics_dt()) as f32;
    let g = scene.gripper_dof;
    s.target[g] = 0.0;
    for step in 0..120 {
        if step == 60 { s.ext_force = [30.0, 0.0, 0.0]; }
        control_step(&scene, &p, &mut s, h, cfg.physics.substeps).unwrap();
        if step % 10 == 0 || step > 110 {
            let h0 = scene.handle_frame(&roots, &s.q).unwrap();
            println!("{step} grip {:.4} drawer {:.4} fn {:?} wrench {:?} est {:?} handle {:?}", s.q[g], s.q[scene.drawer_dof], &s.contact_force[..5], &s.contact_wrench[..3], &s.estimated_wrench[..3], h0.pos);
        }
    }
}
