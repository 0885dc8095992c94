//! The device-resident training loop, Isaac Gym's pattern: the GPU engine's task kernels and burn's
//! wgpu learner share one device (`--features gpu-learner`), and between statistics steps nothing is
//! read back to the host. What is uploaded then is kernel scalars alone, a few words a launch that the
//! host computes: the seed of each `Tensor::random` (one per control step for the exploration noise,
//! four per update for its batch and noise), Adam's bias corrections, which change every update, and
//! launch metadata the first time a shape is seen (the replay's agent part grows every step). No data
//! (observations, actions, transitions) is uploaded. `tests/resident.rs` counts both at the wgpu queue,
//! between the marks this loop logs (target `MARK`) at each control step, update and statistics step.
//!
//! One control step, all on the device:
//! 1. the actor samples actions with noise from burn's generator (uniform ones while `random_steps`
//!    last), and they are copied into the buffer `apply_actions` reads (`rl::bridge`);
//! 2. the physics substeps and `task_observe` run, and the task's output words are copied into a tensor,
//!    all in the step's one submission (`CabinetEnv::step_resident`);
//! 3. the n-step fold makes one transition per environment (`TensorNStep`) and `Replay::push_rows`
//!    writes them into the ring;
//! 4. the updates owed draw their batches and noise on the device.
//!
//! Every `statistics_steps` control steps the host reads one tensor: every episode end of those steps
//! and the last update's losses. Rows of metrics.csv, the progress bar, the held-out evaluations and
//! the checkpoints happen only then. The host-mediated loop (`rl::train`) reads every step instead;
//! `train --host-loop` runs it on the same engine and learner for comparison.

use super::bridge;
use super::replay::{Batch, Replay, StepTensors, TensorNStep};
use super::run::{Report, ResidentCounts, Run, Step, TrainSetup};
use super::sac::Losses;
use crate::backend::gpu::{GpuContext, TrafficCount};
use crate::task::gpu::{O_DONE, O_END_OPENING, O_END_RETURN, O_FINAL_OBS, O_OBS, O_REWARD, O_SUCCESS, O_WORDS};
use crate::task::OBS_DIM;
use burn::module::Module;
use burn::tensor::{Distribution, Tensor, TensorData};
use std::sync::Arc;
use std::time::Instant;

/// The log target of the loop's marks: a control step begins, an update begins, a statistics step
/// reads. wgpu-core traces every queue write and buffer map; these marks split that trace into the
/// windows between reads. With no logger, or one that ignores this target, a mark costs a comparison.
const MARK: &str = "simtwin::resident";

/// Per environment and control step, what the host learns at the next statistics step.
const END_WORDS: [usize; 4] = [O_DONE, O_END_RETURN, O_END_OPENING, O_SUCCESS];

pub(super) struct DeviceStep {
    ctx: Arc<GpuContext>,
    reward_scale: f32,
    statistics_steps: u64,
    total_env_steps: u64,
    /// The observations to act on next, on the device.
    obs: Tensor<2>,
    /// The task's outputs land in these two tensors in turn; each step copies its slot out at once, so
    /// a slot is overwritten two steps after it was last read.
    slots: Vec<(Tensor<2>, bridge::BufferView)>,
    fold: TensorNStep,
    /// Since the last statistics step: each control step's episode ends ([envs, END_WORDS]) and its
    /// counters (env-steps, updates) for the rows.
    ends: Vec<Tensor<2>>,
    marks: Vec<(u64, u64)>,
    counts: ResidentCounts,
    /// A resumed run's traffic count, the engine's at this process's start, and at this step's start.
    traffic_before: TrafficCount,
    traffic_start: TrafficCount,
    traffic_at_step: TrafficCount,
}

