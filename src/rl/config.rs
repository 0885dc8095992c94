//! The `[sac]` table: network sizes, rates, entropy tuning, the demonstration part of the replay, and the
//! two training regimes (the paper's small one and a large-batch one for thousands of environments); and
//! the sections a training run takes of the configuration ([`TrainConfig`]).

use crate::physics::ModelConfig;
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};

/// The sections training takes: the model and the task its environments run, and the learner's own.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub model: ModelConfig,
    pub task: TaskConfig,
    pub sac: SacConfig,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden layer widths of the actor and of each critic (ReLU).
    pub hidden: Vec<usize>,
    /// Normalise the critics' hidden layers (layer norm without learned scale); left out: off, as the
    /// runs trained before it existed.
    #[serde(default)]
    pub critic_layer_norm: bool,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    /// Rewards are multiplied by this in the replay (episode returns are reported unscaled): the
    /// shaped rewards here reach several per step, so Q values reach hundreds, and a smaller scale keeps
    /// the critic's targets in the range its initialisation and step sizes suit.
    #[serde(default = "unit")]
    pub reward_scale: f64,
    /// Discount per control step.
    pub gamma: f64,
    /// Soft target update: target <- tau * online + (1 - tau) * target, after every critic update.
    pub tau: f64,
    /// The entropy coefficient at the start, then tuned automatically toward `target_entropy`.
    pub initial_alpha: f64,
    /// Target policy entropy in nats; `None` (leave the key out) means -dim(A), the paper's Eq. 4.
    pub target_entropy: Option<f64>,
    /// Bounds on the actor's log standard deviation (before the tanh squash).
    pub log_std_min: f64,
    pub log_std_max: f64,
    pub demo: DemoReplayConfig,
    /// With a value in (0, 1], the policy that is evaluated (and kept as the run's) is a Polyak average of
    /// the actor's parameters, moved by this much toward the actor at each actor update; 0: the actor
    /// itself. Exploration always uses the actor. The average follows a policy that swings from one
    /// few thousand updates to the next without taking every swing.
    #[serde(default)]
    pub policy_average_tau: f64,
    /// The actor and the temperature learn once every this many critic updates (TD3's delayed policy
    /// updates): the actor then follows a critic that has moved less between its steps.
    #[serde(default = "one")]
    pub policy_delay: usize,
    /// Deterministic evaluations on held-out episodes during training, which pick the run's policy.
    #[serde(default)]
    pub eval: EvalConfig,
    /// `paper` or `large`: which of the regimes below `simtwin train` uses unless `--regime` says.
    pub regime: String,
    pub paper: Regime,
    pub large: Regime,
}

/// The demonstration's transitions: collected in simulation before training and kept for ever.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoReplayConfig {
    /// Demonstration episodes collected at the start (each `task.episode_steps` transitions).
    pub episodes: usize,
    /// Share of every batch drawn from the demonstration part; `None` (key left out) samples uniformly
    /// over both parts, as the paper does.
    pub batch_fraction: Option<f64>,
    /// Weight of a behaviour-cloning term on demonstration samples in the actor loss (see `q_filter`);
    /// 0 turns it off and leaves the paper's plain SAC.
    pub bc_weight: f64,
    /// Clone only where the critic rates the demonstrated action above the policy's (Nair et al.'s Q
    /// filter). Off, the cloning term holds on every demonstration row: the critic's errors then cannot
    /// switch it off, which matters where the demonstration is already near the best there is.
    #[serde(default = "yes")]
    pub q_filter: bool,
}

fn yes() -> bool {
    true
}

fn one() -> usize {
    1
}

fn unit() -> f64 {
    1.0
}

/// Every `every_env_steps` environment steps the deterministic policy runs `episodes` held-out episodes
/// (their own seed, the training's randomisation); the actor that scores best (success rate, then mean
/// opening) is kept and is the run's policy. SAC's last actor is not always its best: learning can
/// lose a skill it had found.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// 0 turns the evaluations off (the last actor is then the policy).
    pub every_env_steps: usize,
    /// Episodes per evaluation, one per environment, all stepped together.
    pub episodes: usize,
    /// Training ends early once `stop_after` evaluations in a row reach this success rate on the
    /// held-out episodes (the regime's `total_env_steps` still caps it), as an evaluation callback
    /// with a threshold ends an SB3 run. Absent: train to the budget.
    #[serde(default)]
    pub stop_at_success: Option<f64>,
    #[serde(default)]
    pub stop_after: usize,
}

impl EvalConfig {
    /// Whether the evaluations so far (success rates, oldest first) end the training.
    pub fn solved(&self, success: &[f64]) -> bool {
        match self.stop_at_success {
            Some(target) if self.stop_after > 0 && success.len() >= self.stop_after => {
                success[success.len() - self.stop_after..].iter().all(|s| *s >= target)
            }
            _ => false,
        }
    }
}

