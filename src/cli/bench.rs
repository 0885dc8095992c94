//! `simtwin bench`: environment steps per second and memory per environment against the number of
//! environments, for each backend, in one run (so the figures are comparable), with the gripper closed on
//! the handle (contacts active) and random joint-velocity actions. Writes a table, CSV, JSON and a PNG
//! plot to the run folder.
//!
//! Memory comes two ways, named apart: `record_bytes_per_env` is computed from the sizes of the
//! per-environment records (what the solver needs at the least), `measured_bytes_per_env` is measured:
//! on a GPU the bytes wgpu's allocator holds on the engine's device, on the CPU the growth of this
//! process's resident set while the engine is built and stepped (Linux only; page-granular and subject
//! to the allocator's reuse of freed memory, so read it at thousands of environments).
//!
//! `--learner` (the learner's own speed) is `bench/learner.rs`.

use crate::backend::layout::Soa;
use crate::backend::random::{Draws, Stream};
use crate::backend::{create, AdapterKind, BackendKind, EngineSpec};
use crate::cli::common::grasped_state;
use crate::cli::config::Config;
use crate::cli::rollout::{apply_action, ACTION_DIM};
use crate::io::plot::{palette, LinePlot, Scale, Series};
use crate::physics::tree::MAX_DOFS;
use crate::physics::{Params, State};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

mod learner;
pub use learner::LearnerBench;
use learner::{learner_rows, run_learner};

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Backends to measure, comma separated: cpu, gpu, auto.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "cpu")]
    pub backend: Vec<BackendKind>,
    /// With the GPU backend: `software` measures the shaders on a software adapter (lavapipe).
    #[arg(long, value_enum, default_value = "hardware")]
    pub adapter: AdapterKind,
    /// Environment counts, comma separated (default: 1,64,1024,4096; on a GPU up to 65536).
    #[arg(long, value_delimiter = ',')]
    pub envs: Option<Vec<usize>>,
    /// Control steps per timed repeat.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Timed repeats; the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Reset every environment to the grasp every N control steps (0: never), so contacts stay active.
    #[arg(long, default_value_t = 100)]
    pub episode_steps: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print one JSON object per measurement instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Run folder (default: runs/bench-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Measure the learner instead of the simulator: SAC updates per second at these batch sizes, on
    /// the learner device of each backend (cpu: burn-ndarray; gpu: burn-wgpu on the simulator's device).
    #[arg(long, value_delimiter = ',')]
    pub learner: Option<Vec<usize>>,
    /// Measure the whole training loop instead (the `large` regime's settings at each `--envs`, for
    /// `--steps` control steps, no demonstration or evaluation): env-steps/s, updates/s, and what
    /// crosses between host and GPU per environment step.
    #[arg(long)]
    pub pipeline: bool,
    /// With `--pipeline`, the GPU engine and the GPU learner: the host-mediated loop instead of the
    /// device-resident one.
    #[arg(long)]
    pub host_loop: bool,
    /// The device check, everything a GPU should be measured on in one run of a few minutes: physics
    /// alone from 1,024 to 65,536 environments (the CPU engine beside it at 1,024 and 4,096), the
    /// training loop at 4,096 (device-resident with `--features gpu-learner`), the learner's updates
    /// per second at batch 256 and 4,096, and the GPU's parity with the CPU reference; one device.json
    /// and one device.png. Takes `--adapter`; ignores the other sizes.
    #[arg(long)]
    pub all: bool,
    /// With `--all`: small sizes (64 and 256 environments, a few steps), for a software adapter in CI.
    #[arg(long)]
    pub small: bool,
}

pub struct Measurement {
    pub backend: String,
    pub adapter: String,
    pub envs: usize,
    pub env_steps_per_s: f64,
    pub all: Vec<f64>,
    pub record_bytes_per_env: usize,
    pub measured_bytes_per_env: Option<f64>,
    pub mean_active_contacts: f64,
    pub guard_resets: u32,
}

