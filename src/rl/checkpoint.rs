//! Checkpoints: everything a run needs to continue as if it had never stopped (networks, target
//! networks, temperature, the three optimisers' moments, the whole replay, the counters and the metrics
//! so far), in one file written to a temporary name and renamed, so a kill never leaves half a file.
//!
//! Layout: `SIMTWIN-SAC-CHECKPOINT 1\n`, then sections `name\n`, a little-endian u64 byte count and the
//! bytes: `progress` (JSON), the burn records of the modules and optimisers, the replay parts as f32.

use super::replay::{self, Replay, Transition};
use super::sac::Sac;
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};
use std::path::Path;

const MAGIC: &[u8] = b"SIMTWIN-SAC-CHECKPOINT 1\n";

/// One finished episode, as metrics.csv has it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeRow {
    pub episode: u64,
    pub env_steps: u64,
    pub updates: u64,
    pub wall_time_s: f64,
    pub episode_return: f64,
    /// The paper's smoothing: r'(t+1) = 0.375 r'(t) + 0.625 r(t+1).
    pub smoothed_return: f64,
    pub opening: f64,
    pub success: bool,
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    pub entropy: f64,
    pub q: f64,
    pub bc: f64,
    /// On the GPU engine: what had crossed between host and device by this episode's end, since the
    /// run began (metrics.csv has it per environment step).
    #[serde(default)]
    pub gpu_traffic: Option<crate::backend::gpu::TrafficCount>,
}

/// The counters of a run at a checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Progress {
    pub env_steps: u64,
    pub vector_steps: u64,
    pub updates: u64,
    /// The episode each environment starts when the run continues.
    pub next_episodes: Vec<u32>,
    pub wall_time_s: f64,
    pub sim_time_s: f64,
    pub learn_time_s: f64,
    pub replay_head: usize,
    pub rows: Vec<EpisodeRow>,
    /// Wall time spent in the held-out evaluations (inside `wall_time_s`).
    #[serde(default)]
    pub eval_time_s: f64,
    #[serde(default)]
    pub evals: Vec<EvalRow>,
    /// On the GPU engine: what has crossed between host and device since the run began.
    #[serde(default)]
    pub gpu_traffic: Option<crate::backend::gpu::TrafficCount>,
}

/// One held-out evaluation of the deterministic policy during training, as evals.csv has it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalRow {
    pub env_steps: u64,
    pub updates: u64,
    /// Training episodes finished when it ran (its place on the reward curve).
    pub episodes: u64,
    pub wall_time_s: f64,
    pub episodes_evaluated: usize,
    pub success_rate: f64,
    pub mean_opening: f64,
    pub mean_return: f64,
    /// Whether this actor became the run's policy (the best so far).
    pub best: bool,
}

impl EvalRow {
    /// Better than `other`: a higher success rate; at the same, a larger mean opening (by at least a
    /// millimetre: below that it is the simulator's rounding); at the same again, a higher mean return
    /// (which separates policies that never move the drawer). Ties keep the earlier actor.
    pub fn beats(&self, other: &EvalRow) -> bool {
        let key = |e: &EvalRow| (e.success_rate, (e.mean_opening * 1000.0).round(), e.mean_return);
        key(self) > key(other)
    }
}

impl Progress {
    /// The evaluation whose actor is the run's policy.
    pub fn best_eval(&self) -> Option<&EvalRow> {
        self.evals.iter().rev().find(|e| e.best)
    }
}

fn section(out: &mut Vec<u8>, name: &str, bytes: &[u8]) {
    out.extend_from_slice(name.as_bytes());
    out.push(b'\n');
    out.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(bytes);
}

