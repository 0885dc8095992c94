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

use crate::backend::layout::Soa;
use crate::backend::random::{Draws, Stream};
use crate::backend::{create, AdapterKind, BackendKind, EngineSpec};
use crate::cli::common::grasped_state;
use crate::cli::rollout::{apply_action, ACTION_DIM};
use crate::config::Config;
use crate::io::plot::{palette, LinePlot, Scale, Series};
use crate::physics::tree::MAX_DOFS;
use crate::physics::{Params, State};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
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
    let cfg = Config::load(args.config.as_deref())?;
    let (scene, params) = cfg.build()?;
    let scene = Arc::new(scene);
    let start = grasped_state(&scene, &params, &cfg.physics)?;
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
            let spec = EngineSpec::new(scene.clone(), &params, &start, envs, &cfg.physics);
            let rss_before = resident_bytes();
            let mut engine = match create(kind, args.adapter, spec) {
                Ok(e) => e,
                // Too many environments for this device's buffers: the sweep ends here for it.
                Err(e)
                    if e.downcast_ref::<crate::backend::gpu::GpuError>()
                        .is_some_and(|g| matches!(g, crate::backend::gpu::GpuError::BufferLimit { .. })) =>
                {
                    eprintln!("{kind:?} at {envs} environments: {e}");
                    break;
                }
                Err(e) => return Err(e),
            };
            let dt = cfg.physics.control_dt as f32;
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
            for repeat in 0..=args.repeats {
                let t0 = Instant::now();
                for _ in 0..args.steps {
                    if args.episode_steps > 0 && in_episode == args.episode_steps {
                        engine.reset(&vec![true; envs])?;
                        reset_targets(&mut targets);
                        in_episode = 0;
                    }
                    // Random actions drawn per environment in parallel, then laid out [dof][env].
                    let actions: Vec<[f32; ACTION_DIM]> = (0..envs)
                        .into_par_iter()
                        .map(|e| {
                            let mut d = Draws::new(args.seed, e as u32, step_count, Stream::Action);
                            let mut a = [0.0f32; ACTION_DIM];
                            for v in a.iter_mut().take(7) {
                                *v = 2.0 * d.uniform() - 1.0;
                            }
                            a[7] = -1.0;
                            a
                        })
                        .collect();
                    for (e, a) in actions.iter().enumerate() {
                        apply_action(&scene, a, dt, &mut targets, envs, e);
                    }
                    engine.set_targets(&targets)?;
                    engine.step()?;
                    step_count += 1;
                    in_episode += 1;
                }
                engine.finish()?;
                if repeat > 0 {
                    rates.push((envs * args.steps) as f64 / t0.elapsed().as_secs_f64());
                }
            }
            let measured = match engine.as_gpu().and_then(|g| g.ctx.allocated_bytes()) {
                Some(b) => Some(b as f64 / envs as f64),
                None if engine.as_gpu().is_none() => {
                    resident_bytes().zip(rss_before).map(|(after, before)| after.saturating_sub(before) as f64 / envs as f64)
                }
                None => None,
            };
            let forces =
                engine.read_words(std::mem::offset_of!(State<f32>, contact_force) / 4, crate::physics::scene::MAX_CONTACTS)?;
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
            if args.json {
                println!("{}", json(&m, &args, &cfg));
            } else {
                println!(
                    "{:<44} {:>6} {:>14.0} {:>16.0} {:>10.2} {:>11} {:>12}",
                    m.adapter.chars().take(44).collect::<String>(),
                    envs,
                    m.env_steps_per_s,
                    m.env_steps_per_s * cfg.physics.substeps as f64,
                    m.mean_active_contacts,
                    m.record_bytes_per_env,
                    m.measured_bytes_per_env.map_or("-".to_string(), |b| format!("{b:.0}"))
                );
            }
            anyhow::ensure!(guard_resets == 0, "{guard_resets} solver failures during the benchmark on {}", m.adapter);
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

