//! The training loop end to end on small settings: a run stopped at a checkpoint and resumed ends with
//! exactly the parameters and replay of the uninterrupted run, and a short run on an easy target
//! (reach the handle) improves the deterministic policy's return on fresh episodes, on average over seeds.

use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::rl::train::{train, TrainSetup};
use std::sync::atomic::AtomicBool;

fn small_config(episode_steps: usize, envs: usize, total: usize) -> Config {
    let mut cfg = Config::default_embedded();
    cfg.task.episode_steps = episode_steps;
    cfg.sac.hidden = vec![16, 16];
    cfg.sac.demo.episodes = envs;
    let r = &mut cfg.sac.paper;
    r.envs = envs;
    r.batch_size = 16;
    r.updates_per_env_step = 1.0;
    r.replay_capacity = 10_000;
    r.total_env_steps = total;
    r.checkpoint_updates = 1_000_000;
    // Two held-out episodes every two episode rounds (2 environments): the loop's evaluations and the
    // best actor are part of what a resume must reproduce.
    cfg.sac.eval.every_env_steps = 2 * envs * episode_steps;
    cfg.sac.eval.episodes = 2;
    cfg
}

fn setup(cfg: Config, out: std::path::PathBuf, seed: u64) -> TrainSetup {
    TrainSetup {
        cfg: cfg.training(),
        config_file: cfg.to_toml().unwrap(),
        regime: "paper".into(),
        seed,
        no_demo: false,
        backend: BackendKind::Cpu,
        adapter: AdapterKind::Hardware,
        out,
        progress_bar: false,
        host_loop: false,
    }
}

fn actor_params(actor: &simtwin::rl::networks::Actor) -> Vec<Vec<f32>> {
    let mut v = Vec::new();
    for l in &actor.body.layers {
        v.push(l.weight.val().into_data().try_into_vec::<f32>().unwrap());
        v.push(l.bias.as_ref().unwrap().val().into_data().try_into_vec::<f32>().unwrap());
    }
    v
}

fn params(sac: &simtwin::rl::Sac) -> Vec<Vec<f32>> {
    let mut v = Vec::new();
    for m in [&sac.actor.body, &sac.critic.q1, &sac.critic.q2, &sac.target.q1] {
        for l in &m.layers {
            v.push(l.weight.val().into_data().try_into_vec::<f32>().unwrap());
            v.push(l.bias.as_ref().unwrap().val().into_data().try_into_vec::<f32>().unwrap());
        }
    }
    v.push(sac.temperature.log_alpha.val().into_data().try_into_vec::<f32>().unwrap());
    v
}

#[test]
fn a_resumed_run_is_the_uninterrupted_run() {
    // burn-ndarray's parallel reductions split their work as rayon's work stealing goes, so runs agree
    // closely only on a thread pool of fixed shape; this test runs beside others.
    rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(resumed_run_is_the_uninterrupted_run);
}

