//! The training loop: collect the demonstration into the permanent part of the replay, then step all
//! environments with the policy and learn at the configured update-to-data ratio; metrics per episode,
//! checkpoints every K updates (at the next episode boundary, so a resumed run is the same run), the
//! reward curve as PNG.

use super::checkpoint::{self, EpisodeRow, EvalRow, Progress};
use super::networks::Actor;
use super::replay::{NStep, Replay, Transition};
use super::sac::{Losses, Sac};
use crate::backend::random::{Draws, Stream};
use crate::backend::{AdapterKind, BackendKind};
use crate::config::Config;
use crate::task::{CabinetEnv, OBS_DIM};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

pub const CHECKPOINT: &str = "checkpoint.bin";
pub const CONFIG: &str = "config.toml";
/// The held-out evaluations' episodes are those of seed + this (training uses the seed itself, the main
/// job's final evaluation seed + 1,000,000): the policy is picked on episodes it never trained on and
/// judged on others again.
pub const EVAL_SEED_OFFSET: u64 = 2_000_000;

/// What to train and where.
#[derive(Clone, Debug)]
pub struct TrainSetup {
    pub cfg: Config,
    /// `paper` or `large`.
    pub regime: String,
    pub seed: u64,
    /// The ablation of the paper's Fig. 7: no demonstration transitions (and no cloning term).
    pub no_demo: bool,
    pub backend: BackendKind,
    pub adapter: AdapterKind,
    pub out: PathBuf,
    pub progress_bar: bool,
    /// The host-mediated loop even where the device-resident one could run (GPU engine and GPU
    /// learner): to compare the two.
    pub host_loop: bool,
}

pub struct TrainOutcome {
    pub sac: Sac,
    pub progress: Progress,
    pub device: String,
    pub learner: String,
    pub envs: usize,
    /// False when a stop request ended the run early.
    pub finished: bool,
    /// On the GPU engine: the bytes its device's allocator holds at the end (where the backend
    /// reports them).
    pub device_allocated_bytes: Option<u64>,
    /// What the device-resident loop counted (`None`: the host-mediated loop ran).
    pub resident: Option<ResidentCounts>,
}

/// What the device-resident loop counted, from the GPU engine's own counters (`backend::gpu::traffic`)
/// and the loop's reads of learner tensors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ResidentCounts {
    pub control_steps: u64,
    pub statistics_steps: u64,
    /// Over the control steps that were not statistics steps: buffers read back from the device
    /// (the engine's maps and the loop's reads of learner tensors together), uploads, and the engine's
    /// submissions.
    pub read_backs_between: u64,
    pub uploads_between: u64,
    pub submissions_between: u64,
    /// The loop's reads of learner tensors, all of them (one per statistics step).
    pub learner_reads: u64,
}

/// What both training loops (host-mediated here, device-resident in `rl::resident`) start from: the
/// environments, the agent, the replay with its demonstration part, and the run's counters.
pub(super) struct Run {
    pub env: CabinetEnv,
    pub eval_env: Option<CabinetEnv>,
    pub sac: Sac,
    pub replay: Replay,
    pub nstep: NStep,
    pub progress: Progress,
    /// Every environment's observation to act on next.
    pub obs: Vec<[f32; OBS_DIM]>,
    pub learner: String,
    pub regime: super::config::Regime,
}

