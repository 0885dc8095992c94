//! `bench --learner`: the learner's speed (SAC updates per second on a replay of random transitions,
//! matrix-product GFLOP/s), and the same measurement for the main job's estimate of its own time.

use super::{Args, Config};
use crate::backend::random::{Draws, Stream};
use crate::backend::{AdapterKind, BackendKind};
use std::time::Instant;

/// SAC updates on a replay of random transitions, networks as `[sac]` configures them: the learner's
/// speed, for `bench --learner` and the main job's estimate of its own time.
pub struct LearnerBench {
    sac: crate::rl::Sac,
    replay: crate::rl::replay::Replay,
    batch: usize,
    draw: u64,
}

impl LearnerBench {
    pub fn new(
        sac: &crate::rl::SacConfig,
        device: &burn::tensor::Device,
        action_dim: usize,
        batch: usize,
        seed: u64,
    ) -> LearnerBench {
        use crate::rl::replay::{Replay, Transition};
        let obs_dim = crate::task::OBS_DIM;
        let sac = crate::rl::Sac::new(sac, obs_dim, action_dim, device, seed);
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
pub(super) fn run_learner(args: &Args, batches: &[usize]) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    let mut rows = Vec::new();
    for &kind in &args.backend {
        rows.extend(learner_rows(&cfg, kind, args.adapter, batches, args.steps, args.repeats, args.seed)?);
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
        println!(
            "{:<40} {:>7} {:>12} {:>22} {:>9} {:>22}",
            "learner", "batch", "updates/s", "one thread (speedup)", "GFLOP/s", "of the product rate"
        );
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
        let f = |k: &str| row[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:<40} {:>7} {:>12.1} {:>22} {:>9.1} {:>22}",
            format!("{} ({threads} threads)", row["learner"].as_str().unwrap_or("")).chars().take(40).collect::<String>(),
            row["batch"],
            f("updates_per_s"),
            one,
            f("gflops"),
            format!("{:.0}% layer, {:.0}% 1024^3", 100.0 * f("share_of_layer_rate"), 100.0 * f("share_of_1024_rate"))
        );
    }
    let out = crate::io::run_folder("bench", args.out.clone())?;
    crate::io::write_atomic(&out.join("learner.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    if !args.json {
        println!("run folder: {}", out.display());
    }
    Ok(())
}

/// Updates per second of the learner beside `kind`'s engine at each batch size: the median of
/// `repeats` timed blocks of `steps` updates after an untimed block.
pub(super) fn learner_rows(
    cfg: &Config,
    kind: BackendKind,
    adapter: AdapterKind,
    batches: &[usize],
    steps: usize,
    repeats: usize,
    seed: u64,
) -> anyhow::Result<Vec<serde_json::Value>> {
    let env = crate::task::CabinetEnv::new(&cfg.model, &cfg.task, kind, adapter, 1, seed)?;
    let (device, name) = crate::rl::device::learner_device(&env)?;
    let mut rows = Vec::new();
    for &batch in batches {
        anyhow::ensure!(batch > 0, "--learner: batch sizes must be positive");
        let mut bench = LearnerBench::new(&cfg.sac, &device, env.action_dim(), batch, seed);
        bench.seconds_per_update(steps)?;
        let mut rates = Vec::new();
        for _ in 0..repeats {
            rates.push(1.0 / bench.seconds_per_update(steps)?);
        }
        let updates_per_s = median(&rates);
        let flops = bench.sac().update_flops(batch);
        // The machine's own rate for the update's largest product (a batch of rows through a hidden
        // layer) and for a large square one, on the same backend.
        let h = cfg.sac.hidden.iter().copied().max().unwrap_or(1);
        let layer = matmul_gflops(&device, batch, h, h)?;
        let square = matmul_gflops(&device, 1024, 1024, 1024)?;
        let gflops = flops * updates_per_s / 1e9;
        rows.push(serde_json::json!({
            "learner": name, "batch": batch, "updates_per_s": updates_per_s, "all": rates, "hidden": cfg.sac.hidden,
            "flops_per_update": flops, "gflops": gflops,
            "matmul_gflops_layer": layer, "matmul_gflops_1024": square,
            "share_of_layer_rate": gflops / layer, "share_of_1024_rate": gflops / square,
        }));
    }
    Ok(rows)
}

/// GFLOP/s of an `[m, k] x [k, n]` product on the learner's backend (outside autodiff): the median of
/// five timed blocks of as many products as take 20 ms (found by doubling, untimed).
fn matmul_gflops(device: &burn::tensor::Device, m: usize, k: usize, n: usize) -> anyhow::Result<f64> {
    use burn::tensor::{Distribution, Tensor};
    let a = Tensor::<2>::random([m, k], Distribution::Uniform(-1.0, 1.0), device).inner();
    let b = Tensor::<2>::random([k, n], Distribution::Uniform(-1.0, 1.0), device).inner();
    let block = |reps: usize| -> anyhow::Result<f64> {
        let t0 = Instant::now();
        let mut sum = Tensor::<2>::zeros([1, 1], &a.device());
        for _ in 0..reps {
            // One corner of each product kept, so that no product can be skipped.
            sum = sum + a.clone().matmul(b.clone()).slice([0..1, 0..1]);
        }
        let _: Vec<f32> = sum.into_data().try_into_vec().map_err(|e| anyhow::anyhow!("reading a product: {e:?}"))?;
        Ok(t0.elapsed().as_secs_f64())
    };
    let mut reps = 1;
    while block(reps)? < 0.02 && reps < 1 << 20 {
        reps *= 2;
    }
    let flops = 2.0 * (m * k * n) as f64 * reps as f64;
    let rates = (0..5).map(|_| block(reps).map(|t| flops / t / 1e9)).collect::<anyhow::Result<Vec<f64>>>()?;
    Ok(median(&rates))
}

fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    sorted[sorted.len() / 2]
}
