//! The device-resident training loop, Isaac Gym's pattern: the GPU engine's task kernels and burn's
//! wgpu learner share one device (`--features gpu-learner`), and between statistics steps nothing is
//! read back to the host and nothing is uploaded.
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
use super::replay::{StepTensors, TensorNStep};
use super::sac::Losses;
use super::train::{end_run, evaluate_if_due, push_episode, save_run, Pace, ResidentCounts, Run, TrainOutcome, TrainSetup};
use crate::task::gpu::{O_DONE, O_END_OPENING, O_END_RETURN, O_FINAL_OBS, O_OBS, O_REWARD, O_SUCCESS, O_WORDS};
use crate::task::OBS_DIM;
use burn::module::Module;
use burn::tensor::{Distribution, Tensor, TensorData};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Per environment and control step, what the host learns at the next statistics step.
const END_WORDS: [usize; 4] = [O_DONE, O_END_RETURN, O_END_OPENING, O_SUCCESS];

pub(super) fn train_resident(setup: &TrainSetup, run: Run, stop: &AtomicBool) -> anyhow::Result<TrainOutcome> {
    let cfg = &setup.cfg;
    let Run { mut env, mut eval_env, mut sac, mut replay, nstep: _, mut progress, obs, learner, regime } = run;
    let (n, k) = (env.envs(), env.action_dim());
    let device = sac.device.clone();
    let ctx = env.engine.as_gpu().expect("the device-resident loop runs on the GPU engine").ctx.clone();
    sac.noise_on_device = true;
    // A resumed run draws other numbers than the uninterrupted one would (burn's generator is not
    // counter-based), but not the same ones again.
    device.seed(setup.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ progress.vector_steps);
    let scale = cfg.sac.reward_scale as f32;

    // The loop's one upload: the observations to act on first.
    let mut obs_t = Tensor::<2>::from_data(TensorData::new(obs.concat(), [n, OBS_DIM]), &device).inner();
    // The task's outputs land in these two tensors in turn; each step copies its slot out at once, so
    // a slot is overwritten two steps after it was last read.
    let slots = (0..2)
        .map(|_| {
            let t = Tensor::<2>::zeros([O_WORDS, n], &device).inner();
            bridge::view(&t).map(|v| (t, v))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut fold = TensorNStep::new(regime.n_step, cfg.sac.gamma);
    // Since the last statistics step: each control step's episode ends ([envs, END_WORDS]) and its
    // counters (env-steps, updates) for the rows.
    let mut ends: Vec<Tensor<2>> = Vec::new();
    let mut marks: Vec<(u64, u64)> = Vec::new();
    let mut last: Option<Losses> = None;
    let mut last_host = [0.0f64; 7];
    let mut counts = ResidentCounts::default();

    let (traffic_before, traffic_start) = (progress.gpu_traffic.unwrap_or_default(), ctx.traffic.count());
    let mut pace = Pace::new(setup, &regime, &progress, "train (on the device)");
    let mut finished = true;

    while progress.env_steps < regime.total_env_steps as u64 {
        if stop.load(Ordering::SeqCst) {
            finished = false;
            break;
        }
        let traffic_at_start = ctx.traffic.count();
        let t_sim = Instant::now();
        let actions = match (progress.env_steps as usize) < regime.random_steps {
            true => Tensor::<2>::random([n, k], Distribution::Uniform(-1.0, 1.0), &device).inner(),
            false => {
                let noise = Tensor::<2>::random([n, k], Distribution::Normal(0.0, 1.0), &device).inner();
                sac.actor.valid().sample(obs_t.clone(), noise).action
            }
        };
        let slot = &slots[(progress.vector_steps % 2) as usize];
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
        let step = StepTensors { obs: obs_t, action: actions, reward: col(O_REWARD, 1) * scale, done, successor };
        if let Some(rows) = fold.step(step) {
            replay.push_rows(rows);
        }
        ends.push(Tensor::cat(END_WORDS.iter().map(|w| col(*w, 1)).collect(), 1));
        obs_t = next_obs;
        // The host's time to record and submit the step: the device works asynchronously, so this loop's
        // split of wall time into simulation and learning says little (its wall time is what counts).
        progress.sim_time_s += t_sim.elapsed().as_secs_f64();
        progress.vector_steps += 1;
        progress.env_steps += n as u64;

        let t_learn = Instant::now();
        let owed = ((progress.env_steps as f64 - regime.random_steps as f64).max(0.0) * regime.updates_per_env_step) as u64;
        while progress.updates < owed && replay.len() >= regime.batch_size {
            let batch = replay.sample_on_device(regime.batch_size);
            last = Some(sac.update(&batch, progress.updates));
            progress.updates += 1;
        }
        progress.learn_time_s += t_learn.elapsed().as_secs_f64();
        marks.push((progress.env_steps, progress.updates));
        counts.control_steps += 1;

        let statistics_step = progress.vector_steps % regime.statistics_steps as u64 == 0
            || progress.env_steps >= regime.total_env_steps as u64
            || stop.load(Ordering::SeqCst);
        if !statistics_step {
            let crossed = ctx.traffic.count().since(&traffic_at_start);
            counts.read_backs_between += crossed.read_backs;
            counts.uploads_between += crossed.uploads;
            counts.submissions_between += crossed.submissions;
            continue;
        }

        // The statistics step: one read of every episode end since the last one, and the losses.
        counts.statistics_steps += 1;
        counts.learner_reads += 1;
        let steps = ends.len();
        let mut parts = vec![Tensor::cat(std::mem::take(&mut ends), 1).reshape([n * steps * END_WORDS.len()])];
        if let Some(l) = &last {
            let losses = [&l.critic, &l.actor, &l.alpha, &l.alpha_value, &l.entropy, &l.q, &l.bc];
            parts.push(Tensor::cat(losses.iter().map(|t| (*t).clone().inner()).collect(), 0));
        }
        let words: Vec<f32> = Tensor::cat(parts, 0)
            .into_data()
            .try_into_vec()
            .map_err(|e| anyhow::anyhow!("reading the training statistics from the device: {e:?}"))?;
        if last.is_some() {
            let l = &words[n * steps * END_WORDS.len()..];
            last_host = std::array::from_fn(|i| l[i] as f64);
        }
        progress.gpu_traffic = Some(traffic_before.plus(&ctx.traffic.count().since(&traffic_start)));
        let wall = pace.wall();
        let word = |e: usize, s: usize, w: usize| words[(e * steps + s) * END_WORDS.len() + w];
        let mut episodes_ended = 0;
        for (s, at) in marks.drain(..).enumerate() {
            for e in (0..n).filter(|e| word(*e, s, 0) > 0.5) {
                episodes_ended += 1;
                let end = (word(e, s, 1) as f64, word(e, s, 2) as f64, word(e, s, 3) > 0.5);
                push_episode(&mut progress, at, wall, end, &last_host);
            }
        }
        let all_restarted = (0..n).all(|e| word(e, steps - 1, 0) > 0.5);
        if episodes_ended > 0 {
            pace.show(&progress, n);
        }
        if evaluate_if_due(setup, eval_env.as_mut(), &mut sac, &mut progress, &mut pace)? {
            break;
        }

        if pace.checkpoint_due(&progress, all_restarted, env.task.episode_steps) {
            env.sync_bookkeeping()?;
            save_run(setup, &env, &sac, &replay, &mut progress, all_restarted, pace.wall())?;
        }
    }
    env.sync_bookkeeping()?;
    progress.gpu_traffic = Some(traffic_before.plus(&ctx.traffic.count().since(&traffic_start)));
    end_run(setup, env, eval_env.as_mut(), sac, &replay, progress, &pace, finished, learner, Some(counts))
}