/// Builds the run: fresh (the demonstration collected into the replay), or from the checkpoint in
/// `setup.out`.
fn begin(setup: &TrainSetup, resume: bool) -> anyhow::Result<Run> {
    let cfg = &setup.cfg;
    let regime = cfg.sac.regime(&setup.regime)?.clone();
    let mut env = CabinetEnv::new(cfg, setup.backend, setup.adapter, regime.envs, setup.seed)?;
    let (device, learner) = super::device::learner_device(&env)?;
    let (n, k) = (env.envs(), env.action_dim());
    let mut sac = Sac::new(&cfg.sac, OBS_DIM, k, &device, setup.seed);
    if setup.no_demo {
        sac.cfg.demo.bc_weight = 0.0;
    }
    let demo_fraction = if setup.no_demo { None } else { cfg.sac.demo.batch_fraction };
    let mut replay = Replay::new(&device, OBS_DIM, k, regime.replay_capacity, demo_fraction, setup.seed);
    let mut nstep = NStep::new(n, regime.n_step, cfg.sac.gamma);
    let ckpt_path = setup.out.join(CHECKPOINT);
    let eval_env = match cfg.sac.eval.every_env_steps {
        0 => None,
        _ => Some(CabinetEnv::new(cfg, setup.backend, setup.adapter, cfg.sac.eval.episodes, setup.seed + EVAL_SEED_OFFSET)?),
    };

    let progress;
    let mut obs: Vec<[f32; OBS_DIM]>;
    if resume {
        progress = checkpoint::load(&ckpt_path, &mut sac, &mut replay)?;
        anyhow::ensure!(
            progress.next_episodes.len() == n,
            "{}: the checkpoint has {} environments, the configuration {n}",
            ckpt_path.display(),
            progress.next_episodes.len()
        );
        obs = env.restart(&progress.next_episodes)?;
    } else {
        std::fs::create_dir_all(&setup.out)?;
        crate::io::write_atomic(&setup.out.join(CONFIG), toml::to_string(cfg)?.as_bytes())?;
        progress = Progress {
            env_steps: 0,
            vector_steps: 0,
            updates: 0,
            next_episodes: vec![0; n],
            wall_time_s: 0.0,
            sim_time_s: 0.0,
            learn_time_s: 0.0,
            replay_head: 0,
            rows: Vec::new(),
            eval_time_s: 0.0,
            evals: Vec::new(),
            gpu_traffic: None,
        };
        obs = env.reset_all()?;
        if !setup.no_demo && cfg.sac.demo.episodes > 0 {
            let (demo, next_obs) = collect_demonstrations(
                &mut env,
                &mut nstep,
                obs,
                cfg.sac.demo.episodes,
                cfg.sac.reward_scale as f32,
                setup.progress_bar,
            )?;
            replay.set_demonstrations(&demo);
            obs = next_obs;
        }
    }
    Ok(Run { env, eval_env, sac, replay, nstep, progress, obs, learner, regime })
}

/// Whether `train` runs the device-resident loop: with the GPU engine and the GPU learner on its
/// device, unless `setup.host_loop` asks for the host-mediated one.
fn runs_on_device(setup: &TrainSetup, run: &Run) -> bool {
    !setup.host_loop && run.env.engine.as_gpu().is_some() && run.learner.starts_with("wgpu")
}