/// Bytes one environment's records take: its state and parameter records and the three
/// per-environment words (status, reset mask, guard count). Computed, not measured.
pub fn record_bytes_per_env() -> usize {
    (Soa::<State<f32>>::WORDS + Soa::<Params<f32>>::WORDS + 3) * 4
}

/// This process's resident set in bytes (Linux), for the CPU engine's measured memory.
fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    (page > 0).then(|| pages * page as u64)
}

/// This process's peak resident set in bytes (Linux: VmHWM).
fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: u64 = status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.steps > 0 && args.repeats > 0, "--steps and --repeats must be at least 1");
    if let Some(batches) = args.learner.clone() {
        return run_learner(&args, &batches);
    }
    if args.pipeline {
        return run_pipeline(&args);
    }
    if args.all {
        return run_all(&args);
    }
    let cfg = Config::load(args.config.as_deref())?;
    let (scene, params) = cfg.model.build()?;
    let scene = Arc::new(scene);
    let start = grasped_state(&scene, &params, &cfg.model.physics)?;
    if !args.json {
        println!(
            "{:<44} {:>6} {:>14} {:>16} {:>10} {:>11} {:>12}",
            "backend", "envs", "env-steps/s", "physics-steps/s", "contacts", "record B/env", "measured B/env"
        );
    }
    let mut results: Vec<Measurement> = Vec::new();
    for &kind in &args.backend {
        let sizes = args.envs.clone().unwrap_or_else(|| match kind {
            BackendKind::Cpu => vec![1, 64, 1024, 4096],
            _ => vec![1, 64, 1024, 4096, 16384, 65536],
        });
        for envs in sizes {
            anyhow::ensure!(envs > 0, "--envs must be at least 1");
            let sizes =
                PhysicsSizes { steps: args.steps, repeats: args.repeats, episode_steps: args.episode_steps, seed: args.seed };
            let Some(m) = measure_physics(kind, args.adapter, envs, &sizes, &cfg, &scene, &params, &start)? else { break };
            if args.json {
                println!("{}", json(&m, &args, &cfg));
            } else {
                println!(
                    "{:<44} {:>6} {:>14.0} {:>16.0} {:>10.2} {:>11} {:>12}",
                    m.adapter.chars().take(44).collect::<String>(),
                    envs,
                    m.env_steps_per_s,
                    m.env_steps_per_s * cfg.model.physics.substeps as f64,
                    m.mean_active_contacts,
                    m.record_bytes_per_env,
                    m.measured_bytes_per_env.map_or("-".to_string(), |b| format!("{b:.0}"))
                );
            }
            anyhow::ensure!(m.guard_resets == 0, "{} solver failures during the benchmark on {}", m.guard_resets, m.adapter);
            results.push(m);
        }
    }
    let out = crate::io::run_folder("bench", args.out.clone())?;
    write_run(&out, &results, &args, &cfg)?;
    if !args.json {
        println!("run folder: {}", out.display());
    }
    Ok(())
}

/// Control steps and repeats of one physics measurement.
pub struct PhysicsSizes {
    pub steps: usize,
    pub repeats: usize,
    pub episode_steps: usize,
    pub seed: u64,
}