impl Default for EvalConfig {
    /// Off: run folders from before the evaluations existed load as they were trained.
    fn default() -> EvalConfig {
        EvalConfig { every_env_steps: 0, episodes: 0, stop_at_success: None, stop_after: 0 }
    }
}

/// How data is collected and how often the networks learn from it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Regime {
    /// Environments stepped together.
    pub envs: usize,
    pub batch_size: usize,
    /// Gradient updates per environment step summed over all environments (the update-to-data ratio):
    /// 1 with one environment is the paper's one update per step.
    pub updates_per_env_step: f64,
    /// n-step returns in the critic target (1: the ordinary one-step target).
    pub n_step: usize,
    pub replay_capacity: usize,
    /// Environment steps (all environments together) of uniformly random actions before learning.
    pub random_steps: usize,
    /// Environment steps (all environments together) the run trains for.
    pub total_env_steps: usize,
    /// A checkpoint every this many updates (at the next episode boundary) and at the end.
    pub checkpoint_updates: usize,
    /// The device-resident loop (GPU engine and learner) reads its statistics (episode ends, losses)
    /// back every this many control steps, and evaluates and checkpoints only then; in between
    /// nothing is read back. The host-mediated loop reads every step and ignores this.
    #[serde(default = "default_statistics_steps")]
    pub statistics_steps: usize,
}

fn default_statistics_steps() -> usize {
    25
}

impl SacConfig {
    pub fn regime(&self, name: &str) -> anyhow::Result<&Regime> {
        match name {
            "paper" => Ok(&self.paper),
            "large" => Ok(&self.large),
            other => anyhow::bail!("sac regime '{other}': expected `paper` or `large`"),
        }
    }

    pub fn regime_mut(&mut self, name: &str) -> anyhow::Result<&mut Regime> {
        match name {
            "paper" => Ok(&mut self.paper),
            "large" => Ok(&mut self.large),
            other => anyhow::bail!("sac regime '{other}': expected `paper` or `large`"),
        }
    }

    pub fn target_entropy(&self, action_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(action_dim as f64))
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(format!("sac.hidden = {:?}: give at least one positive layer width", self.hidden));
        }
        for (k, v) in [("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr), ("alpha_lr", self.alpha_lr)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("sac.{k} = {v} must be a positive number"));
            }
        }
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(format!("sac.gamma = {} must lie in (0, 1)", self.gamma));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(format!("sac.tau = {} must lie in (0, 1]", self.tau));
        }
        if !(self.initial_alpha > 0.0 && self.initial_alpha.is_finite()) {
            return Err(format!("sac.initial_alpha = {} must be positive", self.initial_alpha));
        }
        if !(self.log_std_min < self.log_std_max) {
            return Err("sac.log_std_min must be below sac.log_std_max".into());
        }
        if let Some(f) = self.demo.batch_fraction {
            if !(0.0..=1.0).contains(&f) {
                return Err(format!("sac.demo.batch_fraction = {f} must lie in [0, 1] (or leave it out: uniform)"));
            }
        }
        if !(self.demo.bc_weight >= 0.0) {
            return Err(format!("sac.demo.bc_weight = {} must be >= 0", self.demo.bc_weight));
        }
        if !(self.reward_scale > 0.0 && self.reward_scale.is_finite()) {
            return Err(format!("sac.reward_scale = {} must be a positive number", self.reward_scale));
        }
        if !(0.0..=1.0).contains(&self.policy_average_tau) {
            return Err(format!("sac.policy_average_tau = {} must lie in [0, 1] (0: off)", self.policy_average_tau));
        }
        if self.policy_delay == 0 {
            return Err("sac.policy_delay must be >= 1 (1: the actor learns at every update)".into());
        }
        if self.eval.every_env_steps > 0 && self.eval.episodes == 0 {
            return Err("sac.eval.episodes must be >= 1 when sac.eval.every_env_steps is set".into());
        }
        self.regime(&self.regime).map_err(|e| e.to_string())?;
        for (name, r) in [("paper", &self.paper), ("large", &self.large)] {
            if r.envs == 0 || r.batch_size == 0 || r.n_step == 0 || r.replay_capacity < r.batch_size {
                return Err(format!("sac.{name}: envs, batch_size and n_step must be >= 1 and replay_capacity >= batch_size"));
            }
            if !(r.updates_per_env_step > 0.0 && r.updates_per_env_step.is_finite()) {
                return Err(format!("sac.{name}.updates_per_env_step = {} must be positive", r.updates_per_env_step));
            }
            if r.checkpoint_updates == 0 {
                return Err(format!("sac.{name}.checkpoint_updates must be >= 1"));
            }
            if r.statistics_steps == 0 {
                return Err(format!("sac.{name}.statistics_steps must be >= 1"));
            }
        }
        Ok(())
    }
}