/// Runs (or, with a checkpoint in `setup.out`, continues) a training run until `total_env_steps` or
/// until `stop` is set; the run folder then holds the checkpoint, metrics.csv and reward.png.
pub fn train(setup: &TrainSetup, resume: bool, stop: &AtomicBool) -> anyhow::Result<TrainOutcome> {
    let run = begin(setup, resume)?;
    if runs_on_device(setup, &run) {
        #[cfg(feature = "gpu-learner")]
        return super::resident::train_resident(setup, run, stop);
    }
    let cfg = &setup.cfg;
    let Run { mut env, mut eval_env, mut sac, mut replay, mut nstep, mut progress, mut obs, learner, regime } = run;
    let (n, k) = (env.envs(), env.action_dim());

    // This process's traffic adds to what a resumed run had counted before.
    let (traffic_before, traffic_start) = (progress.gpu_traffic.unwrap_or_default(), env.traffic());
    let traffic_now = |env: &CabinetEnv| env.traffic().map(|t| traffic_before.plus(&t.since(&traffic_start.unwrap_or_default())));
    let mut pace = Pace::new(setup, &regime, &progress, "train");
    let mut last: Option<Losses> = None;
    let mut last_host = [0.0f64; 7];
    let mut finished = true;

    while progress.env_steps < regime.total_env_steps as u64 {
        if stop.load(Ordering::SeqCst) {
            finished = false;
            break;
        }
        let flat: Vec<f32> = obs.iter().flatten().copied().collect();
        let t_sim = Instant::now();
        let actions = if (progress.env_steps as usize) < regime.random_steps {
            let mut rng = Draws::new(setup.seed, u32::MAX, progress.vector_steps as u32, Stream::Explore);
            (0..n * k).map(|_| 2.0 * rng.uniform() - 1.0).collect()
        } else {
            sac.act(&flat, false, progress.vector_steps)?
        };
        let out = env.step(&actions)?;
        progress.sim_time_s += t_sim.elapsed().as_secs_f64();
        progress.vector_steps += 1;
        progress.env_steps += n as u64;
        progress.gpu_traffic = traffic_now(&env);

        let scale = cfg.sac.reward_scale as f32;
        let mut fresh: Vec<Transition> = Vec::new();
        for e in 0..n {
            let ended = out.done[e];
            fresh.extend(nstep.step(e, &obs[e], &actions[e * k..(e + 1) * k], scale * out.reward[e], &out.obs[e], ended));
        }
        replay.push(&fresh);
        obs = out.obs;

        let t_learn = Instant::now();
        let owed = ((progress.env_steps as f64 - regime.random_steps as f64).max(0.0) * regime.updates_per_env_step) as u64;
        while progress.updates < owed && replay.len() >= regime.batch_size {
            let batch = replay.sample(regime.batch_size, progress.updates);
            last = Some(sac.update(&batch, progress.updates));
            progress.updates += 1;
        }
        progress.learn_time_s += t_learn.elapsed().as_secs_f64();

        let ended: Vec<_> = out.info.iter().filter_map(|i| i.episode_end).collect();
        if !ended.is_empty() {
            if let Some(l) = &last {
                last_host = l.to_host()?;
            }
            let (at, wall) = ((progress.env_steps, progress.updates), pace.wall());
            for s in &ended {
                push_episode(&mut progress, at, wall, (s.episode_return as f64, s.opening as f64, s.success), &last_host);
            }
            pace.show(&progress, n);
        }
        if evaluate_if_due(setup, eval_env.as_mut(), &mut sac, &mut progress, &mut pace)? {
            break;
        }

        let boundary = out.done.iter().all(|d| *d);
        if pace.checkpoint_due(&progress, boundary, env.task.episode_steps) {
            save_run(setup, &env, &sac, &replay, &mut progress, boundary, pace.wall())?;
        }
    }
    end_run(setup, env, eval_env.as_mut(), sac, &replay, progress, &pace, finished, learner, None)
}

/// What both loops keep beside the learning: the progress bar, the wall clock, and when the next
/// evaluation and checkpoint are due.
pub(super) struct Pace {
    pub bar: ProgressBar,
    started: Instant,
    wall_before: f64,
    eval_every: u64,
    eval_due: u64,
    checkpoint_every: u64,
    next_checkpoint: u64,
    /// The control step a due checkpoint began waiting for an episode boundary.
    due_since: Option<u64>,
    /// The counters (env-steps, updates) and time of the bar's last rates.
    rate: (u64, u64, Instant),
}

impl Pace {
    pub fn new(setup: &TrainSetup, regime: &super::config::Regime, progress: &Progress, label: &str) -> Pace {
        let bar = if setup.progress_bar { ProgressBar::new(regime.total_env_steps as u64) } else { ProgressBar::hidden() };
        bar.set_style(ProgressStyle::with_template(&format!("{label} {{bar:30}} {{pos}}/{{len}} env-steps {{msg}}")).unwrap());
        bar.set_position(progress.env_steps);
        let every = regime.checkpoint_updates as u64;
        let mut pace = Pace {
            bar,
            started: Instant::now(),
            wall_before: progress.wall_time_s,
            eval_every: (setup.cfg.sac.eval.every_env_steps as u64).max(1),
            eval_due: 0,
            checkpoint_every: every,
            next_checkpoint: (progress.updates / every + 1) * every,
            due_since: None,
            rate: (progress.env_steps, progress.updates, Instant::now()),
        };
        pace.evaluated(progress);
        pace
    }

