//! The GPU backend against the CPU backend through the `Engine` trait: the real WGSL solver (on lavapipe
//! where no GPU exists) and the Rust reference, from the same states, parameters and actions, with
//! contacts active; and the guard and masked resets on the device.

mod common;
use common::{software, World};
use simtwin::backend::gpu::{GpuBatch, GpuContext};
use simtwin::backend::layout::Soa;
use simtwin::backend::{create, AdapterKind, BackendKind, Engine, EngineSpec};
use simtwin::physics::tree::MAX_DOFS;
use simtwin::physics::{State, StepError};
use std::mem::offset_of;
use std::sync::Arc;

fn engines(w: &World, ctx: Arc<GpuContext>, start: &State<f32>, envs: usize) -> (Box<dyn Engine>, GpuBatch) {
    let spec = EngineSpec::new(Arc::new(w.scene.clone()), &w.params, start, envs, &w.cfg.model.physics);
    let cpu = create(BackendKind::Cpu, AdapterKind::Hardware, spec).unwrap();
    let t0 = std::time::Instant::now();
    let gpu = GpuBatch::new(ctx, &w.scene, &w.params, start, envs, w.h, w.cfg.model.physics.substeps).unwrap();
    eprintln!("GPU pipeline built in {:?}", t0.elapsed());
    (cpu, gpu)
}

#[test]
fn gpu_and_cpu_trajectories_agree_with_contacts() {
    let Some(ctx) = software() else { return };
    let w = World::new();
    let envs = 32;
    let start = w.grasp(&w.params, 0.3);
    let (mut cpu, mut gpu) = engines(&w, ctx, &start, envs);
    // Different cabinets, drawers, delays, servo velocity filters and integral terms per environment:
    // the parameters are really per environment.
    let mut params = Soa::new(envs, &w.params);
    for e in 0..envs {
        let mut p = w.params;
        p.damping[w.scene.drawer_dof] *= 1.0 + 0.05 * e as f32;
        p.cabinet_base[0] += 0.0005 * (e % 4) as f32;
        p.delay = (e % 3) as f32;
        p.velocity_filter = 0.004 * (e % 5) as f32;
        p.integral_rate = 1.5 * (e % 2) as f32;
        params.set(e, &p);
    }
    cpu.set_params(&params).unwrap();
    gpu.set_params(&params).unwrap();
    let n = w.scene.n_dofs();
    let steps = 300;
    let (mut worst_q, mut worst_drawer, mut worst_wrench, mut peak_wrench) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let t0 = std::time::Instant::now();
    for k in 0..steps {
        // The same open-loop actions on both: a slow pull back with a wiggle per environment.
        let mut targets = vec![0.0f32; MAX_DOFS * envs];
        for e in 0..envs {
            for d in 0..MAX_DOFS {
                targets[d * envs + e] = start.q_target[d];
            }
            for (i, &d) in w.scene.arm_dofs.iter().enumerate() {
                let wiggle = 0.05 * (k as f32 * 0.05 + e as f32 * 0.3 + i as f32).sin();
                targets[d * envs + e] += wiggle - if i == 1 { 0.0005 * k as f32 } else { 0.0 };
            }
        }
        cpu.set_targets(&targets).unwrap();
        gpu.set_targets(&targets).unwrap();
        cpu.step().unwrap();
        Engine::step(&mut gpu).unwrap();
        if k % 50 == 49 {
            let (a, b) = (cpu.read_state().unwrap(), Engine::read_state(&mut gpu).unwrap());
            for e in 0..envs {
                let (a, b) = (a.get(e), b.get(e));
                for d in 0..n {
                    worst_q = worst_q.max((a.q[d] - b.q[d]).abs());
                }
                worst_drawer = worst_drawer.max((a.q[w.scene.drawer_dof] - b.q[w.scene.drawer_dof]).abs());
                for i in 0..3 {
                    worst_wrench = worst_wrench.max((a.contact_wrench[i] - b.contact_wrench[i]).abs());
                    peak_wrench = peak_wrench.max(a.contact_wrench[i].abs());
                }
            }
        }
    }
    eprintln!(
        "{steps} steps of {envs} envs in {:?}: worst |q_cpu - q_gpu| {worst_q:.2e} rad, drawer {worst_drawer:.2e} m, contact force {worst_wrench:.2e} N of {peak_wrench:.2e} N at most",
        t0.elapsed()
    );
    assert_eq!(gpu.guard_resets().unwrap(), vec![0; envs], "no GPU environment may fail");
    assert_eq!(cpu.guard_resets().unwrap(), vec![0; envs]);
    let g = Engine::read_state(&mut gpu).unwrap();
    let active: usize = (0..envs).map(|e| g.get(e).contact_force.iter().filter(|f| **f > 0.0).count()).sum();
    assert!(active >= envs, "contacts must be active on the GPU: {active} active slots over {envs} envs");
    let opened = (0..envs).map(|e| g.get(e).q[w.scene.drawer_dof]).fold(0.0f32, f32::max);
    assert!(opened > 0.005, "the pull should open the drawers a little (max {opened} m)");
    assert!(worst_q < 1e-3, "joint trajectories differ by {worst_q} rad");
    assert!(worst_drawer < 1e-4, "drawer openings differ by {worst_drawer} m");
    // The stiff contacts turn the small trajectory difference into a force difference: measured 0.30 N
    // of a 51 N peak on lavapipe (0.6%). 3% of the peak keeps about the joints' bound's margin over
    // what was measured (1e-3 rad against 1.8e-4), and a contact stage that disagrees fails it.
    assert!(peak_wrench > 1.0, "the pads must press on the bar (largest contact force {peak_wrench} N)");
    assert!(
        worst_wrench < 0.03 * peak_wrench,
        "contact forces differ by {worst_wrench} N against a largest contact force of {peak_wrench} N"
    );
}

#[test]
fn gpu_guard_and_masked_reset() {
    let Some(ctx) = software() else { return };
    let w = World::new();
    let envs = 5;
    let start = State::at_rest(&w.scene.reset_configuration());
    let (_, mut gpu) = engines(&w, ctx, &start, envs);
    let mut s = Engine::read_state(&mut gpu).unwrap();
    let mut bad = s.get(3);
    bad.q_target[0] = f32::NAN;
    s.set(3, &bad);
    let mut moved = s.get(1);
    moved.q[0] += 0.2;
    moved.q_target[0] += 0.2;
    s.set(1, &moved);
    Engine::write_state(&mut gpu, &s).unwrap();
    Engine::step(&mut gpu).unwrap();
    assert_eq!(gpu.guard_resets().unwrap(), vec![0, 0, 0, 1, 0]);
    assert_eq!(gpu.failures().unwrap()[3], Some(StepError::NonFiniteInput));
    let after = Engine::read_state(&mut gpu).unwrap();
    assert_eq!(after.get(3).q, start.q, "the guard put the failed environment back to the reset state");
    assert!((after.get(1).q[0] - start.q[0]).abs() > 0.1);
    gpu.reset(&[false, true, false, false, false]).unwrap();
    let q0 = gpu.read_words(offset_of!(State<f32>, q) / 4, 1).unwrap();
    assert_eq!(q0[1], start.q[0], "the masked environment was reset");
    assert_eq!(q0[3], start.q[0], "the guard-reset environment stays at the reset state");
    assert_eq!(gpu.failures().unwrap()[1], None);
}
