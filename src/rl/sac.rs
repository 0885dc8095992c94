//! Soft actor-critic (Haarnoja et al. 2018, with automatic entropy tuning), readable top to bottom:
//! the agent's parts, then one update (critic, actor, temperature, targets), then acting.
//!
//! Randomness is counter-based (Philox keyed by the run's seed and an update or step number): a run
//! resumed from a checkpoint draws exactly the numbers the uninterrupted run would have.

use super::config::SacConfig;
use super::networks::{Actor, TwinCritic};
use super::replay::Batch;
use crate::backend::random::{Draws, Stream};
use burn::module::{Module, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};

/// log(alpha), learned: alpha weighs the entropy bonus.
#[derive(Module, Debug)]
pub struct Temperature {
    pub log_alpha: Param<Tensor<1>>,
}

impl Temperature {
    pub fn new(alpha: f64, device: &Device) -> Temperature {
        Temperature { log_alpha: Param::from_tensor(Tensor::from_data(TensorData::new(vec![alpha.ln() as f32], [1]), device)) }
    }

    pub fn alpha(&self) -> Tensor<2> {
        self.log_alpha.val().exp().unsqueeze()
    }
}

/// The losses of one update (device tensors; read them only when they are logged).
pub struct Losses {
    pub critic: Tensor<1>,
    pub actor: Tensor<1>,
    pub alpha: Tensor<1>,
    pub alpha_value: Tensor<1>,
    /// Mean -log pi of the policy's actions on the batch (an entropy estimate).
    pub entropy: Tensor<1>,
    pub q: Tensor<1>,
    pub bc: Tensor<1>,
}

impl Losses {
    pub fn to_host(&self) -> anyhow::Result<[f64; 7]> {
        let read = |t: &Tensor<1>| -> anyhow::Result<f64> {
            let v: Vec<f32> = t.clone().into_data().try_into_vec().map_err(|e| anyhow::anyhow!("reading a loss: {e:?}"))?;
            Ok(v[0] as f64)
        };
        Ok([
            read(&self.critic)?,
            read(&self.actor)?,
            read(&self.alpha)?,
            read(&self.alpha_value)?,
            read(&self.entropy)?,
            read(&self.q)?,
            read(&self.bc)?,
        ])
    }
}

pub struct Sac {
    pub cfg: SacConfig,
    pub device: Device,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub target_entropy: f64,
    pub seed: u64,
    pub actor: Actor,
    pub critic: TwinCritic,
    pub target: TwinCritic,
    pub temperature: Temperature,
    pub actor_opt: ModuleOptimizer,
    pub critic_opt: ModuleOptimizer,
    pub alpha_opt: ModuleOptimizer,
    /// The actor that scored best in the run's held-out evaluations so far (kept in the checkpoint);
    /// `None` before the first evaluation or with evaluations off.
    pub best_actor: Option<Actor>,
    /// The Polyak average of the actor (with `policy_average_tau` > 0): the policy evaluated.
    pub actor_average: Option<Actor>,
    /// The actor-side losses of the last actor update, reported again on updates that skip the actor
    /// (`policy_delay` > 1): actor, temperature, entropy, cloning.
    actor_losses: Option<[Tensor<1>; 4]>,
    /// The update's noise from burn's generator on the learner's device (the device-resident loop: no
    /// noise uploaded per update, only the generator's seeds) instead of the counter-based draws that make a resumed run
    /// repeat the uninterrupted one.
    pub noise_on_device: bool,
}

/// Standard normal numbers number `draw` of a stream (Box-Muller on Philox uniforms).
pub fn normals(seed: u64, stream: Stream, draw: u64, n: usize) -> Vec<f32> {
    let mut rng = Draws::new(seed, (draw >> 32) as u32, draw as u32, stream);
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let (u1, u2) = (1.0 - rng.uniform(), rng.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let t = 2.0 * std::f32::consts::PI * u2;
        out.push(r * t.cos());
        out.push(r * t.sin());
    }
    out.truncate(n);
    out
}

