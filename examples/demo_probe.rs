use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::task::CabinetEnv;
fn main() {
    let mut cfg = Config::default_embedded();
    cfg.task.randomization.enabled = std::env::args().nth(1).is_some();
    let mut env = CabinetEnv::new(&cfg, BackendKind::Cpu, AdapterKind::Hardware, 1, 3).unwrap();
    for step in 0..500 {
        let a = env.demo_actions();
        let out = env.step(&a).unwrap();
        if step % 20 == 0 || out.done[0] {
            let st = env.engine.read_state().unwrap().get(0);
            let err: Vec<f32> = (0..7).map(|d| ((st.q[d] - st.q_target[d]) * 1000.0).round() / 1000.0).collect();
            println!(
                "  q-q_target {:?} tau {:?} cf {:?} q {:?}",
                err,
                st.tau_actuator[..7].iter().map(|v| v.round()).collect::<Vec<_>>(),
                st.contact_force[..3].iter().map(|v| v.round()).collect::<Vec<_>>(),
                st.q[..8].iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>()
            );
            let f = env.last_features[0];
            let d = f.grasp_point - f.handle_point;
            println!(
                "  grasp-handle {:.3} {:.3} {:.3}  lf.z-h {:.3} rf.z-h {:.3} gz {:?}",
                d.x,
                d.y,
                d.z,
                f.left_point.z - f.handle_point.z,
                f.right_point.z - f.handle_point.z,
                f.gripper_z
            );
            println!(
                "{step} a={:?} open={:.3} as={:?} w={:?}",
                a.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(),
                out.info[0].opening,
                out.info[0].abstract_state,
                out.info[0].wrench.map(|v| v.round())
            );
        }
    }
}