/// Env-steps/s of one engine at `envs` environments (the median of `repeats` timed repeats after an
/// untimed one), its memory and contacts; `None` where the device's buffers cannot hold that many.
#[allow(clippy::too_many_arguments)]
pub fn measure_physics(
    kind: BackendKind,
    adapter: AdapterKind,
    envs: usize,
    sizes: &PhysicsSizes,
    cfg: &Config,
    scene: &Arc<crate::physics::Scene<f32>>,
    params: &Params<f32>,
    start: &State<f32>,
) -> anyhow::Result<Option<Measurement>> {
    let spec = EngineSpec::new(scene.clone(), params, start, envs, &cfg.model.physics);
    let rss_before = resident_bytes();
    let mut engine = match create(kind, adapter, spec) {
        Ok(e) => e,
        // Too many environments for this device's buffers: the sweep ends here for it.
        Err(e)
            if e.downcast_ref::<crate::backend::gpu::GpuError>()
                .is_some_and(|g| matches!(g, crate::backend::gpu::GpuError::BufferLimit { .. })) =>
        {
            eprintln!("{kind:?} at {envs} environments: {e}");
            return Ok(None);
        }
        Err(e) => return Err(e),
    };
    let dt = cfg.model.physics.control_dt as f32;
    let mut targets = vec![0.0f32; MAX_DOFS * envs];
    let reset_targets = |t: &mut [f32]| {
        for d in 0..MAX_DOFS {
            t[d * envs..(d + 1) * envs].fill(start.q_target[d]);
        }
    };
    reset_targets(&mut targets);
    let mut rates = Vec::new();
    let (mut step_count, mut in_episode) = (0u32, 0usize);
    // One untimed repeat warms caches, the thread pool and the shader pipeline.
    for repeat in 0..=sizes.repeats {
        let t0 = Instant::now();
        for _ in 0..sizes.steps {
            if sizes.episode_steps > 0 && in_episode == sizes.episode_steps {
                engine.reset(&vec![true; envs])?;
                reset_targets(&mut targets);
                in_episode = 0;
            }
            // Random actions drawn per environment in parallel, then laid out [dof][env].
            let actions: Vec<[f32; ACTION_DIM]> = (0..envs)
                .into_par_iter()
                .map(|e| {
                    let mut d = Draws::new(sizes.seed, e as u32, step_count, Stream::Action);
                    let mut a = [0.0f32; ACTION_DIM];
                    for v in a.iter_mut().take(7) {
                        *v = 2.0 * d.uniform() - 1.0;
                    }
                    a[7] = -1.0;
                    a
                })
                .collect();
            for (e, a) in actions.iter().enumerate() {
                apply_action(scene, a, dt, &mut targets, envs, e);
            }
            engine.set_targets(&targets)?;
            engine.step()?;
            step_count += 1;
            in_episode += 1;
        }
        engine.finish()?;
        if repeat > 0 {
            rates.push((envs * sizes.steps) as f64 / t0.elapsed().as_secs_f64());
        }
    }
    let measured = match engine.as_gpu().and_then(|g| g.ctx.allocated_bytes()) {
        Some(b) => Some(b as f64 / envs as f64),
        None if engine.as_gpu().is_none() => {
            resident_bytes().zip(rss_before).map(|(after, before)| after.saturating_sub(before) as f64 / envs as f64)
        }
        None => None,
    };
    let forces = engine.read_words(std::mem::offset_of!(State<f32>, contact_force) / 4, crate::physics::scene::MAX_CONTACTS)?;
    let contacts = forces.iter().filter(|f| **f > 0.0).count() as f64 / envs as f64;
    let guard_resets: u32 = engine.guard_resets()?.iter().sum();
    let mut sorted = rates.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let m = Measurement {
        backend: format!("{kind:?}").to_lowercase(),
        adapter: engine.describe(),
        envs,
        env_steps_per_s: sorted[sorted.len() / 2],
        all: rates,
        record_bytes_per_env: record_bytes_per_env(),
        measured_bytes_per_env: measured,
        mean_active_contacts: contacts,
        guard_resets,
    };
    Ok(Some(m))
}

fn json(m: &Measurement, args: &Args, cfg: &Config) -> serde_json::Value {
    serde_json::json!({
        "backend": m.backend,
        "adapter": m.adapter,
        "envs": m.envs,
        "steps": args.steps,
        "repeats": args.repeats,
        "env_steps_per_s": m.env_steps_per_s,
        "env_steps_per_s_all": m.all,
        "physics_steps_per_s": m.env_steps_per_s * cfg.model.physics.substeps as f64,
        "control_dt": cfg.model.physics.control_dt,
        "physics_dt": cfg.model.physics.physics_dt(),
        "substeps": cfg.model.physics.substeps,
        "threads": rayon::current_num_threads(),
        "episode_steps": args.episode_steps,
        "record_bytes_per_env": m.record_bytes_per_env,
        "measured_bytes_per_env": m.measured_bytes_per_env,
        "mean_active_contacts": m.mean_active_contacts,
        "guard_resets": m.guard_resets,
    })
}