impl Sac {
    /// `device` must be an autodiff device (`Device::ndarray().autodiff()` or a wgpu one).
    pub fn new(cfg: &SacConfig, obs_dim: usize, action_dim: usize, device: &Device, seed: u64) -> Sac {
        let actor = Actor::new(obs_dim, action_dim, &cfg.hidden, (cfg.log_std_min, cfg.log_std_max), device, seed);
        let actor_average = (cfg.policy_average_tau > 0.0).then(|| actor.clone().no_grad());
        let critic = TwinCritic::new(obs_dim, action_dim, &cfg.hidden, cfg.critic_layer_norm, device, seed, 1);
        // The target starts equal to the critic (tau = 1), with its own parameter identities.
        let target = TwinCritic::new(obs_dim, action_dim, &cfg.hidden, cfg.critic_layer_norm, device, seed, 3)
            .soft_update(&critic, 1.0)
            .no_grad();
        Sac {
            cfg: cfg.clone(),
            device: device.clone(),
            obs_dim,
            action_dim,
            target_entropy: cfg.target_entropy(action_dim),
            seed,
            actor,
            critic,
            target,
            temperature: Temperature::new(cfg.initial_alpha, device),
            actor_opt: AdamConfig::new().init(),
            critic_opt: AdamConfig::new().init(),
            alpha_opt: AdamConfig::new().init(),
            best_actor: None,
            actor_average,
            actor_losses: None,
            noise_on_device: false,
        }
    }

    fn noise(&self, stream: Stream, draw: u64, batch: usize) -> Tensor<2> {
        if self.noise_on_device {
            return Tensor::random([batch, self.action_dim], burn::tensor::Distribution::Normal(0.0, 1.0), &self.device);
        }
        let n = normals(self.seed, stream, draw, batch * self.action_dim);
        Tensor::from_data(TensorData::new(n, [batch, self.action_dim]), &self.device)
    }

    /// The critic loss: both Q networks regress onto the soft Bellman target
    /// y = ret + discount * (min_i Q'_i(s', a') - alpha log pi(a' | s')), a' ~ pi(. | s').
    ///
    /// The target is computed outside autodiff (the actor and the target networks on the inner
    /// backend): no gradient flows into it, and every operation recorded for autodiff costs time.
    pub fn critic_loss(&self, b: &Batch, next_noise: Tensor<2>) -> (Tensor<1>, Tensor<2>) {
        let next_obs = b.next_obs.clone().inner();
        let next = self.actor.valid().sample(next_obs.clone(), next_noise.inner());
        let (t1, t2) = self.target.valid().forward(next_obs, next.action);
        let soft_value = t1.min_pair(t2) - self.temperature.alpha().inner() * next.log_prob;
        let y = (b.ret.clone().inner() + b.discount.clone().inner() * soft_value).autodiff();
        let (q1, q2) = self.critic.forward(b.obs.clone(), b.action.clone());
        let q_data = q1.clone().min_pair(q2.clone()).detach();
        let loss = (q1 - y.clone()).powi_scalar(2).mean() + (q2 - y).powi_scalar(2).mean();
        (loss, q_data)
    }

    /// The actor loss E[alpha log pi(a|s) - min_i Q_i(s, a)], a ~ pi(.|s) reparameterised, plus, with
    /// `sac.demo.bc_weight`, a behaviour-cloning term on demonstration rows (with `sac.demo.q_filter`
    /// only where the critic prefers the demonstrated action to the policy's), weighted by mean |Q|.
    /// Also returns log pi of the sampled actions.
    ///
    /// The critics enter it as constants (their parameters need no gradient here; the actor's flows
    /// through them to the action), which spares the backward pass their weight gradients.
    pub fn actor_loss(&self, b: &Batch, noise: Tensor<2>, q_data: Tensor<2>) -> (Tensor<1>, Tensor<2>, Tensor<1>) {
        let s = self.actor.sample(b.obs.clone(), noise);
        let (q1, q2) = self.critic.clone().no_grad().forward(b.obs.clone(), s.action.clone());
        let q_pi = q1.min_pair(q2);
        let alpha = self.temperature.alpha().detach();
        let sac = (alpha * s.log_prob.clone() - q_pi.clone()).mean();
        let keep = match self.cfg.demo.q_filter {
            true => b.demo.clone() * q_data.greater(q_pi.clone().detach()).float(),
            false => b.demo.clone(),
        };
        let rows = keep.clone().sum().clamp_min(1.0);
        let bc = (keep * (s.mean_action - b.action.clone()).powi_scalar(2).sum_dim(1)).sum() / rows;
        // Scaled by the critic's magnitude (as TD3+BC does), so that the weight means the same whatever
        // the size of the returns: Q grows to hundreds here and would drown a fixed weight.
        let scale = q_pi.abs().mean().detach();
        let loss = sac + bc.clone() * scale * self.cfg.demo.bc_weight;
        (loss, s.log_prob.detach(), bc.detach())
    }

    /// The temperature loss -log(alpha) (log pi + target entropy): alpha grows while the policy's
    /// entropy is below the target and shrinks above it.
    pub fn alpha_loss(&self, log_prob: Tensor<2>) -> Tensor<1> {
        let log_alpha: Tensor<2> = self.temperature.log_alpha.val().unsqueeze();
        (log_alpha * (log_prob + self.target_entropy)).mean().neg()
    }