    /// The run's wall time, this process's and that of the runs it resumes.
    pub fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }

    pub fn eval_due(&self, progress: &Progress) -> bool {
        progress.env_steps >= self.eval_due
    }

    /// The next evaluation: the first multiple of the interval past the last step (on resume, the one
    /// the uninterrupted run would have run next; evaluations come before checkpoints within a step).
    fn evaluated(&mut self, progress: &Progress) {
        self.eval_due = (progress.env_steps / self.eval_every + 1) * self.eval_every;
    }

    /// Whether to checkpoint now: `checkpoint_updates` have passed, and every environment has just
    /// restarted (`boundary`: it restarts exactly so on resume) or, if failures have desynchronised
    /// the environments, after one episode's wait. Counts the checkpoint as taken.
    pub fn checkpoint_due(&mut self, progress: &Progress, boundary: bool, episode_steps: usize) -> bool {
        if progress.updates < self.next_checkpoint {
            return false;
        }
        let since = *self.due_since.get_or_insert(progress.vector_steps);
        if !(boundary || progress.vector_steps - since >= episode_steps as u64) {
            return false;
        }
        self.next_checkpoint += self.checkpoint_every;
        self.due_since = None;
        true
    }

    /// The bar's message: the recent episodes' return and success, the rates since the last message.
    pub fn show(&mut self, progress: &Progress, envs: usize) {
        let recent = &progress.rows[progress.rows.len().saturating_sub(envs.max(20))..];
        let n = recent.len().max(1) as f64;
        let dt = self.rate.2.elapsed().as_secs_f64().max(1e-9);
        self.bar.set_message(format!(
            "| {} episodes, return {:.1}, success {:.0}%, {:.0} env-steps/s, {:.0} updates/s",
            progress.rows.len(),
            recent.iter().map(|r| r.episode_return).sum::<f64>() / n,
            100.0 * recent.iter().filter(|r| r.success).count() as f64 / n,
            (progress.env_steps - self.rate.0) as f64 / dt,
            (progress.updates - self.rate.1) as f64 / dt,
        ));
        self.rate = (progress.env_steps, progress.updates, Instant::now());
    }
}

/// Logs an episode end (`end`: return, opening, success) at `at` (env-steps, updates), with the
/// latest losses the host holds.
pub(super) fn push_episode(progress: &mut Progress, at: (u64, u64), wall: f64, end: (f64, f64, bool), losses: &[f64; 7]) {
    let r = end.0;
    let smoothed = progress.rows.last().map_or(r, |p| 0.375 * p.smoothed_return + 0.625 * r);
    progress.rows.push(EpisodeRow {
        episode: progress.rows.len() as u64,
        env_steps: at.0,
        updates: at.1,
        wall_time_s: wall,
        episode_return: r,
        smoothed_return: smoothed,
        opening: end.1,
        success: end.2,
        critic_loss: losses[0],
        actor_loss: losses[1],
        alpha: losses[3],
        entropy: losses[4],
        q: losses[5],
        bc: losses[6],
        gpu_traffic: progress.gpu_traffic,
    });
}

/// The bar moved to the run's env-steps and, where one is due, a held-out evaluation (the policy kept
/// where it is the best) with the next one scheduled; true where the run is solved.
pub(super) fn evaluate_if_due(
    setup: &TrainSetup,
    eval_env: Option<&mut CabinetEnv>,
    sac: &mut Sac,
    progress: &mut Progress,
    pace: &mut Pace,
) -> anyhow::Result<bool> {
    pace.bar.set_position(progress.env_steps);
    let Some(eval_env) = eval_env.filter(|_| pace.eval_due(progress)) else { return Ok(false) };
    let row = evaluate_and_keep(eval_env, sac, progress, pace.wall())?;
    pace.evaluated(progress);
    say(&pace.bar, setup.progress_bar, eval_line(&row));
    let eval = &setup.cfg.sac.eval;
    let success: Vec<f64> = progress.evals.iter().map(|e| e.success_rate).collect();
    let solved = eval.solved(&success);
    if solved {
        say(
            &pace.bar,
            setup.progress_bar,
            format!(
                "solved: {} evaluations in a row at {:.0}% or more; training ends at {} env-steps",
                eval.stop_after,
                100.0 * eval.stop_at_success.unwrap_or(1.0),
                progress.env_steps
            ),
        );
    }
    Ok(solved)
}