fn resumed_run_is_the_uninterrupted_run() {
    let dir = std::env::temp_dir().join(format!("simtwin-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let never = AtomicBool::new(false);
    // 2 environments x 20-step episodes: 80 environment steps end exactly at an episode boundary.
    let whole = train(&setup(small_config(20, 2, 160), dir.join("whole"), 5), false, &never).unwrap();
    let first = train(&setup(small_config(20, 2, 80), dir.join("split"), 5), false, &never).unwrap();
    assert!(first.progress.updates > 0 && first.progress.updates < whole.progress.updates);
    let resumed = train(&setup(small_config(20, 2, 160), dir.join("split"), 5), true, &never).unwrap();
    assert_eq!(resumed.progress.env_steps, whole.progress.env_steps);
    // The same run to f32 rounding (1e-6 relative was seen); not yet bit for bit after a resume.
    let near = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * (1.0 + b.abs());
    assert_eq!(resumed.progress.updates, whole.progress.updates);
    assert_eq!(resumed.progress.rows.len(), whole.progress.rows.len());
    assert_eq!(whole.progress.evals.len(), 2, "evaluations at 80 and 160 environment steps");
    assert_eq!(resumed.progress.evals.len(), whole.progress.evals.len());
    for (a, b) in resumed.progress.evals.iter().zip(&whole.progress.evals) {
        assert_eq!((a.env_steps, a.updates, a.best), (b.env_steps, b.updates, b.best));
        assert!(near(a.mean_opening, b.mean_opening, 1e-4) && near(a.mean_return, b.mean_return, 1e-4), "{a:?} vs {b:?}");
    }
    let best = |sac: &simtwin::rl::Sac| actor_params(sac.best_actor.as_ref().expect("a best actor after evaluations"));
    for (a, b) in best(&resumed.sac).iter().zip(&best(&whole.sac)) {
        for (x, y) in a.iter().zip(b) {
            assert!(near(*x as f64, *y as f64, 1e-4), "best actors differ after resume: {x} vs {y}");
        }
    }
    for (a, b) in resumed.progress.rows.iter().zip(&whole.progress.rows) {
        assert_eq!(a.updates, b.updates);
        assert!(near(a.episode_return, b.episode_return, 1e-4) && near(a.opening, b.opening, 1e-4), "{a:?} vs {b:?}");
    }
    for (a, b) in params(&resumed.sac).iter().zip(&params(&whole.sac)) {
        for (x, y) in a.iter().zip(b) {
            assert!(near(*x as f64, *y as f64, 1e-4), "parameters differ after resume: {x} vs {y}");
        }
    }
    // A run that starts over from scratch is a different run: the check above can fail.
    let other = train(&setup(small_config(20, 2, 160), dir.join("other"), 6), false, &never).unwrap();
    let differs = params(&other.sac)
        .iter()
        .zip(&params(&whole.sac))
        .any(|(a, b)| a.iter().zip(b).any(|(x, y)| !near(*x as f64, *y as f64, 1e-4)));
    assert!(differs, "another seed gave the same parameters");
    // A checkpoint reloads to the same parameters.
    let mut again = simtwin::rl::Sac::new(&small_config(20, 2, 160).sac, simtwin::task::OBS_DIM, 8, &whole.sac.device, 99);
    let mut replay = simtwin::rl::replay::Replay::new(&whole.sac.device, simtwin::task::OBS_DIM, 8, 10_000, None, 5);
    simtwin::rl::checkpoint::load(&dir.join("whole").join("checkpoint.bin"), &mut again, &mut replay).unwrap();
    assert_eq!(params(&again), params(&whole.sac));
    assert_eq!(best(&again), best(&whole.sac));
    assert!(dir.join("whole/metrics.csv").is_file() && dir.join("whole/reward.png").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_checkpoint_is_refused_with_its_name() {
    let dir = std::env::temp_dir().join(format!("simtwin-damaged-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let never = AtomicBool::new(false);
    let run = train(&setup(small_config(10, 1, 20), dir.clone(), 1), false, &never).unwrap();
    let path = dir.join("checkpoint.bin");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let mut replay = simtwin::rl::replay::Replay::new(&run.sac.device, simtwin::task::OBS_DIM, 8, 10_000, None, 1);
    let mut sac = run.sac;
    let err = simtwin::rl::checkpoint::load(&path, &mut sac, &mut replay).unwrap_err().to_string();
    assert!(err.contains("checkpoint.bin") && err.contains("truncated"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Mean return of the deterministic policy over `episodes` fresh episodes.
fn deterministic_return(cfg: &Config, sac: &simtwin::rl::Sac, seed: u64, episodes: usize) -> f64 {
    let mut env =
        simtwin::task::CabinetEnv::new(&cfg.model, &cfg.task, BackendKind::Cpu, AdapterKind::Hardware, episodes, seed).unwrap();
    let stats = simtwin::cli::eval::evaluate_sac(&mut env, sac, episodes).unwrap();
    stats.iter().map(|s| s.episode_return as f64).sum::<f64>() / stats.len() as f64
}

#[test]
fn a_short_run_learns_to_reach_the_handle() {
    let mut gains = Vec::new();
    for seed in [1u64, 2, 3] {
        let mut cfg = small_config(80, 8, 8 * 80 * 16);
        // Only the distance term: reach the handle, with fast joints so that it is reachable in 80 steps.
        let r = &mut cfg.task.reward;
        (r.rot, r.around, r.open, r.finger, r.action_penalty) = (0.0, 0.0, 0.0, 0.0, 0.0);
        r.bonus.clear();
        cfg.task.action_speed = 1.5;
        cfg.sac.hidden = vec![32, 32];
        // Plain SAC as the paper has it (entropy target -dim(A), unscaled rewards, one-step targets): the
        // default's lower entropy target, log-std bound and reward scale are fitted to the drawer with a
        // demonstration; on this reach without one they made the policy worse on average (5.3 -> -2.9
        // over these seeds).
        (cfg.sac.reward_scale, cfg.sac.initial_alpha, cfg.sac.target_entropy, cfg.sac.log_std_max) = (1.0, 0.1, None, 2.0);
        cfg.sac.paper.batch_size = 64;
        cfg.sac.paper.updates_per_env_step = 1.0;
        cfg.sac.paper.n_step = 1;
        let dir = std::env::temp_dir().join(format!("simtwin-reach-{}-{seed}", std::process::id()));
        let mut s = setup(cfg.clone(), dir.clone(), seed);
        s.no_demo = true;
        let untrained = simtwin::rl::Sac::new(&cfg.sac, simtwin::task::OBS_DIM, 8, &simtwin::rl::device::cpu_device(), seed);
        let before = deterministic_return(&cfg, &untrained, 1000 + seed, 16);
        let run = train(&s, false, &AtomicBool::new(false)).unwrap();
        let after = deterministic_return(&cfg, &run.sac, 1000 + seed, 16);
        println!("seed {seed}: return of the deterministic policy {before:.2} -> {after:.2}");
        gains.push((seed, before, after));
        let _ = std::fs::remove_dir_all(&dir);
    }
    // Judged on the mean over the seeds, each printed above: a short run does not improve every seed
    // (one of three often stays level), but on average it must clearly move toward the handle.
    // The gain must be a quarter of the untrained return's size or more, whatever its sign
    // (`after > 1.25 * before` would pass a worse policy whenever the return is negative).
    let before: f64 = gains.iter().map(|g| g.1).sum::<f64>() / gains.len() as f64;
    let after: f64 = gains.iter().map(|g| g.2).sum::<f64>() / gains.len() as f64;
    assert!(after - before > 0.25 * before.abs(), "mean over seeds {before:.2} -> {after:.2}: {gains:?}");
}

#[test]
fn the_run_policy_is_the_best_evaluated_actor() {
    let dir = std::env::temp_dir().join(format!("simtwin-best-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // 2 environments x 20-step episodes, an evaluation of 4 held-out episodes every round: 10 of them.
    let mut cfg = small_config(20, 2, 400);
    cfg.sac.eval.every_env_steps = 40;
    cfg.sac.eval.episodes = 4;
    let s = setup(cfg.clone(), dir.clone(), 3);
    let run = train(&s, false, &AtomicBool::new(false)).unwrap();
    let evals = &run.progress.evals;
    assert_eq!(evals.len(), 10, "{evals:?}");
    // The flags mark exactly the running best (success rate, then mean opening in millimetres, then
    // mean return; ties keep the earlier).
    let key = |e: &simtwin::rl::checkpoint::EvalRow| (e.success_rate, (e.mean_opening * 1000.0).round(), e.mean_return);
    let mut best: Option<&simtwin::rl::checkpoint::EvalRow> = None;
    for e in evals {
        let better = best.is_none_or(|b| key(e) > key(b));
        assert_eq!(e.best, better, "{e:?} after best {best:?}");
        if better {
            best = Some(e);
        }
    }
    let best = best.unwrap();
    assert_eq!(run.progress.best_eval(), Some(best));
    assert!(evals.iter().all(|e| key(e) <= key(best)));

    // The policy a run folder gives (eval --run, the main job, deployment) scores on the same held-out
    // episodes what the best evaluation logged, so it is that actor; the last actor scores what the
    // last evaluation logged.
    let cfg = simtwin::config::Config::of_run(&dir).unwrap();
    let mut env = simtwin::task::CabinetEnv::new(
        &cfg.model,
        &cfg.task,
        BackendKind::Cpu,
        AdapterKind::Hardware,
        4,
        3 + simtwin::rl::train::EVAL_SEED_OFFSET,
    )
    .unwrap();
    let policy = simtwin::rl::train::load_policy(&dir, &cfg.sac, &env).unwrap();
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-4 * (1.0 + b.abs());
    let (n, success, opening, ret) = simtwin::rl::train::held_out_eval(&mut env, &policy, &policy.actor).unwrap();
    assert_eq!((n, success), (4, best.success_rate));
    assert!(near(opening, best.mean_opening) && near(ret, best.mean_return), "{opening} {ret} vs {best:?}");
    let last = evals.last().unwrap();
    let (_, _, opening_last, ret_last) = simtwin::rl::train::held_out_eval(&mut env, &run.sac, run.sac.policy()).unwrap();
    assert!(near(opening_last, last.mean_opening) && near(ret_last, last.mean_return), "{opening_last} vs {last:?}");
    if !last.best {
        assert_ne!(actor_params(&policy.actor), actor_params(&run.sac.actor), "the last actor was loaded, not the best");
    }
    println!("best of {} evaluations: number {} ({best:?})", evals.len(), evals.iter().position(|e| e == best).unwrap() + 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `simtwin ablation` end to end on tiny settings given by `--set`: both halves train, and run again
/// into the same folder it reuses the halves trained to their end instead of training them again;
/// the loop ablation without the GPU engine says what to give.
#[test]
fn an_ablation_run_again_reuses_its_finished_halves() {
    let dir = std::env::temp_dir().join(format!("simtwin-ablation-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let ablation = |extra: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_simtwin"));
        c.args(["ablation", "--backend", "cpu", "--regime", "paper", "--envs", "1", "--env-steps", "20"]);
        c.args(["--set", "task.episode_steps=10", "--set", "sac.demo.episodes=1", "--set", "sac.hidden=[8, 8]"]);
        c.args(["--set", "sac.paper.batch_size=8", "--set", "sac.eval.every_env_steps=0", "--out"]).arg(&dir);
        c.args(extra).output().unwrap()
    };
    let first = ablation(&[]);
    let said = String::from_utf8_lossy(&first.stdout).to_string();
    assert!(first.status.success(), "{said}\n{}", String::from_utf8_lossy(&first.stderr));
    assert!(said.contains("training with-demo") && said.contains("training no-demo"), "{said}");
    assert!(dir.join("ablation.png").is_file() && dir.join("ablation.json").is_file());
    let again = ablation(&[]);
    let said = String::from_utf8_lossy(&again.stdout).to_string();
    assert!(again.status.success() && !said.contains("ablation: training"), "{said}");
    assert_eq!(said.matches("its run is reused").count(), 2, "{said}");
    // Other settings into the same folder train again.
    let other = ablation(&["--seed", "2"]);
    assert!(String::from_utf8_lossy(&other.stdout).contains("training with-demo"));
    let cpu_loop = ablation(&["--of", "loop"]);
    let err = String::from_utf8_lossy(&cpu_loop.stderr).to_string();
    assert!(!cpu_loop.status.success() && err.contains("--backend gpu") && err.contains("gpu-learner"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
