//! The GPU backend against the CPU backend: the real WGSL solver (on lavapipe where no GPU exists) and
//! the Rust reference, from the same states, parameters and actions, with contacts active.

mod common;
use common::World;
use simtwin::backend::cpu::CpuBatch;
use simtwin::backend::gpu::{AdapterChoice, GpuBatch, GpuContext};
use simtwin::backend::layout::Soa;
use simtwin::physics::State;
use std::mem::offset_of;
use std::sync::Arc;

fn software() -> Option<Arc<GpuContext>> {
    match GpuContext::new(AdapterChoice::Software) {
        Ok(c) => Some(c),
        Err(e) => {
            assert!(std::env::var_os("CI").is_none(), "CI must provide a software Vulkan adapter (mesa-vulkan-drivers): {e}");
            eprintln!("SKIPPED: no software adapter: {e}");
            None
        }
    }
}

#[test]
fn gpu_and_cpu_trajectories_agree_with_contacts() {
    let Some(ctx) = software() else { return };
    let w = World::new();
    let scene = Arc::new(w.scene.clone());
    let envs = 32;
    let start = w.grasp(&w.params, 0.3);
    let mut cpu = CpuBatch::new(scene.clone(), &w.params, &start, envs, w.h, w.cfg.physics.substeps);
    // Different cabinets and drives per environment, so that the parameters are really per environment.
    let mut params = Soa::new(envs, &w.params);
    for e in 0..envs {
        let mut p = w.params;
        p.damping[w.scene.drawer_dof] *= 1.0 + 0.05 * e as f32;
        p.cabinet_base[0] += 0.0005 * (e % 4) as f32;
        p.delay = (e % 3) as f32;
        params.set(e, &p);
        cpu.params.set(e, &p);
    }
    let t0 = std::time::Instant::now();
    let gpu = GpuBatch::new(ctx, &w.scene, &w.params, &start, envs, w.h, w.cfg.physics.substeps).unwrap();
    eprintln!("GPU pipeline built in {:?}", t0.elapsed());
    gpu.write_params(&params);
    let target_word = offset_of!(State<f32>, q_target) / 4;
    let n = w.scene.n_dofs();
    let steps = 300;
    let mut worst_q: f32 = 0.0;
    let mut worst_drawer: f32 = 0.0;
    let t0 = std::time::Instant::now();
    for k in 0..steps {
        // The same open-loop actions on both: a slow pull back with a wiggle per environment.
        for e in 0..envs {
            let mut s = cpu.state.get(e);
            for (i, &d) in w.scene.arm_dofs.iter().enumerate() {
                s.q_target[d] = start.q_target[d] + 0.05 * ((k as f32 * 0.05 + e as f32 * 0.3 + i as f32).sin())
                    - if i == 1 { 0.0005 * k as f32 } else { 0.0 };
            }
            cpu.state.set(e, &s);
        }
        let targets: Vec<f32> = (0..simtwin::physics::tree::MAX_DOFS)
            .flat_map(|d| (0..envs).map(move |e| (d, e)))
            .map(|(d, e)| cpu.state.get(e).q_target[d])
            .collect();
        gpu.write_state_words(target_word, &targets);
        cpu.step();
        gpu.step();
        if k % 50 == 49 || k == steps - 1 {
            let g = gpu.read_state().unwrap();
            for e in 0..envs {
                let (a, b) = (cpu.state.get(e), g.get(e));
                for d in 0..n {
                    worst_q = worst_q.max((a.q[d] - b.q[d]).abs());
                }
                worst_drawer = worst_drawer.max((a.q[w.scene.drawer_dof] - b.q[w.scene.drawer_dof]).abs());
            }
        }
    }
    eprintln!(
        "{steps} steps of {envs} envs in {:?}: worst |q_cpu - q_gpu| {worst_q:.2e}, drawer {worst_drawer:.2e} m",
        t0.elapsed()
    );
    let failures = gpu.failures().unwrap();
    assert!(failures.iter().all(|f| f.is_none()), "GPU failures: {failures:?}");
    let g = gpu.read_state().unwrap();
    let active: usize = (0..envs).map(|e| g.get(e).contact_force.iter().filter(|f| **f > 0.0).count()).sum();
    assert!(active >= envs, "contacts must be active on the GPU: {active} active slots over {envs} envs");
    assert!(worst_q < 1e-3, "joint trajectories differ by {worst_q} rad");
    assert!(worst_drawer < 1e-4, "drawer openings differ by {worst_drawer} m");
}
