//! Random actions on many environments: no solver failure, no NaN, no explosion (bounded velocities),
//! from the reset pose and from a closed grasp.

mod common;
use common::World;
use simtwin::backend::random::{Draws, Stream};
use simtwin::backend::{create, AdapterKind, BackendKind, EngineSpec};
use simtwin::cli::rollout::{apply_action, ACTION_DIM};
use simtwin::physics::tree::MAX_DOFS;
use simtwin::physics::State;
use std::sync::Arc;

fn random_actions(start: State<f32>, envs: usize, steps: usize, seed: u64) {
    let w = World::new();
    let scene = Arc::new(w.scene.clone());
    let spec = EngineSpec::new(scene.clone(), &w.params, &start, envs, &w.cfg.model.physics);
    let mut engine = create(BackendKind::Cpu, AdapterKind::Hardware, spec).unwrap();
    let mut targets = vec![0.0f32; MAX_DOFS * envs];
    for d in 0..MAX_DOFS {
        for e in 0..envs {
            targets[d * envs + e] = start.q_target[d];
        }
    }
    let dt = w.cfg.model.physics.control_dt as f32;
    let mut max_speed: f32 = 0.0;
    let mut max_drawer: f32 = 0.0;
    for step in 0..steps {
        for e in 0..envs {
            let mut d = Draws::new(seed, e as u32, step as u32, Stream::Action);
            let mut a = [0.0f32; ACTION_DIM];
            for v in a.iter_mut() {
                *v = 2.0 * d.uniform() - 1.0;
            }
            apply_action(&scene, &a, dt, &mut targets, envs, e);
        }
        engine.set_targets(&targets).unwrap();
        engine.step().unwrap();
        if step % 25 == 0 {
            let s = engine.read_state().unwrap();
            for e in 0..envs {
                let s = s.get(e);
                for d in 0..w.scene.n_dofs() {
                    assert!(s.q[d].is_finite() && s.qd[d].is_finite(), "env {e} step {step}: non-finite state");
                    if d != w.scene.gripper_dof {
                        max_speed = max_speed.max(s.qd[d].abs());
                    }
                }
                max_drawer = max_drawer.max(s.q[w.scene.drawer_dof]);
            }
        }
    }
    let resets: u32 = engine.guard_resets().unwrap().iter().sum();
    eprintln!(
        "{envs} envs x {steps} steps: max joint speed {max_speed:.2} rad/s, max drawer {max_drawer:.3} m, guard resets {resets}"
    );
    assert_eq!(resets, 0, "the solver failed {resets} times");
    // Baxter's joints are rated 1.5-4 rad/s; the drives track slow random targets well below that.
    assert!(max_speed < 10.0, "a joint reached {max_speed} rad/s: an explosion");
    assert!(max_drawer <= 0.4 + 1e-3, "a drawer passed its end stop: {max_drawer}");
}

#[test]
fn random_actions_from_the_reset_pose() {
    let w = World::new();
    random_actions(State::at_rest(&w.scene.reset_configuration()), 256, 500, 1);
}

#[test]
fn random_actions_from_a_closed_grasp() {
    let w = World::new();
    random_actions(w.grasp(&w.params, 0.3), 256, 500, 2);
}