/// Saves the checkpoint and metrics.csv; `boundary`: every environment has just begun an episode.
pub(super) fn save_run(
    setup: &TrainSetup,
    env: &CabinetEnv,
    sac: &Sac,
    replay: &Replay,
    progress: &mut Progress,
    boundary: bool,
    wall: f64,
) -> anyhow::Result<()> {
    progress.wall_time_s = wall;
    progress.next_episodes = next_episodes(env, boundary);
    checkpoint::save(&setup.out.join(CHECKPOINT), sac, replay, progress)?;
    write_metrics(&setup.out, progress)
}

/// The end of either loop: the last actor competes too, unless the step it was evaluated at was the
/// last; then the final checkpoint and metrics.
#[allow(clippy::too_many_arguments)]
pub(super) fn end_run(
    setup: &TrainSetup,
    env: CabinetEnv,
    eval_env: Option<&mut CabinetEnv>,
    mut sac: Sac,
    replay: &Replay,
    mut progress: Progress,
    pace: &Pace,
    finished: bool,
    learner: String,
    resident: Option<ResidentCounts>,
) -> anyhow::Result<TrainOutcome> {
    if let Some(eval_env) =
        eval_env.filter(|_| finished && progress.evals.last().map(|e| e.env_steps) != Some(progress.env_steps))
    {
        let row = evaluate_and_keep(eval_env, &mut sac, &mut progress, pace.wall())?;
        say(&pace.bar, setup.progress_bar, eval_line(&row));
    }
    pace.bar.finish_and_clear();
    let boundary = env.step_in_episode.iter().all(|s| *s == 0);
    save_run(setup, &env, &sac, &replay, &mut progress, boundary, pace.wall())?;
    let device_allocated_bytes = env.engine.as_gpu().and_then(|g| g.ctx.allocated_bytes());
    Ok(TrainOutcome {
        sac,
        progress,
        device: env.describe(),
        learner,
        envs: env.envs(),
        finished,
        device_allocated_bytes,
        resident,
    })
}

/// Success rate, mean opening and mean return of the deterministic policy, one episode per environment
/// of `env`, always its first episodes: every evaluation of a run sees the same held-out episodes, so
/// two evaluations differ only by the actor.
pub fn held_out_eval(env: &mut CabinetEnv, sac: &Sac, actor: &Actor) -> anyhow::Result<(usize, f64, f64, f64)> {
    let n = env.envs();
    let stats = crate::task::evaluation::evaluate(env, n, &mut |_, obs| sac.act_with(actor, obs, true, 0), false)?;
    let m = crate::task::evaluation::means(&stats);
    Ok((m.episodes, m.success_rate, m.mean_opening, m.mean_return))
}

/// Evaluates the current policy (the actor, or its average) on the held-out episodes, logs the result in
/// `progress` and keeps it as `sac.best_actor` if it beats the best so far.
fn evaluate_and_keep(env: &mut CabinetEnv, sac: &mut Sac, progress: &mut Progress, wall: f64) -> anyhow::Result<EvalRow> {
    let t = Instant::now();
    let policy = sac.policy().clone();
    let (episodes_evaluated, success_rate, mean_opening, mean_return) = held_out_eval(env, sac, &policy)?;
    let mut row = EvalRow {
        env_steps: progress.env_steps,
        updates: progress.updates,
        episodes: progress.rows.len() as u64,
        wall_time_s: wall,
        episodes_evaluated,
        success_rate,
        mean_opening,
        mean_return,
        best: false,
    };
    row.best = progress.best_eval().is_none_or(|b| row.beats(b));
    if row.best {
        sac.best_actor = Some(policy);
    }
    progress.evals.push(row.clone());
    progress.eval_time_s += t.elapsed().as_secs_f64();
    Ok(row)
}