fn floats(ts: &[Transition], obs_dim: usize, action_dim: usize) -> Vec<u8> {
    replay::pack(ts, obs_dim, action_dim).iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn transitions(bytes: &[u8], obs_dim: usize, action_dim: usize) -> anyhow::Result<Vec<Transition>> {
    let w = replay::row_width(obs_dim, action_dim);
    anyhow::ensure!(
        bytes.len() % (4 * w) == 0,
        "a replay section of {} bytes is not whole transitions of {w} floats",
        bytes.len()
    );
    let f: Vec<f32> = bytes.chunks(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok(replay::unpack(&f, obs_dim, action_dim))
}

fn record_bytes<M: Module>(m: &M) -> anyhow::Result<Vec<u8>> {
    let bytes = m.clone().into_record().into_bytes().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(bytes.to_vec())
}

pub fn save(path: &Path, sac: &Sac, replay: &Replay, progress: &Progress) -> anyhow::Result<()> {
    let (demo, agent, head) = replay.snapshot()?;
    let mut progress = progress.clone();
    progress.replay_head = head;
    let mut out = MAGIC.to_vec();
    section(&mut out, "progress", serde_json::to_string(&progress)?.as_bytes());
    section(&mut out, "actor", &record_bytes(&sac.actor)?);
    section(&mut out, "critic", &record_bytes(&sac.critic)?);
    section(&mut out, "target", &record_bytes(&sac.target)?);
    section(&mut out, "temperature", &record_bytes(&sac.temperature)?);
    if let Some(best) = &sac.best_actor {
        section(&mut out, "best_actor", &record_bytes(best)?);
    }
    if let Some(average) = &sac.actor_average {
        section(&mut out, "actor_average", &record_bytes(average)?);
    }
    let opt = |o: &burn::optim::ModuleOptimizer| -> anyhow::Result<Vec<u8>> {
        Ok(o.into_bytes().map_err(|e| anyhow::anyhow!("{e}"))?.to_vec())
    };
    section(&mut out, "actor_opt", &opt(&sac.actor_opt)?);
    section(&mut out, "critic_opt", &opt(&sac.critic_opt)?);
    section(&mut out, "alpha_opt", &opt(&sac.alpha_opt)?);
    section(&mut out, "replay_demo", &floats(&demo, sac.obs_dim, sac.action_dim));
    section(&mut out, "replay_agent", &floats(&agent, sac.obs_dim, sac.action_dim));
    crate::io::write_atomic(path, &out)
}

fn damaged(path: &Path, what: String) -> anyhow::Error {
    anyhow::anyhow!("{}: {what}; the checkpoint is damaged or from another version", path.display())
}

/// The file's sections by name.
fn read_sections(path: &Path) -> anyhow::Result<std::collections::HashMap<String, Vec<u8>>> {
    let data = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: cannot read the checkpoint: {e}", path.display()))?;
    if !data.starts_with(MAGIC) {
        return Err(damaged(path, "not a SimTwin SAC checkpoint".into()));
    }
    let mut at = MAGIC.len();
    let mut sections = std::collections::HashMap::new();
    while at < data.len() {
        let nl = data[at..].iter().position(|b| *b == b'\n').ok_or_else(|| damaged(path, format!("truncated at byte {at}")))?;
        let name = String::from_utf8_lossy(&data[at..at + nl]).to_string();
        at += nl + 1;
        let len_bytes = data.get(at..at + 8).ok_or_else(|| damaged(path, format!("section '{name}' truncated at byte {at}")))?;
        let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
        at += 8;
        let body = data
            .get(at..at.saturating_add(len))
            .ok_or_else(|| damaged(path, format!("section '{name}' truncated: {len} bytes announced")))?;
        sections.insert(name, body.to_vec());
        at += len;
    }
    Ok(sections)
}

fn module_record(path: &Path, sections: &std::collections::HashMap<String, Vec<u8>>, name: &str) -> anyhow::Result<ModuleRecord> {
    let body = sections.get(name).ok_or_else(|| damaged(path, format!("section '{name}' missing")))?;
    ModuleRecord::from_bytes(Bytes::from_bytes_vec(body.clone())).map_err(|e| damaged(path, format!("{name}: {e}")))
}

/// Loads a checkpoint into `sac` and `replay` (built with the run's own configuration) and returns
/// the counters. Errors name the file and what is wrong with it.
pub fn load(path: &Path, sac: &mut Sac, replay: &mut Replay) -> anyhow::Result<Progress> {
    let sections = read_sections(path)?;
    let get = |name: &str| sections.get(name).ok_or_else(|| damaged(path, format!("section '{name}' missing")));
    let progress: Progress = serde_json::from_slice(get("progress")?).map_err(|e| damaged(path, format!("progress: {e}")))?;
    sac.actor = sac.actor.clone().load_record(module_record(path, &sections, "actor")?);
    sac.critic = sac.critic.clone().load_record(module_record(path, &sections, "critic")?);
    sac.target = sac.target.clone().load_record(module_record(path, &sections, "target")?).no_grad();
    sac.temperature = sac.temperature.clone().load_record(module_record(path, &sections, "temperature")?);
    sac.best_actor = match sections.contains_key("best_actor") {
        true => Some(sac.actor.clone().load_record(module_record(path, &sections, "best_actor")?)),
        false => None,
    };
    if let Some(average) = sac.actor_average.take() {
        sac.actor_average = Some(average.load_record(module_record(path, &sections, "actor_average")?));
    }
    let opt = |o: &burn::optim::ModuleOptimizer, name: &str| -> anyhow::Result<burn::optim::ModuleOptimizer> {
        o.clone().from_bytes(Bytes::from_bytes_vec(get(name)?.clone())).map_err(|e| damaged(path, format!("{name}: {e}")))
    };
    sac.actor_opt = opt(&sac.actor_opt, "actor_opt")?;
    sac.critic_opt = opt(&sac.critic_opt, "critic_opt")?;
    sac.alpha_opt = opt(&sac.alpha_opt, "alpha_opt")?;
    let demo = transitions(get("replay_demo")?, sac.obs_dim, sac.action_dim).map_err(|e| damaged(path, e.to_string()))?;
    let agent = transitions(get("replay_agent")?, sac.obs_dim, sac.action_dim).map_err(|e| damaged(path, e.to_string()))?;
    replay.restore(&demo, &agent, progress.replay_head)?;
    Ok(progress)
}

/// Only the counters and logs of a checkpoint (episode rows, evaluations), without building the agent.
pub fn load_progress(path: &Path) -> anyhow::Result<Progress> {
    let sections = read_sections(path)?;
    let body = sections.get("progress").ok_or_else(|| damaged(path, "section 'progress' missing".to_string()))?;
    serde_json::from_slice(body).map_err(|e| damaged(path, format!("progress: {e}")))
}

/// Only the run's policy, into `sac.actor` (and no average beside it), for evaluation and deployment:
/// the actor that scored best in the held-out evaluations, or else the last policy (the average if the
/// run kept one).
pub fn load_actor(path: &Path, sac: &mut Sac) -> anyhow::Result<()> {
    let sections = read_sections(path)?;
    let name = ["best_actor", "actor_average", "actor"].into_iter().find(|n| sections.contains_key(*n)).unwrap_or("actor");
    sac.actor = sac.actor.clone().load_record(module_record(path, &sections, name)?);
    sac.actor_average = None;
    Ok(())
}
