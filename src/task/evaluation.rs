//! Episodes of a policy on the batched environment and what they add up to: the loop `simtwin eval`,
//! the main job and training's held-out evaluations share.

use super::env::{CabinetEnv, EpisodeStats};
use indicatif::{ProgressBar, ProgressStyle};

/// A policy on all environments at once: observations in, actions out.
pub type BatchPolicy<'a> = dyn FnMut(&mut CabinetEnv, &[f32]) -> anyhow::Result<Vec<f32>> + 'a;

/// Runs `episodes` episodes with `policy` (observations in, actions out, all environments at once) from
/// the environments' first episodes, and returns every episode's statistics in (episode, environment)
/// order. The same `env` and `episodes` always give the same episodes.
pub fn evaluate(
    env: &mut CabinetEnv,
    episodes: usize,
    policy: &mut BatchPolicy,
    progress_bar: bool,
) -> anyhow::Result<Vec<EpisodeStats>> {
    let mut done: Vec<EpisodeStats> = Vec::new();
    let rounds = episodes.div_ceil(env.envs());
    let steps = rounds * env.task.episode_steps;
    let bar = if progress_bar { ProgressBar::new(steps as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("eval {bar:40} {pos}/{len} steps, {msg}").unwrap());
    let mut obs: Vec<f32> = env.reset_all()?.iter().flatten().copied().collect();
    for _ in 0..steps {
        let actions = policy(env, &obs)?;
        let out = env.step(&actions)?;
        obs = out.obs.iter().flatten().copied().collect();
        done.extend(out.info.iter().filter_map(|i| i.episode_end));
        if progress_bar {
            let ok = done.iter().filter(|s| s.success).count();
            bar.set_message(format!("{} episodes, {ok} opened", done.len()));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    done.sort_by_key(|s| (s.episode, s.env));
    done.truncate(episodes);
    Ok(done)
}

/// What a set of episodes adds up to.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Means {
    pub episodes: usize,
    pub success_rate: f64,
    pub mean_opening: f64,
    pub min_opening: f64,
    pub mean_return: f64,
    pub solver_failures: usize,
}

pub fn means(stats: &[EpisodeStats]) -> Means {
    let n = stats.len().max(1) as f64;
    Means {
        episodes: stats.len(),
        success_rate: stats.iter().filter(|s| s.success).count() as f64 / n,
        mean_opening: stats.iter().map(|s| s.opening as f64).sum::<f64>() / n,
        min_opening: stats.iter().map(|s| s.opening as f64).fold(f64::INFINITY, f64::min),
        mean_return: stats.iter().map(|s| s.episode_return as f64).sum::<f64>() / n,
        solver_failures: stats.iter().filter(|s| s.solver_failure).count(),
    }
}
