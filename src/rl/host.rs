//! The host-mediated step: every control step the observations come to the host, the actor acts on them
//! there (uniform actions while `random_steps` last), the n-step fold runs on the host and the
//! transitions are pushed into the replay. Runs with any engine and learner; the skeleton is
//! `rl::run`.

use super::replay::{Batch, NStep, Replay, Transition};
use super::run::{Report, ResidentCounts, Run, Step, TrainSetup};
use super::sac::Losses;
use crate::backend::gpu::TrafficCount;
use crate::backend::random::{Draws, Stream};
use crate::task::{CabinetEnv, EpisodeStats, OBS_DIM};
use std::time::Instant;

pub(super) struct HostStep {
    seed: u64,
    reward_scale: f32,
    nstep: NStep,
    /// Every environment's observation to act on next.
    obs: Vec<[f32; OBS_DIM]>,
    /// This process's traffic adds to what a resumed run had counted before: that count, and the
    /// engine's at this process's start.
    traffic_before: TrafficCount,
    traffic_start: Option<TrafficCount>,
    /// The last step's episode ends, and whether every environment ended one.
    ended: Vec<EpisodeStats>,
    all_done: bool,
}

impl HostStep {
    pub fn new(setup: &TrainSetup, run: &Run, obs: Vec<[f32; OBS_DIM]>, nstep: NStep) -> HostStep {
        HostStep {
            seed: setup.seed,
            reward_scale: setup.cfg.sac.reward_scale as f32,
            nstep,
            obs,
            traffic_before: run.progress.gpu_traffic.unwrap_or_default(),
            traffic_start: run.env.traffic(),
            ended: Vec::new(),
            all_done: false,
        }
    }

    fn traffic_now(&self, env: &CabinetEnv) -> Option<TrafficCount> {
        env.traffic().map(|t| self.traffic_before.plus(&t.since(&self.traffic_start.unwrap_or_default())))
    }
}

impl Step for HostStep {
    fn label(&self) -> &'static str {
        "train"
    }

    fn step(&mut self, run: &mut Run) -> anyhow::Result<()> {
        let Run { env, sac, replay, progress, regime, .. } = run;
        let (n, k) = (env.envs(), env.action_dim());
        let flat: Vec<f32> = self.obs.iter().flatten().copied().collect();
        let t_sim = Instant::now();
        let actions = if (progress.env_steps as usize) < regime.random_steps {
            let mut rng = Draws::new(self.seed, u32::MAX, progress.vector_steps as u32, Stream::Explore);
            (0..n * k).map(|_| 2.0 * rng.uniform() - 1.0).collect()
        } else {
            sac.act(&flat, false, progress.vector_steps)?
        };
        let out = env.step(&actions)?;
        progress.sim_time_s += t_sim.elapsed().as_secs_f64();
        progress.gpu_traffic = self.traffic_now(env);

        let mut fresh: Vec<Transition> = Vec::new();
        for e in 0..n {
            let ended = out.done[e];
            let reward = self.reward_scale * out.reward[e];
            fresh.extend(self.nstep.step(e, &self.obs[e], &actions[e * k..(e + 1) * k], reward, &out.obs[e], ended));
        }
        replay.push(&fresh);
        self.obs = out.obs;
        self.ended = out.info.iter().filter_map(|i| i.episode_end).collect();
        self.all_done = out.done.iter().all(|d| *d);
        Ok(())
    }

    fn sample(&mut self, replay: &Replay, size: usize, update: u64) -> Batch {
        replay.sample(size, update)
    }

    /// Every step: the episodes that ended, with the losses read where one did.
    fn report(&mut self, run: &mut Run, last: Option<&Losses>, _stopping: bool) -> anyhow::Result<Option<Report>> {
        let at = (run.progress.env_steps, run.progress.updates);
        let ends: Vec<_> = self.ended.drain(..).map(|s| (at, (s.episode_return as f64, s.opening as f64, s.success))).collect();
        let losses = match (ends.is_empty(), last) {
            (false, Some(l)) => Some(l.to_host()?),
            _ => None,
        };
        Ok(Some(Report { ends, losses, boundary: self.all_done }))
    }

    fn finish(self, _run: &mut Run) -> anyhow::Result<Option<ResidentCounts>> {
        Ok(None)
    }
}
