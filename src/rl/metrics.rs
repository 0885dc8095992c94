//! What a training run writes beside its checkpoint: metrics.csv and evals.csv, and the reward curve.

use super::checkpoint::{EpisodeRow, Progress};
use std::path::Path;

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