/// A line above the progress bar; on a terminal-less run (output to a log) the bar is hidden and would
/// swallow it, so it goes to stderr.
fn say(bar: &ProgressBar, progress_bar: bool, line: String) {
    match (progress_bar, bar.is_hidden()) {
        (false, _) => {}
        (true, false) => bar.println(line),
        (true, true) => eprintln!("{line}"),
    }
}

fn eval_line(r: &EvalRow) -> String {
    format!(
        "eval at {} env-steps: {:.0}% of {} held-out episodes, opening {:.3} m, return {:.1}{}",
        r.env_steps,
        100.0 * r.success_rate,
        r.episodes_evaluated,
        r.mean_opening,
        r.mean_return,
        if r.best { " (best so far: the run's policy)" } else { "" }
    )
}

/// The episode each environment starts on resume: the current one at a boundary (it has just begun),
/// else the next (the interrupted episode is abandoned; its transitions are already in the replay).
fn next_episodes(env: &CabinetEnv, boundary: bool) -> Vec<u32> {
    env.episode.iter().zip(&env.step_in_episode).map(|(ep, step)| if boundary || *step == 0 { *ep } else { ep + 1 }).collect()
}

/// Steps every environment with the scripted demonstration until `episodes` episodes have ended and
/// returns their transitions, rewards times `reward_scale` (and the observations to continue from).
pub fn collect_demonstrations(
    env: &mut CabinetEnv,
    nstep: &mut NStep,
    mut obs: Vec<[f32; OBS_DIM]>,
    episodes: usize,
    reward_scale: f32,
    progress_bar: bool,
) -> anyhow::Result<(Vec<Transition>, Vec<[f32; OBS_DIM]>)> {
    let (n, k) = (env.envs(), env.action_dim());
    let rounds = episodes.div_ceil(n);
    let steps = rounds * env.task.episode_steps;
    let bar = if progress_bar { ProgressBar::new(steps as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("demonstration {bar:30} {pos}/{len} steps").unwrap());
    let mut out = Vec::new();
    for _ in 0..steps {
        let actions = env.demo_actions()?;
        let step = env.step(&actions)?;
        for e in 0..n {
            out.extend(nstep.step(
                e,
                &obs[e],
                &actions[e * k..(e + 1) * k],
                reward_scale * step.reward[e],
                &step.obs[e],
                step.done[e],
            ));
        }
        obs = step.obs;
        bar.inc(1);
    }
    bar.finish_and_clear();
    nstep.clear();
    Ok((out, obs))
}

/// metrics.csv (one row per episode), evals.csv (one row per held-out evaluation) and reward.png (raw
/// and smoothed episodic return, with the evaluations' mean return).
pub fn write_metrics(out: &Path, progress: &Progress) -> anyhow::Result<()> {
    let rows = &progress.rows;
    let mut csv = String::from(
        "episode,env_steps,updates,wall_time_s,return,smoothed_return,opening,success,critic_loss,actor_loss,alpha,entropy,q,bc,\
         gpu_uploaded_bytes_per_env_step,gpu_uploads_per_env_step,gpu_read_back_bytes_per_env_step,gpu_read_backs_per_env_step,\
         gpu_submissions_per_env_step\n",
    );
    // Per environment step over the steps since the previous row that ended at an earlier step (the
    // episodes that end together share their interval).
    let mut interval = (0u64, crate::backend::gpu::TrafficCount::default());
    let mut previous = interval;
    for r in rows {
        if r.env_steps > previous.0 {
            interval = previous;
        }
        let traffic = match r.gpu_traffic {
            Some(t) => t.since(&interval.1).per(r.env_steps - interval.0).map(|v| format!("{v:.3}")).join(","),
            None => ",,,,".to_string(),
        };
        previous = (r.env_steps, r.gpu_traffic.unwrap_or_default());
        csv += &format!(
            "{},{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{traffic}\n",
            r.episode,
            r.env_steps,
            r.updates,
            r.wall_time_s,
            r.episode_return,
            r.smoothed_return,
            r.opening,
            r.success,
            r.critic_loss,
            r.actor_loss,
            r.alpha,
            r.entropy,
            r.q,
            r.bc
        );
    }
    crate::io::write_atomic(&out.join("metrics.csv"), csv.as_bytes())?;
    let mut csv =
        String::from("env_steps,updates,episodes,wall_time_s,episodes_evaluated,success_rate,mean_opening,mean_return,best\n");
    for e in &progress.evals {
        csv += &format!(
            "{},{},{},{:.3},{},{},{},{},{}\n",
            e.env_steps,
            e.updates,
            e.episodes,
            e.wall_time_s,
            e.episodes_evaluated,
            e.success_rate,
            e.mean_opening,
            e.mean_return,
            e.best
        );
    }
    crate::io::write_atomic(&out.join("evals.csv"), csv.as_bytes())?;
    if rows.len() >= 2 {
        training_plot("episodic reward", progress).save_png(&out.join("reward.png"))?;
    }
    Ok(())
}

/// One run's reward curve with its held-out evaluations' mean return (deterministic actions) at the
/// episode count they ran at.
pub fn training_plot(title: &str, progress: &Progress) -> crate::io::plot::LinePlot {
    let mut plot = reward_plot(title, &[("", &progress.rows)]);
    if !progress.evals.is_empty() {
        let points = progress.evals.iter().map(|e| (e.episodes as f64, e.mean_return)).collect();
        let color = crate::io::plot::palette(3);
        plot.series.push(crate::io::plot::Series {
            label: "held-out evaluation (deterministic)".into(),
            points,
            color,
            markers: true,
        });
    }
    plot
}

/// The episodic-reward curve of one or more runs: raw returns light, the paper's smoothing bold.
pub fn reward_plot(title: &str, runs: &[(&str, &[EpisodeRow])]) -> crate::io::plot::LinePlot {
    use crate::io::plot::{palette, LinePlot, Series};
    let mut plot = LinePlot::new(title, "episode", "episodic reward");
    for (i, (label, rows)) in runs.iter().enumerate() {
        let c = palette(i);
        let light =
            [((c[0] as u32 + 2 * 255) / 3) as u8, ((c[1] as u32 + 2 * 255) / 3) as u8, ((c[2] as u32 + 2 * 255) / 3) as u8];
        let name = |s: &str| if label.is_empty() { s.to_string() } else { format!("{label}: {s}") };
        plot.series.push(Series::new(name("return"), rows.iter().map(|r| (r.episode as f64, r.episode_return)).collect(), light));
        plot.series.push(Series::new(
            name("smoothed (0.375 / 0.625)"),
            rows.iter().map(|r| (r.episode as f64, r.smoothed_return)).collect(),
            c,
        ));
    }
    plot
}

/// A training run's own configuration (the resolved one it wrote at the start).
pub fn run_config(run: &Path) -> anyhow::Result<Config> {
    Config::load(Some(&run.join(CONFIG)))
        .map_err(|e| anyhow::anyhow!("{e}\n(is {} a training run folder? it holds {CONFIG} and {CHECKPOINT})", run.display()))
}

/// The run's trained policy, on the learner device beside `env` (built from [`run_config`]).
pub fn load_policy(run: &Path, cfg: &Config, env: &CabinetEnv) -> anyhow::Result<Sac> {
    let (device, _) = super::device::learner_device(env)?;
    let mut sac = Sac::new(&cfg.sac, OBS_DIM, env.action_dim(), &device, 0);
    checkpoint::load_actor(&run.join(CHECKPOINT), &mut sac)?;
    Ok(sac)
}