fn json(m: &Measurement, args: &Args, cfg: &Config) -> serde_json::Value {
    serde_json::json!({
        "backend": m.backend,
        "adapter": m.adapter,
        "envs": m.envs,
        "steps": args.steps,
        "repeats": args.repeats,
        "env_steps_per_s": m.env_steps_per_s,
        "env_steps_per_s_all": m.all,
        "physics_steps_per_s": m.env_steps_per_s * cfg.physics.substeps as f64,
        "control_dt": cfg.physics.control_dt,
        "physics_dt": cfg.physics.physics_dt(),
        "substeps": cfg.physics.substeps,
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

/// SAC updates on a replay of random transitions, networks as `[sac]` configures them: the learner's
/// speed, for `bench --learner` and the main job's estimate of its own time.
pub struct LearnerBench {
    sac: crate::rl::Sac,
    replay: crate::rl::replay::Replay,
    batch: usize,
    draw: u64,
}

impl LearnerBench {
    pub fn new(cfg: &Config, device: &burn::tensor::Device, action_dim: usize, batch: usize, seed: u64) -> LearnerBench {
        use crate::rl::replay::{Replay, Transition};
        let obs_dim = crate::task::OBS_DIM;
        let sac = crate::rl::Sac::new(&cfg.sac, obs_dim, action_dim, device, seed);
        let rows = 4 * batch.max(1024);
        let mut replay = Replay::new(device, obs_dim, action_dim, rows, None, seed);
        let mut d = Draws::new(seed, 0, 0, Stream::Test);
        let mut u = |n: usize| (0..n).map(|_| 2.0 * d.uniform() - 1.0).collect::<Vec<f32>>();
        let fill: Vec<Transition> = (0..rows)
            .map(|_| Transition { obs: u(obs_dim), action: u(action_dim), ret: u(1)[0], next_obs: u(obs_dim), discount: 0.99 })
            .collect();
        replay.push(&fill);
        LearnerBench { sac, replay, batch, draw: 0 }
    }

    /// Wall seconds per update over `steps` updates (the first block also warms the device up).
    pub fn seconds_per_update(&mut self, steps: usize) -> anyhow::Result<f64> {
        let t0 = Instant::now();
        let mut last = None;
        for _ in 0..steps {
            let b = self.replay.sample(self.batch, self.draw);
            last = Some(self.sac.update(&b, self.draw));
            self.draw += 1;
        }
        // Reading a loss waits for the device to finish the block.
        if let Some(l) = last {
            l.to_host()?;
        }
        Ok(t0.elapsed().as_secs_f64() / steps.max(1) as f64)
    }

    /// The networks being trained, as a policy to act with.
    pub fn sac(&self) -> &crate::rl::Sac {
        &self.sac
    }
}

/// Set in the child process that measures the learner on one thread.
const ONE_THREAD_CHILD: &str = "SIMTWIN_BENCH_ONE_THREAD";

/// SAC updates per second (median of `repeats` timed blocks of `steps` updates, after one untimed
/// block) for each backend's learner device and batch size, networks as `[sac]` configures them.
fn run_learner(args: &Args, batches: &[usize]) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    let mut rows = Vec::new();
    for &kind in &args.backend {
        let env = crate::task::CabinetEnv::new(&cfg, kind, args.adapter, 1, args.seed)?;
        let (device, name) = crate::rl::device::learner_device(&env)?;
        for &batch in batches {
            anyhow::ensure!(batch > 0, "--learner: batch sizes must be positive");
            let mut bench = LearnerBench::new(&cfg, &device, env.action_dim(), batch, args.seed);
            bench.seconds_per_update(args.steps)?;
            let mut rates = Vec::new();
            for _ in 0..args.repeats {
                rates.push(1.0 / bench.seconds_per_update(args.steps)?);
            }
            let mut sorted = rates.clone();
            sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let median = sorted[sorted.len() / 2];
            rows.push(serde_json::json!({"learner": name, "batch": batch, "updates_per_s": median, "all": rates, "hidden": cfg.sac.hidden}));
        }
    }
    // The same measurement on one thread, in a child process (matrixmultiply sizes its pool once per
    // process), so that the table says what the threads bring on this machine, now.
    let threads = rayon::current_num_threads();
    if threads > 1 && std::env::var_os(ONE_THREAD_CHILD).is_none() {
        let mut child = std::process::Command::new(std::env::current_exe()?);
        child.env(ONE_THREAD_CHILD, "1").args(["bench", "--threads", "1", "--json", "--steps"]).arg(args.steps.to_string());
        child.arg("--repeats").arg(args.repeats.to_string()).arg("--seed").arg(args.seed.to_string());
        child.arg("--learner").arg(batches.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(","));
        child.arg("--backend").arg(args.backend.iter().map(|b| format!("{b:?}").to_lowercase()).collect::<Vec<_>>().join(","));
        child.arg("--adapter").arg(format!("{:?}", args.adapter).to_lowercase());
        if let Some(c) = &args.config {
            child.arg("--config").arg(c);
        }
        let dir = std::env::temp_dir().join(format!("simtwin-bench-one-thread-{}", std::process::id()));
        child.arg("--out").arg(&dir);
        let output = child.output()?;
        anyhow::ensure!(output.status.success(), "the one-thread baseline failed: {}", String::from_utf8_lossy(&output.stderr));
        let _ = std::fs::remove_dir_all(&dir);
        let one: Vec<serde_json::Value> =
            String::from_utf8_lossy(&output.stdout).lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
        for row in rows.iter_mut() {
            let base = one.iter().find(|o| o["learner"] == row["learner"] && o["batch"] == row["batch"]);
            if let Some(b) = base.and_then(|b| b["updates_per_s"].as_f64()) {
                row["threads"] = threads.into();
                row["one_thread_updates_per_s"] = b.into();
                row["speedup_over_one_thread"] = (row["updates_per_s"].as_f64().unwrap_or(0.0) / b).into();
            }
        }
    }
    if !args.json {
        println!("{:<40} {:>7} {:>12} {:>22}", "learner", "batch", "updates/s", "one thread (speedup)");
    }
    for row in &rows {
        if args.json {
            println!("{row}");
            continue;
        }
        let one = match (row["one_thread_updates_per_s"].as_f64(), row["speedup_over_one_thread"].as_f64()) {
            (Some(b), Some(x)) => format!("{b:.1} ({x:.2}x)"),
            _ => "-".into(),
        };
        println!(
            "{:<40} {:>7} {:>12.1} {:>22}",
            format!("{} ({threads} threads)", row["learner"].as_str().unwrap_or("")).chars().take(40).collect::<String>(),
            row["batch"],
            row["updates_per_s"].as_f64().unwrap_or(0.0),
            one
        );
    }
    let out = crate::io::run_folder("bench", args.out.clone())?;
    crate::io::write_atomic(&out.join("learner.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    if !args.json {
        println!("run folder: {}", out.display());
    }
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
            pipeline_row(args, kind, envs, &out.join(name(kind, envs)))?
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

/// One training run of `--steps` control steps at `envs` environments, the `large` regime's settings
/// otherwise, no demonstration and no evaluation.
fn pipeline_row(args: &Args, kind: BackendKind, envs: usize, out: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let mut cfg = Config::load(args.config.as_deref())?;
    let regime = &mut cfg.sac.large;
    regime.envs = envs;
    regime.total_env_steps = envs * args.steps;
    regime.random_steps = 0;
    regime.checkpoint_updates = usize::MAX;
    // Room for the whole run and no more: the replay is allocated whole, and saved at the end.
    regime.replay_capacity = regime.total_env_steps.max(regime.batch_size);
    cfg.sac.demo.episodes = 0;
    cfg.sac.eval.every_env_steps = 0;
    let setup = crate::rl::train::TrainSetup {
        cfg,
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
