//! The device-resident training loop on lavapipe (`--features gpu-learner`: burn's wgpu learner on
//! the GPU engine's device). Between statistics steps nothing is read back to the host and nothing is
//! uploaded, as the GPU engine's own counters and the loop's reads of learner tensors count it; the
//! host-mediated loop on the same engine and learner reads back every step, so the count is live.
#![cfg(feature = "gpu-learner")]

mod common;

use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::rl::train::{train, TrainSetup};
use std::sync::atomic::AtomicBool;

const ENVS: usize = 32;
const EPISODE: usize = 20;

fn config(steps: usize) -> Config {
    let mut cfg = Config::default_embedded();
    cfg.task.episode_steps = EPISODE;
    cfg.sac.hidden = vec![32, 32];
    cfg.sac.demo.episodes = ENVS;
    // Held-out evaluations every two episode rounds: the device loop runs them at statistics steps.
    cfg.sac.eval.every_env_steps = 2 * ENVS * EPISODE;
    cfg.sac.eval.episodes = 4;
    cfg.sac.eval.stop_at_success = None;
    let r = &mut cfg.sac.large;
    r.envs = ENVS;
    r.batch_size = 64;
    r.updates_per_env_step = 0.05;
    r.replay_capacity = 20_000;
    r.total_env_steps = ENVS * steps;
    r.statistics_steps = 10;
    r.checkpoint_updates = 40;
    cfg
}

fn setup(cfg: Config, out: std::path::PathBuf, host_loop: bool) -> TrainSetup {
    TrainSetup {
        cfg: cfg.training(),
        config_file: cfg.to_toml().unwrap(),
        regime: "large".into(),
        seed: 3,
        no_demo: false,
        backend: BackendKind::Gpu,
        adapter: AdapterKind::Software,
        out,
        progress_bar: false,
        host_loop,
    }
}

#[test]
fn the_large_regime_trains_with_nothing_read_back_between_statistics_steps() {
    if common::software().is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("simtwin-resident-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let never = AtomicBool::new(false);
    let steps = 3 * EPISODE;
    let run = train(&setup(config(steps), dir.join("device"), false), false, &never).unwrap();
    assert!(run.learner.starts_with("wgpu"), "learner: {}", run.learner);
    let c = run.resident.expect("the device-resident loop ran");
    eprintln!("device-resident loop: {c:?}, {} updates", run.progress.updates);
    assert_eq!(c.control_steps, steps as u64);
    assert_eq!(c.statistics_steps, (steps / 10) as u64);
    assert_eq!((c.read_backs_between, c.uploads_between), (0, 0), "{c:?}");
    // The engine's one submission per control step is all that went to the device in between.
    assert_eq!(c.submissions_between, c.control_steps - c.statistics_steps);
    assert_eq!(c.learner_reads, c.statistics_steps);
    // It learned, and it logged every episode end: three per environment unless a solver failure
    // added one.
    assert_eq!(run.progress.updates, (ENVS as f64 * steps as f64 * 0.05) as u64);
    assert!(run.progress.rows.len() >= 3 * ENVS, "{} episode rows", run.progress.rows.len());
    assert!(run.progress.rows.iter().all(|r| r.env_steps % ENVS as u64 == 0 && r.episode_return.is_finite()));
    assert_eq!(run.progress.evals.len(), 2, "evaluations at 40 steps and at the end");
    assert!(dir.join("device/metrics.csv").is_file() && dir.join("device/checkpoint.bin").is_file());

    // Resumed from its checkpoint, it continues on the device.
    let resumed = train(&setup(config(4 * EPISODE), dir.join("device"), false), true, &never).unwrap();
    assert_eq!(resumed.progress.env_steps, (ENVS * 4 * EPISODE) as u64);
    assert_eq!(resumed.resident.unwrap().read_backs_between, 0);

    // The host-mediated loop on the same engine and learner reads back every control step.
    let host = train(&setup(config(steps), dir.join("host"), true), false, &never).unwrap();
    assert!(host.resident.is_none());
    let t = host.progress.gpu_traffic.expect("the GPU engine counts its traffic");
    assert!(t.read_backs >= steps as u64 && t.uploads >= steps as u64, "{t:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