    /// One gradient step of the critics, of the actor and the temperature (on every `policy_delay`-th
    /// update), then the soft target update. `draw` numbers the update (it selects the noise and
    /// whether the actor learns, so a resumed run keeps the rhythm).
    pub fn update(&mut self, b: &Batch, draw: u64) -> Losses {
        let [batch, _] = b.obs.dims();
        let next_noise = self.noise(Stream::Policy, 2 * draw, batch);

        let (critic_loss, q_data) = self.critic_loss(b, next_noise);
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        self.critic = self.critic_opt.step(self.cfg.critic_lr, self.critic.clone(), grads);

        if draw % self.cfg.policy_delay as u64 == 0 {
            let noise = self.noise(Stream::Policy, 2 * draw + 1, batch);
            let (actor_loss, log_prob, bc) = self.actor_loss(b, noise, q_data.clone());
            let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
            self.actor = self.actor_opt.step(self.cfg.actor_lr, self.actor.clone(), grads);
            if let Some(average) = self.actor_average.take() {
                self.actor_average = Some(average.soft_update(&self.actor, self.cfg.policy_average_tau));
            }

            let alpha_loss = self.alpha_loss(log_prob.clone());
            let grads = GradientsParams::from_grads(alpha_loss.backward(), &self.temperature);
            self.temperature = self.alpha_opt.step(self.cfg.alpha_lr, self.temperature.clone(), grads);
            self.actor_losses = Some([actor_loss.detach(), alpha_loss.detach(), log_prob.mean().neg(), bc]);
        }

        self.target = self.target.clone().soft_update(&self.critic, self.cfg.tau);
        let zero = || Tensor::<1>::zeros([1], &self.device);
        let [actor, alpha, entropy, bc] = self.actor_losses.clone().unwrap_or_else(|| [zero(), zero(), zero(), zero()]);
        Losses {
            critic: critic_loss.detach(),
            actor,
            alpha,
            alpha_value: self.temperature.log_alpha.val().detach().exp(),
            entropy,
            q: q_data.mean(),
            bc,
        }
    }

    /// Floating-point operations of the matrix products one [`Sac::update`] computes at `batch` rows
    /// (two per multiply-add; the elementwise work, a few per cent of it, left out): with `a` and `c`
    /// the multiply-adds of one row through the actor and through one critic, the critic loss runs the
    /// actor and both targets forward and both critics forward and back (weights and inputs: twice
    /// their forward, a little less as no input gradient leaves the first layer), `a + 2c + 2c + 4c`; the actor loss runs the actor forward, both critics forward
    /// and back to their inputs only and the actor back, `a + 2c + 2c + 2a`. `bench --learner` sets it
    /// against the machine's own product rate.
    pub fn update_flops(&self, batch: usize) -> f64 {
        let macs = |widths: Vec<usize>| widths.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>();
        let with = |first: usize, last: usize| [vec![first], self.cfg.hidden.clone(), vec![last]].concat();
        let a = macs(with(self.obs_dim, 2 * self.action_dim));
        let c = macs(with(self.obs_dim + self.action_dim, 1));
        2.0 * batch as f64 * (4.0 * a + 12.0 * c)
    }

    /// Actions for `obs` (rows of `obs_dim`), in [-1, 1]: sampled (exploration, numbered `draw`) or the
    /// squashed mean (evaluation), of the actor.
    pub fn act(&self, obs: &[f32], deterministic: bool, draw: u64) -> anyhow::Result<Vec<f32>> {
        self.act_with(&self.actor, obs, deterministic, draw)
    }

    /// The policy evaluation judges: the actor's average, or the actor itself without one.
    pub fn policy(&self) -> &Actor {
        self.actor_average.as_ref().unwrap_or(&self.actor)
    }

    /// As [`Sac::act`], with another actor of the same shape (the average, the best kept).
    pub fn act_with(&self, actor: &Actor, obs: &[f32], deterministic: bool, draw: u64) -> anyhow::Result<Vec<f32>> {
        let n = obs.len() / self.obs_dim;
        let actor = actor.valid();
        let device = actor.body.layers[0].weight.val().device();
        let x = Tensor::from_data(TensorData::new(obs.to_vec(), [n, self.obs_dim]), &device);
        let a = if deterministic {
            actor.distribution(x).0.tanh()
        } else {
            let noise = normals(self.seed, Stream::Explore, draw, n * self.action_dim);
            actor.sample(x, Tensor::from_data(TensorData::new(noise, [n, self.action_dim]), &device)).action
        };
        a.into_data().try_into_vec().map_err(|e| anyhow::anyhow!("reading actions from the device: {e:?}"))
    }
}
