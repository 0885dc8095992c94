//! The training loop's skeleton, one for both ways of taking its step: the host-mediated step
//! (`rl::host`: observations and transitions through the host every control step) and the device-resident
//! one (`rl::resident`: everything stays on the device between statistics steps). The skeleton owns
//! what they share: the order of a control step (act and simulate, learn the updates owed, hear of the
//! episodes that ended), the pacing (bar, clock, held-out evaluations, checkpoints at episode
//! boundaries), the episode rows and the end of the run. A step strategy owns only what differs, so the
//! imports run one way: `train` picks a strategy, the strategies use this file, and this file knows
//! neither.

use super::checkpoint::{self, EpisodeRow, EvalRow, Progress};
use super::config::TrainConfig;
use super::metrics::write_metrics;
use super::networks::Actor;
use super::replay::{Batch, Replay};
use super::sac::{Losses, Sac};
use crate::backend::{AdapterKind, BackendKind};
use crate::task::CabinetEnv;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

pub const CHECKPOINT: &str = "checkpoint.bin";

/// What to train and where.
#[derive(Clone, Debug)]
pub struct TrainSetup {
    pub cfg: TrainConfig,
    /// The run's whole configuration file, as the command line composed it from `cfg`'s sections and
    /// the others': written into the run folder at a fresh start, where later commands (`--resume`,
    /// `eval --run`, deployment) read the run's own configuration.
    pub config_file: String,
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

/// What every training run holds, whichever step it takes: the environments, the agent, the replay with
/// its demonstration part, and the run's counters.
pub(super) struct Run {
    pub env: CabinetEnv,
    pub eval_env: Option<CabinetEnv>,
    pub sac: Sac,
    pub replay: Replay,
    pub progress: Progress,
    pub learner: String,
    pub regime: super::config::Regime,
}

/// What the host hears of the episodes when a step strategy reports.
pub(super) struct Report {
    /// Each episode end since the last report: the counters (env-steps, updates) of the control step it
    /// ended at, and its return, opening and success.
    pub ends: Vec<((u64, u64), (f64, f64, bool))>,
    /// The latest losses, where they were read now.
    pub losses: Option<[f64; 7]>,
    /// Every environment has just begun an episode.
    pub boundary: bool,
}

/// How a training loop takes its control step: what differs between the host-mediated loop and the
/// device-resident one. The skeleton ([`drive`]) calls, per control step: [`Step::step`], then the
/// updates owed with batches from [`Step::sample`], then [`Step::report`].
pub(super) trait Step {
    /// The progress bar's label.
    fn label(&self) -> &'static str;
    /// One control step of every environment: the actions, the engine's step, the transitions into the
    /// replay; adds the simulation's time to `run.progress.sim_time_s`. The skeleton counts the step
    /// after it.
    fn step(&mut self, run: &mut Run) -> anyhow::Result<()>;
    /// The batch of update `update`.
    fn sample(&mut self, replay: &Replay, size: usize, update: u64) -> Batch;
    /// After the step's updates (`last`: the latest losses; `stopping`: a stop was asked for): what the
    /// host learns now, or `None` where it learns nothing until a later step (then neither rows nor
    /// evaluations nor checkpoints happen at this step).
    fn report(&mut self, run: &mut Run, last: Option<&Losses>, stopping: bool) -> anyhow::Result<Option<Report>>;
    /// Before a checkpoint: whatever the host's copy of the environments lacks, brought up to date.
    fn before_checkpoint(&mut self, _run: &mut Run) -> anyhow::Result<()> {
        Ok(())
    }
    /// At the end, before the last checkpoint; what the loop counted, where it counts.
    fn finish(self, run: &mut Run) -> anyhow::Result<Option<ResidentCounts>>;
}

/// Runs `run` with `strategy`'s step until `total_env_steps`, a solved evaluation or a stop request;
/// the run folder then holds the checkpoint, metrics.csv and reward.png.
pub(super) fn drive(
    setup: &TrainSetup,
    mut run: Run,
    mut strategy: impl Step,
    stop: &AtomicBool,
) -> anyhow::Result<TrainOutcome> {
    let regime = run.regime.clone();
    let n = run.env.envs();
    let mut pace = Pace::new(setup, &regime, &run.progress, strategy.label());
    let mut last: Option<Losses> = None;
    let mut last_host = [0.0f64; 7];
    let mut finished = true;

    while run.progress.env_steps < regime.total_env_steps as u64 {
        if stop.load(Ordering::SeqCst) {
            finished = false;
            break;
        }
        strategy.step(&mut run)?;
        run.progress.vector_steps += 1;
        run.progress.env_steps += n as u64;

        let t_learn = Instant::now();
        let progress = &mut run.progress;
        let owed = ((progress.env_steps as f64 - regime.random_steps as f64).max(0.0) * regime.updates_per_env_step) as u64;
        while progress.updates < owed && run.replay.len() >= regime.batch_size {
            let batch = strategy.sample(&run.replay, regime.batch_size, progress.updates);
            last = Some(run.sac.update(&batch, progress.updates));
            progress.updates += 1;
        }
        progress.learn_time_s += t_learn.elapsed().as_secs_f64();

        let Some(report) = strategy.report(&mut run, last.as_ref(), stop.load(Ordering::SeqCst))? else { continue };
        if let Some(losses) = report.losses {
            last_host = losses;
        }
        if !report.ends.is_empty() {
            let wall = pace.wall();
            for (at, end) in &report.ends {
                push_episode(&mut run.progress, *at, wall, *end, &last_host);
            }
            pace.show(&run.progress, n);
        }
        if evaluate_if_due(setup, run.eval_env.as_mut(), &mut run.sac, &mut run.progress, &mut pace)? {
            break;
        }
        if pace.checkpoint_due(&run.progress, report.boundary, run.env.task.episode_steps) {
            strategy.before_checkpoint(&mut run)?;
            save_run(setup, &run.env, &run.sac, &run.replay, &mut run.progress, report.boundary, pace.wall())?;
        }
    }
    let counts = strategy.finish(&mut run)?;
    let Run { env, mut eval_env, sac, replay, progress, learner, .. } = run;
    end_run(setup, env, eval_env.as_mut(), sac, &replay, progress, &pace, finished, learner, counts)
}

/// What the loop keeps beside the learning: the progress bar, the wall clock, and when the next
/// evaluation and checkpoint are due.
struct Pace {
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
fn push_episode(progress: &mut Progress, at: (u64, u64), wall: f64, end: (f64, f64, bool), losses: &[f64; 7]) {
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
fn evaluate_if_due(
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
fn save_run(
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

/// The end of the run: the last actor competes too, unless the step it was evaluated at was the
/// last; then the final checkpoint and metrics.
#[allow(clippy::too_many_arguments)]
fn end_run(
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