fn write_run(out: &std::path::Path, results: &[Measurement], args: &Args, cfg: &Config) -> anyhow::Result<()> {
    let mut csv =
        String::from("backend,adapter,envs,env_steps_per_s,record_bytes_per_env,measured_bytes_per_env,mean_active_contacts\n");
    for m in results {
        csv += &format!(
            "{},\"{}\",{},{},{},{},{}\n",
            m.backend,
            m.adapter.replace('"', "'"),
            m.envs,
            m.env_steps_per_s,
            m.record_bytes_per_env,
            m.measured_bytes_per_env.map_or(String::new(), |b| format!("{b:.0}")),
            m.mean_active_contacts
        );
    }
    crate::io::write_atomic(&out.join("bench.csv"), csv.as_bytes())?;
    let all: Vec<serde_json::Value> = results.iter().map(|m| json(m, args, cfg)).collect();
    crate::io::write_atomic(&out.join("bench.json"), serde_json::to_string_pretty(&all)?.as_bytes())?;
    let mut plot = LinePlot::new("SimTwin: Baxter + cabinet, contacts active", "environments", "env-steps/s");
    plot.x_scale = Scale::Log10;
    plot.y_scale = Scale::Log10;
    let mut adapters: Vec<&str> = results.iter().map(|m| m.adapter.as_str()).collect();
    adapters.dedup();
    for (i, a) in adapters.iter().enumerate() {
        let points = results.iter().filter(|m| m.adapter == *a).map(|m| (m.envs as f64, m.env_steps_per_s)).collect();
        plot.series.push(Series { label: a.chars().take(40).collect(), points, color: palette(i), markers: true });
    }
    plot.save_png(&out.join("throughput.png"))?;
    Ok(())
}

