//! `simtwin bench`: environment steps per second of the batched solver, with the gripper closed on the
//! handle (contacts active) and random joint-velocity actions.

use crate::backend::cpu::CpuBatch;
use crate::cli::common::{grasped_state, Rng};
use crate::config::Config;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Engine: only `cpu` exists so far.
    #[arg(long, default_value = "cpu")]
    pub backend: String,
    /// Environments; without it the sweep 1, 64, 1024, 4096 runs.
    #[arg(long)]
    pub envs: Option<usize>,
    /// Control steps per timed repeat.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Timed repeats; the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Reset every environment to the grasp every N control steps (0: never), so contacts stay active.
    #[arg(long, default_value_t = 100)]
    pub episode_steps: usize,
    /// Worker threads (default: rayon's choice, one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object per run instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.backend == "cpu",
        "--backend {}: only the cpu backend exists so far (the GPU backend comes with its own issue)",
        args.backend
    );
    anyhow::ensure!(args.steps > 0 && args.repeats > 0, "--steps and --repeats must be at least 1");
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().map_err(|e| anyhow::anyhow!("--threads {t}: {e}"))?;
    }
    let cfg = Config::load(args.config.as_deref())?;
    let (scene, params) = cfg.build()?;
    let scene = Arc::new(scene);
    let sizes = args.envs.map(|n| vec![n]).unwrap_or_else(|| vec![1, 64, 1024, 4096]);
    if !args.json {
        println!("{:>6} {:>14} {:>16} {:>10} {:>8}", "envs", "env-steps/s", "physics-steps/s", "contacts", "threads");
    }
    for envs in sizes {
        anyhow::ensure!(envs > 0, "--envs must be at least 1");
        let start = grasped_state(&scene, &params, &cfg.physics);
        let mut batch =
            CpuBatch::new(scene.clone(), &params, &start, envs, cfg.physics.physics_dt() as f32, cfg.physics.substeps);
        let seed = args.seed.unwrap_or(0);
        let mut step_count = 0u64;
        let control_dt = cfg.physics.control_dt as f32;
        let mut rates = Vec::new();
        let mut contact_sum = 0.0f64;
        let mut contact_samples = 0usize;
        let mut step_in_episode = 0usize;
        // One untimed repeat warms caches and the thread pool.
        for repeat in 0..=args.repeats {
            let t0 = Instant::now();
            for _ in 0..args.steps {
                if args.episode_steps > 0 && step_in_episode == args.episode_steps {
                    for e in 0..envs {
                        batch.set_state(e, &start);
                    }
                    step_in_episode = 0;
                }
                let step_key = step_count;
                batch.step_with(|e, s| {
                    let mut rng = Rng::keyed(seed, e as u64, step_key);
                    for &d in &scene.arm_dofs {
                        let dof = &scene.tree.dofs[d];
                        // The released code's action scale: target += dt * a * 0.5 rad/s, a in [-1, 1].
                        s.q_target[d] = (s.q_target[d] + control_dt * 0.5 * rng.uniform(-1.0, 1.0)).clamp(dof.lower, dof.upper);
                    }
                });
                step_count += 1;
                step_in_episode += 1;
            }
            let elapsed = t0.elapsed().as_secs_f64();
            if repeat > 0 {
                rates.push((envs * args.steps) as f64 / elapsed);
            }
            for e in 0..envs.min(64) {
                let s = batch.state.get(e);
                contact_sum += s.contact_force.iter().filter(|f| **f > 0.0).count() as f64;
                contact_samples += 1;
            }
        }
        let failed = batch.failed.iter().filter(|f| f.is_some()).count();
        anyhow::ensure!(failed == 0, "{failed} of {envs} environments failed during the benchmark");
        rates.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let median = rates[rates.len() / 2];
        let threads = rayon::current_num_threads();
        let mean_contacts = contact_sum / contact_samples.max(1) as f64;
        if args.json {
            let j = serde_json::json!({
                "backend": "cpu",
                "envs": envs,
                "steps": args.steps,
                "repeats": args.repeats,
                "env_steps_per_s": median,
                "env_steps_per_s_all": rates,
                "physics_steps_per_s": median * cfg.physics.substeps as f64,
                "control_dt": cfg.physics.control_dt,
                "physics_dt": cfg.physics.physics_dt(),
                "substeps": cfg.physics.substeps,
                "threads": threads,
                "episode_steps": args.episode_steps,
                "mean_active_contacts": mean_contacts,
            });
            println!("{j}");
        } else {
            println!(
                "{envs:>6} {median:>14.0} {:>16.0} {mean_contacts:>10.2} {threads:>8}",
                median * cfg.physics.substeps as f64
            );
        }
    }
    Ok(())
}