impl DeviceStep {
    pub fn new(setup: &TrainSetup, run: &mut Run, obs: Vec<[f32; OBS_DIM]>) -> anyhow::Result<DeviceStep> {
        let n = run.env.envs();
        let device = run.sac.device.clone();
        let ctx = run.env.engine.as_gpu().expect("the device-resident loop runs on the GPU engine").ctx.clone();
        run.sac.noise_on_device = true;
        // A resumed run draws other numbers than the uninterrupted one would (burn's generator is not
        // counter-based), but not the same ones again.
        device.seed(setup.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ run.progress.vector_steps);

        // The loop's one upload of data: the observations to act on first.
        let obs = Tensor::<2>::from_data(TensorData::new(obs.concat(), [n, OBS_DIM]), &device).inner();
        let slots = (0..2)
            .map(|_| {
                let t = Tensor::<2>::zeros([O_WORDS, n], &device).inner();
                bridge::view(&t).map(|v| (t, v))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let traffic_start = ctx.traffic.count();
        Ok(DeviceStep {
            reward_scale: setup.cfg.sac.reward_scale as f32,
            statistics_steps: run.regime.statistics_steps as u64,
            total_env_steps: run.regime.total_env_steps as u64,
            obs,
            slots,
            fold: TensorNStep::new(run.regime.n_step, setup.cfg.sac.gamma),
            ends: Vec::new(),
            marks: Vec::new(),
            counts: ResidentCounts::default(),
            traffic_before: run.progress.gpu_traffic.unwrap_or_default(),
            traffic_start,
            traffic_at_step: traffic_start,
            ctx,
        })
    }

    fn traffic_now(&self) -> TrafficCount {
        self.traffic_before.plus(&self.ctx.traffic.count().since(&self.traffic_start))
    }
}

impl Step for DeviceStep {
    fn label(&self) -> &'static str {
        "train (on the device)"
    }

    fn step(&mut self, run: &mut Run) -> anyhow::Result<()> {
        let Run { env, sac, replay, progress, regime, .. } = run;
        let (n, k) = (env.envs(), env.action_dim());
        let device = sac.device.clone();
        self.traffic_at_step = self.ctx.traffic.count();
        log::trace!(target: MARK, "control step {}", progress.vector_steps + 1);
        let t_sim = Instant::now();
        let actions = match (progress.env_steps as usize) < regime.random_steps {
            true => Tensor::<2>::random([n, k], Distribution::Uniform(-1.0, 1.0), &device).inner(),
            false => {
                let noise = Tensor::<2>::random([n, k], Distribution::Normal(0.0, 1.0), &device).inner();
                sac.actor.valid().sample(self.obs.clone(), noise).action
            }
        };
        let slot = &self.slots[(progress.vector_steps % 2) as usize];
        {
            let actions = bridge::view(&actions)?;
            env.step_resident((actions.buffer(), actions.offset()), (slot.1.buffer(), slot.1.offset()))?;
        }
        // A row per environment, in a tensor of its own (the slot is reused).
        let out = slot.0.clone().transpose() * 1.0;
        let col = |from: usize, len: usize| out.clone().slice([0..n, from..from + len]);
        let done = col(O_DONE, 1);
        let next_obs = col(O_OBS, OBS_DIM);
        // Selected, not blended: the final-observation words are stale where no episode ended.
        let ended = done.clone().greater_elem(0.5).expand([n, OBS_DIM]);
        let successor = next_obs.clone().mask_where(ended, col(O_FINAL_OBS, OBS_DIM));
        let obs = std::mem::replace(&mut self.obs, next_obs);
        let step = StepTensors { obs, action: actions, reward: col(O_REWARD, 1) * self.reward_scale, done, successor };
        if let Some(rows) = self.fold.step(step) {
            replay.push_rows(rows);
        }
        self.ends.push(Tensor::cat(END_WORDS.iter().map(|w| col(*w, 1)).collect(), 1));
        // The host's time to record and submit the step: the device works asynchronously, so this loop's
        // split of wall time into simulation and learning says little (its wall time is what counts).
        progress.sim_time_s += t_sim.elapsed().as_secs_f64();
        Ok(())
    }

    fn sample(&mut self, replay: &Replay, size: usize, update: u64) -> Batch {
        log::trace!(target: MARK, "update {}", update + 1);
        replay.sample_on_device(size)
    }

    /// Only at a statistics step: one read of every episode end since the last one, and the losses.
    fn report(&mut self, run: &mut Run, last: Option<&Losses>, stopping: bool) -> anyhow::Result<Option<Report>> {
        let progress = &mut run.progress;
        self.marks.push((progress.env_steps, progress.updates));
        self.counts.control_steps += 1;
        let statistics_step =
            progress.vector_steps % self.statistics_steps == 0 || progress.env_steps >= self.total_env_steps || stopping;
        if !statistics_step {
            let crossed = self.ctx.traffic.count().since(&self.traffic_at_step);
            self.counts.read_backs_between += crossed.read_backs;
            self.counts.uploads_between += crossed.uploads;
            self.counts.submissions_between += crossed.submissions;
            return Ok(None);
        }

        self.counts.statistics_steps += 1;
        self.counts.learner_reads += 1;
        log::trace!(target: MARK, "statistics step {}", progress.vector_steps);
        let n = run.env.envs();
        let steps = self.ends.len();
        let mut parts = vec![Tensor::cat(std::mem::take(&mut self.ends), 1).reshape([n * steps * END_WORDS.len()])];
        if let Some(l) = last {
            let losses = [&l.critic, &l.actor, &l.alpha, &l.alpha_value, &l.entropy, &l.q, &l.bc];
            parts.push(Tensor::cat(losses.iter().map(|t| (*t).clone().inner()).collect(), 0));
        }
        let words: Vec<f32> = Tensor::cat(parts, 0)
            .into_data()
            .try_into_vec()
            .map_err(|e| anyhow::anyhow!("reading the training statistics from the device: {e:?}"))?;
        let losses = last.map(|_| {
            let l = &words[n * steps * END_WORDS.len()..];
            std::array::from_fn(|i| l[i] as f64)
        });
        progress.gpu_traffic = Some(self.traffic_now());
        let word = |e: usize, s: usize, w: usize| words[(e * steps + s) * END_WORDS.len() + w];
        let mut ends = Vec::new();
        for (s, at) in self.marks.drain(..).enumerate() {
            for e in (0..n).filter(|e| word(*e, s, 0) > 0.5) {
                ends.push((at, (word(e, s, 1) as f64, word(e, s, 2) as f64, word(e, s, 3) > 0.5)));
            }
        }
        let boundary = (0..n).all(|e| word(e, steps - 1, 0) > 0.5);
        Ok(Some(Report { ends, losses, boundary }))
    }

    fn before_checkpoint(&mut self, run: &mut Run) -> anyhow::Result<()> {
        run.env.sync_bookkeeping()
    }

    fn finish(self, run: &mut Run) -> anyhow::Result<Option<ResidentCounts>> {
        run.env.sync_bookkeeping()?;
        run.progress.gpu_traffic = Some(self.traffic_now());
        Ok(Some(self.counts))
    }
}