/// `--pipeline`: the training loop itself (`rl::train`), so that the figures are the loop's, transfers
/// included. One row per backend and environment count, each measured in a child process of its own
/// (unless there is only one), so that its peak resident set is its own.
fn run_pipeline(args: &Args) -> anyhow::Result<()> {
    let out = crate::io::run_folder("bench", args.out.clone())?;
    let sizes = args.envs.clone().unwrap_or_else(|| vec![1024]);
    let pairs: Vec<(BackendKind, usize)> = args.backend.iter().flat_map(|&k| sizes.iter().map(move |&n| (k, n))).collect();
    anyhow::ensure!(pairs.iter().all(|(_, n)| *n > 0), "--envs must be at least 1");
    let name = |kind: BackendKind, envs: usize| format!("pipeline-{}-{envs}", format!("{kind:?}").to_lowercase());
    let mut rows = Vec::new();
    if !args.json {
        println!(
            "{:<40} {:>6} {:>11} {:>9} {:>10} {:>11} {:>9} {:>9} {:>9} {:>9}",
            "backend, learner",
            "envs",
            "env-steps/s",
            "updates/s",
            "up B/step",
            "down B/step",
            "maps/vstep",
            "subm/vstep",
            "peak RSS",
            "device"
        );
    }
    for &(kind, envs) in &pairs {
        let row = if pairs.len() == 1 {
            pipeline_row(args, kind, envs, args.steps, None, &out.join(name(kind, envs)))?
        } else {
            let mut child = std::process::Command::new(std::env::current_exe()?);
            child.args(["bench", "--pipeline", "--json", "--backend"]).arg(format!("{kind:?}").to_lowercase());
            child.arg("--adapter").arg(format!("{:?}", args.adapter).to_lowercase());
            child.arg("--envs").arg(envs.to_string()).arg("--steps").arg(args.steps.to_string());
            child.arg("--seed").arg(args.seed.to_string()).arg("--out").arg(out.join(name(kind, envs)));
            if let Some(c) = &args.config {
                child.arg("--config").arg(c);
            }
            if args.host_loop {
                child.arg("--host-loop");
            }
            let output = child.output()?;
            anyhow::ensure!(
                output.status.success(),
                "bench --pipeline with {envs} environments on {kind:?} failed: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            String::from_utf8_lossy(&output.stdout)
                .lines()
                .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .ok_or_else(|| anyhow::anyhow!("bench --pipeline with {envs} environments printed no result"))?
        };
        if args.json {
            println!("{row}");
        } else {
            let per = |k: &str, scale: f64, digits: usize| {
                row["per_env_step"][k].as_f64().map_or("-".to_string(), |v| format!("{:.*}", digits, v * scale))
            };
            let mib = |k: &str| row[k].as_f64().map_or("-".to_string(), |v| format!("{:.0} MiB", v / 1048576.0));
            let n = envs as f64;
            println!(
                "{:<40} {:>6} {:>11.0} {:>9.1} {:>10} {:>11} {:>9} {:>9} {:>9} {:>9}",
                format!("{}, {}", row["backend"].as_str().unwrap_or(""), row["learner"].as_str().unwrap_or(""))
                    .chars()
                    .take(40)
                    .collect::<String>(),
                envs,
                row["env_steps_per_s"].as_f64().unwrap_or(0.0),
                row["updates_per_s"].as_f64().unwrap_or(0.0),
                per("uploaded_bytes", 1.0, 1),
                per("read_back_bytes", 1.0, 1),
                per("read_backs", n, 2),
                per("submissions", n, 2),
                mib("peak_rss_bytes"),
                mib("device_allocated_bytes"),
            );
        }
        rows.push(row);
    }
    crate::io::write_atomic(&out.join("pipeline.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    let mut plot = LinePlot::new("SimTwin: the training loop (large regime)", "environments", "env-steps/s");
    plot.x_scale = Scale::Log10;
    plot.y_scale = Scale::Log10;
    for (i, kind) in args.backend.iter().enumerate() {
        let label = format!("{kind:?}").to_lowercase();
        let points = rows
            .iter()
            .zip(&pairs)
            .filter(|(_, (k, _))| k == kind)
            .map(|(r, (_, n))| (*n as f64, r["env_steps_per_s"].as_f64().unwrap_or(f64::NAN)))
            .collect();
        plot.series.push(Series { label, points, color: palette(i), markers: true });
    }
    plot.save_png(&out.join("pipeline.png"))?;
    if !args.json {
        println!("run folder: {}", out.display());
    }
    Ok(())
}

/// One training run of `steps` control steps at `envs` environments, the `large` regime's settings
/// otherwise (`learn`: its batch size and update-to-data ratio replaced), no demonstration and no
/// evaluation.
fn pipeline_row(
    args: &Args,
    kind: BackendKind,
    envs: usize,
    steps: usize,
    learn: Option<(usize, f64)>,
    out: &std::path::Path,
) -> anyhow::Result<serde_json::Value> {
    let mut cfg = Config::load(args.config.as_deref())?;
    let regime = &mut cfg.sac.large;
    if let Some((batch, ratio)) = learn {
        (regime.batch_size, regime.updates_per_env_step) = (batch, ratio);
    }
    regime.envs = envs;
    regime.total_env_steps = envs * steps;
    regime.random_steps = 0;
    regime.checkpoint_updates = usize::MAX;
    // Room for the whole run and no more: the replay is allocated whole, and saved at the end.
    regime.replay_capacity = regime.total_env_steps.max(regime.batch_size);
    cfg.sac.demo.episodes = 0;
    cfg.sac.eval.every_env_steps = 0;
    let setup = crate::rl::train::TrainSetup {
        cfg: cfg.training(),
        config_file: cfg.to_toml()?,
        regime: "large".into(),
        seed: args.seed,
        no_demo: true,
        backend: kind,
        adapter: args.adapter,
        out: out.to_path_buf(),
        progress_bar: false,
        host_loop: args.host_loop,
    };
    let o = crate::rl::train::train(&setup, false, &std::sync::atomic::AtomicBool::new(false))?;
    let p = &o.progress;
    let wall = p.wall_time_s.max(1e-9);
    let per = p.gpu_traffic.map(|t| t.per(p.env_steps));
    Ok(serde_json::json!({
        "backend": o.device, "learner": o.learner, "envs": envs, "env_steps": p.env_steps,
        "updates": p.updates, "wall_time_s": p.wall_time_s,
        "env_steps_per_s": p.env_steps as f64 / wall, "updates_per_s": p.updates as f64 / wall,
        "sim_share": p.sim_time_s / wall, "learn_share": p.learn_time_s / wall,
        "gpu_traffic": p.gpu_traffic,
        "per_env_step": per.map(|v| serde_json::json!({"uploaded_bytes": v[0], "uploads": v[1], "read_back_bytes": v[2], "read_backs": v[3], "submissions": v[4]})),
        "peak_rss_bytes": peak_resident_bytes(),
        "device_allocated_bytes": o.device_allocated_bytes,
        "device_resident_loop": o.resident,
    }))
}

/// The sizes of `bench --all`: the full check for a hardware GPU, or the small one for lavapipe in CI.
struct CheckSizes {
    physics_envs: Vec<usize>,
    cpu_envs: Vec<usize>,
    physics: PhysicsSizes,
    loop_envs: usize,
    loop_steps: usize,
    /// The loop's batch and update-to-data ratio where the large regime's would not update at all.
    loop_learn: Option<(usize, f64)>,
    learner_batches: Vec<usize>,
    learner_steps: usize,
    learner_repeats: usize,
    parity_envs: usize,
    parity_steps: usize,
}

impl CheckSizes {
    fn new(small: bool, seed: u64) -> CheckSizes {
        match small {
            false => CheckSizes {
                physics_envs: vec![1024, 4096, 16384, 65536],
                cpu_envs: vec![1024, 4096],
                physics: PhysicsSizes { steps: 100, repeats: 3, episode_steps: 100, seed },
                loop_envs: 4096,
                loop_steps: 150,
                loop_learn: None,
                learner_batches: vec![256, 4096],
                learner_steps: 50,
                learner_repeats: 3,
                parity_envs: 1024,
                parity_steps: 300,
            },
            true => CheckSizes {
                physics_envs: vec![64, 256],
                cpu_envs: vec![64],
                physics: PhysicsSizes { steps: 10, repeats: 1, episode_steps: 100, seed },
                loop_envs: 64,
                loop_steps: 20,
                loop_learn: Some((256, 0.02)),
                learner_batches: vec![256],
                learner_steps: 3,
                learner_repeats: 1,
                parity_envs: 16,
                parity_steps: 100,
            },
        }
    }
}

/// The GPU engine against the CPU reference on this adapter, the protocol and bounds of
/// `tests/gpu_parity.rs`: from the grasp, the same slow pull with a per-environment wiggle on both for
/// `steps` control steps, the worst differences of joints, drawer and contact force every 50 steps.
fn parity(
    cfg: &Config,
    adapter: AdapterKind,
    envs: usize,
    steps: usize,
    scene: &Arc<crate::physics::Scene<f32>>,
    params: &Params<f32>,
    start: &State<f32>,
) -> anyhow::Result<serde_json::Value> {
    let spec = |n| EngineSpec::new(scene.clone(), params, start, n, &cfg.model.physics);
    let mut cpu = create(BackendKind::Cpu, AdapterKind::Hardware, spec(envs))?;
    let mut gpu = create(BackendKind::Gpu, adapter, spec(envs))?;
    let (mut worst_q, mut worst_drawer, mut worst_force, mut peak_force) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for k in 0..steps {
        let mut targets = vec![0.0f32; MAX_DOFS * envs];
        for e in 0..envs {
            for d in 0..MAX_DOFS {
                targets[d * envs + e] = start.q_target[d];
            }
            for (i, &d) in scene.arm_dofs.iter().enumerate() {
                let wiggle = 0.05 * (k as f32 * 0.05 + e as f32 * 0.3 + i as f32).sin();
                targets[d * envs + e] += wiggle - if i == 1 { 0.0005 * k as f32 } else { 0.0 };
            }
        }
        cpu.set_targets(&targets)?;
        gpu.set_targets(&targets)?;
        cpu.step()?;
        gpu.step()?;
        if k % 50 == 49 || k + 1 == steps {
            let (a, b) = (cpu.read_state()?, gpu.read_state()?);
            for e in 0..envs {
                let (a, b) = (a.get(e), b.get(e));
                for d in 0..scene.n_dofs() {
                    worst_q = worst_q.max((a.q[d] - b.q[d]).abs());
                }
                worst_drawer = worst_drawer.max((a.q[scene.drawer_dof] - b.q[scene.drawer_dof]).abs());
                for i in 0..3 {
                    worst_force = worst_force.max((a.contact_wrench[i] - b.contact_wrench[i]).abs());
                    peak_force = peak_force.max(a.contact_wrench[i].abs());
                }
            }
        }
    }
    let failures: u32 = gpu.guard_resets()?.iter().chain(cpu.guard_resets()?.iter()).sum();
    // The bounds of tests/gpu_parity.rs, where they are explained.
    let (joint_bound, drawer_bound, force_share_bound) = (1e-3f32, 1e-4f32, 0.03f32);
    let force_share = worst_force / peak_force.max(1e-9);
    Ok(serde_json::json!({
        "envs": envs, "control_steps": steps, "device": gpu.describe(),
        "worst_joint_rad": worst_q, "worst_drawer_m": worst_drawer,
        "worst_contact_force_n": worst_force, "peak_contact_force_n": peak_force,
        "worst_contact_force_share": force_share,
        "bounds": {"joint_rad": joint_bound, "drawer_m": drawer_bound, "contact_force_share": force_share_bound},
        "solver_failures": failures,
        "within_bounds": failures == 0 && worst_q < joint_bound && worst_drawer < drawer_bound && force_share < force_share_bound,
    }))
}

/// `--all`: the device check (see [`Args::all`]), each part timed; device.json and device.png in the
/// run folder.
fn run_all(args: &Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let cfg = Config::load(args.config.as_deref())?;
    let sizes = CheckSizes::new(args.small, args.seed);
    let out = crate::io::run_folder("device", args.out.clone())?;
    let (scene, params) = cfg.model.build()?;
    let scene = Arc::new(scene);
    let start = grasped_state(&scene, &params, &cfg.model.physics)?;
    let mut seconds = serde_json::Map::new();
    let mut part = |name: &str, t: Instant| {
        let s = t.elapsed().as_secs_f64();
        println!("{name}: {s:.1} s");
        seconds.insert(name.to_string(), s.into());
    };

    let t = Instant::now();
    let mut physics = Vec::new();
    let runs = [(BackendKind::Gpu, &sizes.physics_envs), (BackendKind::Cpu, &sizes.cpu_envs)];
    for (kind, counts) in runs {
        for &envs in counts {
            let Some(m) = measure_physics(kind, args.adapter, envs, &sizes.physics, &cfg, &scene, &params, &start)? else {
                break;
            };
            println!("physics, {}: {envs} environments, {:.0} env-steps/s", m.adapter, m.env_steps_per_s);
            anyhow::ensure!(m.guard_resets == 0, "{} solver failures in the physics check on {}", m.guard_resets, m.adapter);
            physics.push(m);
        }
    }
    part("physics", t);

    let t = Instant::now();
    let training_loop =
        pipeline_row(args, BackendKind::Gpu, sizes.loop_envs, sizes.loop_steps, sizes.loop_learn, &out.join("training-loop"))?;
    println!(
        "training loop, {} with {}: {} environments, {:.0} env-steps/s, {:.1} updates/s{}",
        training_loop["backend"].as_str().unwrap_or(""),
        training_loop["learner"].as_str().unwrap_or(""),
        sizes.loop_envs,
        training_loop["env_steps_per_s"].as_f64().unwrap_or(f64::NAN),
        training_loop["updates_per_s"].as_f64().unwrap_or(f64::NAN),
        if training_loop["device_resident_loop"].is_null() { " (host-mediated)" } else { " (device-resident)" }
    );
    part("training_loop", t);

    let t = Instant::now();
    let learner = learner_rows(
        &cfg,
        BackendKind::Gpu,
        args.adapter,
        &sizes.learner_batches,
        sizes.learner_steps,
        sizes.learner_repeats,
        args.seed,
    )?;
    for row in &learner {
        println!(
            "learner, {}: batch {}, {:.1} updates/s",
            row["learner"].as_str().unwrap_or(""),
            row["batch"],
            row["updates_per_s"].as_f64().unwrap_or(f64::NAN)
        );
    }
    part("learner", t);

    let t = Instant::now();
    let parity = parity(&cfg, args.adapter, sizes.parity_envs, sizes.parity_steps, &scene, &params, &start)?;
    println!(
        "parity with the CPU reference: {} environments, {} control steps, worst joint {:.2e} rad, drawer {:.2e} m, contact force {:.2}% of its peak: {}",
        sizes.parity_envs,
        sizes.parity_steps,
        parity["worst_joint_rad"].as_f64().unwrap_or(f64::NAN),
        parity["worst_drawer_m"].as_f64().unwrap_or(f64::NAN),
        100.0 * parity["worst_contact_force_share"].as_f64().unwrap_or(f64::NAN),
        if parity["within_bounds"].as_bool() == Some(true) { "within the parity test's bounds" } else { "OUTSIDE the parity test's bounds" }
    );
    part("parity", t);

    let gpu = physics.iter().find(|m| m.backend == "gpu").map_or_else(|| "no GPU".to_string(), |m| m.adapter.clone());
    let report = serde_json::json!({
        "check": "simtwin bench --all",
        "small": args.small,
        "device": gpu,
        "cpu_threads": rayon::current_num_threads(),
        "physics": physics.iter().map(|m| json(m, &Args { steps: sizes.physics.steps, repeats: sizes.physics.repeats, episode_steps: sizes.physics.episode_steps, ..args.clone() }, &cfg)).collect::<Vec<_>>(),
        "training_loop": training_loop,
        "learner": learner,
        "parity": parity,
        "seconds": seconds,
        "wall_time_s": t0.elapsed().as_secs_f64(),
    });
    crate::io::write_atomic(&out.join("device.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;

    // One picture: env-steps/s against environments for the physics on each engine and for the
    // training loop; the learner's rate and the parity in the title.
    let learner_rate = learner.first().map_or(String::new(), |r| {
        format!(", learner {:.0} updates/s at batch {}", r["updates_per_s"].as_f64().unwrap_or(f64::NAN), r["batch"])
    });
    let verdict = if report["parity"]["within_bounds"].as_bool() == Some(true) { "parity ok" } else { "PARITY FAILED" };
    let mut plot = LinePlot::new(format!("device check: {verdict}{learner_rate}"), "environments", "env-steps/s");
    plot.x_scale = Scale::Log10;
    plot.y_scale = Scale::Log10;
    for (i, backend) in ["gpu", "cpu"].iter().enumerate() {
        let points: Vec<(f64, f64)> =
            physics.iter().filter(|m| m.backend == *backend).map(|m| (m.envs as f64, m.env_steps_per_s)).collect();
        if let Some(m) = physics.iter().find(|m| m.backend == *backend) {
            let label = format!("physics only, {}", m.adapter).chars().take(52).collect();
            plot.series.push(Series { label, points, color: palette(i), markers: true });
        }
    }
    let loop_rate = report["training_loop"]["env_steps_per_s"].as_f64().unwrap_or(f64::NAN);
    plot.series.push(Series {
        label: format!("training loop ({:.1} updates/s)", report["training_loop"]["updates_per_s"].as_f64().unwrap_or(f64::NAN)),
        points: vec![(sizes.loop_envs as f64, loop_rate)],
        color: palette(2),
        markers: true,
    });
    plot.save_png(&out.join("device.png"))?;
    println!("{:.0} s in all; run folder: {} (device.json, device.png)", t0.elapsed().as_secs_f64(), out.display());
    Ok(())
}
