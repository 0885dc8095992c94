//! The open-cabinet task as a batched environment over any [`Engine`]: reset, step(actions) ->
//! observations, rewards, dones and per-environment info, with automatic resets (a finished
//! environment starts its next episode, with fresh randomisation, in the same step).
//!
//! On the CPU the task is computed here from the engine's state; on a GPU the same task runs in the
//! kernels of `shaders/task.wgsl` (see `task::gpu`), one submission per control step, and only the
//! small output buffer comes back.

use super::abstract_state::{abstract_state, AbstractState};
use super::config::{NonFinite, Preset, TaskConfig};
use super::demo::demo_action;
use super::observation::{features, observe, Features, TaskFrames, OBS_DIM};
use super::randomization::{action_noise, observation_noise, randomize};
use super::reward::reward;
use crate::backend::layout::Soa;
use crate::backend::{cpu::CpuBatch, resolve, AdapterKind, BackendKind, Engine};
use crate::physics::math::{Transform, Vec3};
use crate::physics::step::base_transform;
use crate::physics::tree::MAX_DOFS;
use crate::physics::ModelConfig;
use crate::physics::{Params, Scene, State};
use rayon::prelude::*;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Info {
    pub opening: f32,
    pub abstract_state: AbstractState,
    /// Contact force on the gripper and Baxter's estimate of it, robot base frame (N).
    pub wrench: [f32; 3],
    pub estimated_wrench: [f32; 3],
    /// Set on the step that ends an episode.
    pub episode_end: Option<EpisodeStats>,
}

#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct EpisodeStats {
    pub env: usize,
    pub episode: u32,
    pub episode_return: f32,
    pub opening: f32,
    pub success: bool,
    /// The episode ended early because the solver failed (the guard reset the environment).
    pub solver_failure: bool,
}

pub struct StepOutput {
    /// Each environment's observation after the step: where an episode ended, the next episode's
    /// first (the reset is automatic).
    pub obs: Vec<[f32; OBS_DIM]>,
    /// The observation that ended the episode, where `done` (elsewhere the same as `obs`): what a
    /// learner bootstraps from at a time limit.
    pub final_obs: Vec<[f32; OBS_DIM]>,
    pub reward: Vec<f32>,
    pub done: Vec<bool>,
    pub info: Vec<Info>,
}

pub struct CabinetEnv {
    pub scene: Arc<Scene<f32>>,
    pub task: TaskConfig,
    pub frames: TaskFrames,
    pub engine: Box<dyn Engine>,
    nominal: Params<f32>,
    pub params: Soa<Params<f32>>,
    reset_state: State<f32>,
    seed: u64,
    dt: f32,
    envs: usize,
    pub episode: Vec<u32>,
    pub step_in_episode: Vec<u32>,
    /// Position targets `[dof][env]`, integrated from the actions.
    targets: Vec<f32>,
    gripped: Vec<bool>,
    returns: Vec<f32>,
    handle_start: Vec<Vec3<f32>>,
    pub last_features: Vec<Features>,
    guard_seen: Vec<u32>,
    /// Non-finite actions replaced by zero (with `non_finite_actions = "zero"`).
    pub replaced_actions: u64,
    /// On a GPU the task runs in kernels beside the solver; the host mirrors above are then refreshed
    /// only when something on the host needs them (the demonstration).
    device: Option<super::gpu::DeviceTask>,
    mirrors_stale: bool,
    /// `episode` and `step_in_episode` lag the device after resident steps.
    bookkeeping_stale: bool,
    /// The DOFs the action components move, in order.
    action_dofs: Vec<usize>,
    /// The drives hold the policy's targets as poses: each arm joint's drive target is the policy's
    /// target plus the model's holding offset there ([`crate::physics::inverse::holding_offset`]), so
    /// that where the model's compensation leaves weight to the servos (a payload, a compensation gain
    /// off 1) the arm still stands where the policy put it, as it did in training. Off in training;
    /// the twin turns it on (so that its arm, and the real arm it commands, follow the policy as on the
    /// nominal robot). Nothing changes with the nominal model, whose offsets are zero. Host steps only:
    /// the twin runs on the CPU.
    pub holds_pose: bool,
}

/// The observation of environment `e` at step `step` of episode `episode` (`at`), with its sensor
/// noise (each environment's own counter-based stream).
fn noisy_observation(
    task: &TaskConfig,
    scene: &Scene<f32>,
    frames: &TaskFrames,
    seed: u64,
    (e, episode, step): (usize, u32, u32),
    s: &State<f32>,
    f: &Features,
) -> [f32; OBS_DIM] {
    let mut o = observe(task.preset, scene, frames, s, f);
    observation_noise(task.observation_noise, seed, e as u32, episode, step, &mut o);
    o
}

impl CabinetEnv {
    /// The control step (s).
    pub fn control_dt(&self) -> f32 {
        self.dt
    }

    /// `envs` environments of `task` on `model`.
    pub fn new(
        model: &ModelConfig,
        task: &TaskConfig,
        backend: BackendKind,
        adapter: AdapterKind,
        envs: usize,
        seed: u64,
    ) -> anyhow::Result<CabinetEnv> {
        let (scene, nominal) = model.build()?;
        let scene = Arc::new(scene);
        let frames = TaskFrames::new(&scene)?;
        let reset_state = State::at_rest(&scene.reset_configuration());
        let (physics_dt, substeps) = (model.physics.physics_dt() as f32, model.physics.substeps);
        let (engine, device): (Box<dyn Engine>, _) = match resolve(backend, adapter)? {
            None => (Box::new(CpuBatch::new(scene.clone(), &nominal, &reset_state, envs, physics_dt, substeps)), None),
            Some(ctx) => {
                let (batch, device) = super::gpu::DeviceTask::build(
                    ctx,
                    &scene,
                    task,
                    &frames,
                    &nominal,
                    &reset_state,
                    envs,
                    physics_dt,
                    substeps,
                    model.physics.control_dt as f32,
                    seed,
                )?;
                (Box::new(batch), Some(device))
            }
        };
        let first = features(&scene, &frames, &nominal, &reset_state);
        let scene_dofs = (scene.arm_dofs.clone(), frames.paper_dofs.clone());
        let mut env = CabinetEnv {
            scene,
            task: task.clone(),
            frames,
            engine,
            nominal,
            params: Soa::new(envs, &nominal),
            reset_state,
            seed,
            dt: model.physics.control_dt as f32,
            envs,
            episode: vec![0; envs],
            step_in_episode: vec![0; envs],
            targets: vec![0.0; MAX_DOFS * envs],
            gripped: vec![false; envs],
            returns: vec![0.0; envs],
            handle_start: vec![first.handle_point; envs],
            last_features: vec![first; envs],
            guard_seen: vec![0; envs],
            replaced_actions: 0,
            device,
            mirrors_stale: false,
            bookkeeping_stale: false,
            action_dofs: match task.preset {
                Preset::Released => scene_dofs.0,
                Preset::Paper => scene_dofs.1,
            },
            holds_pose: false,
        };
        env.reset_all()?;
        Ok(env)
    }

    /// What has crossed between the host and the GPU engine's device so far (`None` on the CPU
    /// engine, where nothing crosses).
    pub fn traffic(&self) -> Option<crate::backend::gpu::TrafficCount> {
        self.engine.as_gpu().map(|g| g.ctx.traffic.count())
    }

    pub fn envs(&self) -> usize {
        self.envs
    }

    pub fn action_dim(&self) -> usize {
        match self.task.preset {
            Preset::Released => 8,
            Preset::Paper => 6,
        }
    }

    pub fn describe(&self) -> String {
        self.engine.describe()
    }

    fn begin_episode(&mut self, e: usize) {
        let p = randomize(&self.scene, &self.nominal, &self.task.randomization, self.seed, e as u32, self.episode[e]);
        self.params.set(e, &p);
        for d in 0..MAX_DOFS {
            self.targets[d * self.envs + e] = self.reset_state.q_target[d];
        }
        self.step_in_episode[e] = 0;
        self.returns[e] = 0.0;
        self.gripped[e] = false;
        let f = features(&self.scene, &self.frames, &p, &self.reset_state);
        self.handle_start[e] = f.handle_point;
        self.last_features[e] = f;
    }

    fn observation(&self, e: usize, s: &State<f32>, f: &Features) -> [f32; OBS_DIM] {
        noisy_observation(&self.task, &self.scene, &self.frames, self.seed, (e, self.episode[e], self.step_in_episode[e]), s, f)
    }

    /// Starts every environment's first episode; returns the observations.
    pub fn reset_all(&mut self) -> anyhow::Result<Vec<[f32; OBS_DIM]>> {
        self.restart(&vec![0; self.envs])
    }

    /// Starts episode `episodes[e]` in every environment `e`, exactly as the automatic reset at the end of
    /// episode `episodes[e] - 1` would (same randomisation, same noise): a run resumed from a checkpoint
    /// taken at an episode boundary continues as the uninterrupted run would have.
    pub fn restart(&mut self, episodes: &[u32]) -> anyhow::Result<Vec<[f32; OBS_DIM]>> {
        anyhow::ensure!(
            episodes.len() == self.envs,
            "restart: {} episode numbers for {} environments",
            episodes.len(),
            self.envs
        );
        for e in 0..self.envs {
            self.episode[e] = episodes[e];
            self.begin_episode(e);
        }
        self.bookkeeping_stale = false;
        self.engine.set_params(&self.params)?;
        self.engine.reset(&vec![true; self.envs])?;
        self.push_targets()?;
        self.guard_seen = self.engine.guard_resets()?;
        if let Some(device) = &self.device {
            use super::gpu::*;
            let n = self.envs;
            let mut words = vec![0.0f32; TS_WORDS * n];
            for e in 0..n {
                words[TS_EPISODE * n + e] = self.episode[e] as f32;
                words[TS_GUARD_SEEN * n + e] = self.guard_seen[e] as f32;
                let f = &self.last_features[e];
                words[TS_GRIP_DIST * n + e] = (f.grasp_point - f.handle_point).length();
            }
            let gpu = self.engine.as_gpu().expect("the device task runs on the GPU engine");
            gpu.ctx.write(&device.task_state, 0, bytemuck::cast_slice(&words));
        }
        let s = self.reset_state;
        Ok((0..self.envs).map(|e| self.observation(e, &s, &self.last_features[e])).collect())
    }

    /// One control step of every environment with `actions` (`envs x action_dim`, row per environment).
    pub fn step(&mut self, actions: &[f32]) -> anyhow::Result<StepOutput> {
        let (n, k) = (self.envs, self.action_dim());
        anyhow::ensure!(
            actions.len() == n * k,
            "actions: {} values, expected {n} environments x {k} action components",
            actions.len()
        );
        let mut acts = actions.to_vec();
        for (i, a) in acts.iter_mut().enumerate() {
            if !a.is_finite() {
                match self.task.non_finite_actions {
                    NonFinite::Error => anyhow::bail!(
                        "actions: environment {} component {} is {a}; actions must be finite (or set task.non_finite_actions = \"zero\")",
                        i / k,
                        i % k
                    ),
                    NonFinite::Zero => {
                        *a = 0.0;
                        self.replaced_actions += 1;
                    }
                }
            }
        }
        if self.device.is_some() {
            return self.step_on_device(&acts);
        }
        // The noise of each environment is its own counter-based stream, so drawing it in parallel
        // changes no number (twelve uniforms per normal make it a good part of the task's step).
        let mut noisy = acts.clone();
        noisy.par_chunks_mut(k).enumerate().for_each(|(e, a)| {
            let mut noise = vec![0.0f32; k];
            action_noise(&self.task.randomization, self.seed, e as u32, self.episode[e], self.step_in_episode[e], &mut noise);
            a.iter_mut().zip(noise.iter()).for_each(|(a, w)| *a += w);
        });
        for e in 0..n {
            self.apply(e, &noisy[e * k..(e + 1) * k]);
        }
        self.push_targets()?;
        self.engine.step()?;
        let state = self.engine.read_state()?;
        let guard = self.engine.guard_resets()?;

        let results: Vec<_> = (0..n)
            .into_par_iter()
            .map(|e| {
                let s = state.get(e);
                let p = self.params.get(e);
                let f = features(&self.scene, &self.frames, &p, &s);
                let r = reward(&self.task.reward, &f, &acts[e * k..(e + 1) * k]).total;
                let a = abstract_state(&self.task.abstract_state, &s, f.opening_rate);
                // The observation at the step this one ends (the episode's counter moves on below).
                let at = (e, self.episode[e], self.step_in_episode[e] + 1);
                let o = noisy_observation(&self.task, &self.scene, &self.frames, self.seed, at, &s, &f);
                (s, f, r, a, o)
            })
            .collect();
        let mut out = StepOutput {
            obs: Vec::with_capacity(n),
            final_obs: Vec::with_capacity(n),
            reward: Vec::with_capacity(n),
            done: vec![false; n],
            info: Vec::with_capacity(n),
        };
        let mut mask = vec![false; n];
        for (e, (s, f, r, a, mut obs)) in results.into_iter().enumerate() {
            self.step_in_episode[e] += 1;
            self.returns[e] += r;
            let failed = guard[e] != self.guard_seen[e];
            self.guard_seen[e] = guard[e];
            let mut info = Info {
                opening: f.opening,
                abstract_state: a,
                wrench: [s.contact_wrench[0], s.contact_wrench[1], s.contact_wrench[2]],
                estimated_wrench: [s.estimated_wrench[0], s.estimated_wrench[1], s.estimated_wrench[2]],
                episode_end: None,
            };
            self.last_features[e] = f;
            out.final_obs.push(obs);
            if failed || self.step_in_episode[e] as usize >= self.task.episode_steps {
                info.episode_end = Some(EpisodeStats {
                    env: e,
                    episode: self.episode[e],
                    episode_return: self.returns[e],
                    opening: f.opening,
                    success: !failed && f.opening as f64 >= self.task.success_opening,
                    solver_failure: failed,
                });
                out.done[e] = true;
                mask[e] = true;
                self.episode[e] += 1;
                self.begin_episode(e);
                let rs = self.reset_state;
                obs = self.observation(e, &rs, &self.last_features[e]);
            }
            out.obs.push(obs);
            out.reward.push(r);
            out.info.push(info);
        }
        if mask.iter().any(|m| *m) {
            self.engine.set_params(&self.params)?;
            self.engine.reset(&mask)?;
            self.push_targets()?;
        }
        Ok(out)
    }

    fn step_on_device(&mut self, acts: &[f32]) -> anyhow::Result<StepOutput> {
        use super::gpu::*;
        self.sync_bookkeeping()?;
        let n = self.envs;
        let device = self.device.as_ref().unwrap();
        let gpu = self.engine.as_gpu().expect("the device task runs on the GPU engine");
        gpu.ctx.write(&device.actions, 0, bytemuck::cast_slice(acts));
        gpu.run_sequence(&["apply_actions", "control_step", "task_observe"]);
        let o = gpu.ctx.read(&device.outputs)?;
        let w = |word: usize, e: usize| o[word * n + e];
        let mut out = StepOutput {
            obs: Vec::with_capacity(n),
            final_obs: Vec::with_capacity(n),
            reward: Vec::with_capacity(n),
            done: vec![false; n],
            info: Vec::with_capacity(n),
        };
        for e in 0..n {
            let mut obs = [0.0f32; OBS_DIM];
            for (i, v) in obs.iter_mut().enumerate() {
                *v = w(O_OBS + i, e);
            }
            let abstract_state = match w(O_STATE, e) as u32 {
                0 => AbstractState::NotGrasping,
                1 => AbstractState::Grasping,
                _ => AbstractState::PullingBack,
            };
            let done = w(O_DONE, e) != 0.0;
            out.final_obs.push(if done { std::array::from_fn(|i| w(O_FINAL_OBS + i, e)) } else { obs });
            let episode_end = done.then(|| EpisodeStats {
                env: e,
                episode: w(O_END_EPISODE, e) as u32,
                episode_return: w(O_END_RETURN, e),
                opening: w(O_END_OPENING, e),
                success: w(O_SUCCESS, e) != 0.0,
                solver_failure: w(O_FAILURE, e) != 0.0,
            });
            self.step_in_episode[e] += 1;
            if done {
                self.episode[e] += 1;
                self.step_in_episode[e] = 0;
            }
            out.done[e] = done;
            out.obs.push(obs);
            out.reward.push(w(O_REWARD, e));
            out.info.push(Info {
                opening: w(O_OPENING, e),
                abstract_state,
                wrench: [w(O_WRENCH, e), w(O_WRENCH + 1, e), w(O_WRENCH + 2, e)],
                estimated_wrench: [w(O_EST, e), w(O_EST + 1, e), w(O_EST + 2, e)],
                episode_end,
            });
        }
        self.mirrors_stale = true;
        Ok(out)
    }

    /// One control step on the GPU engine whose actions come from, and whose outputs go to, buffers
    /// that another user of the same device owns (the device-resident training loop): `actions` holds
    /// `envs x action_dim` floats, a row per environment, at the given byte offset, and `outputs`
    /// receives the task's output words (`task::gpu::O_*`, `[word][env]`). Both are copied on the
    /// device within the step's one submission; nothing crosses to the host. The actions are not
    /// checked for finiteness here (that needs them on the host): `task.non_finite_actions` applies to
    /// [`CabinetEnv::step`] only. The host's episode numbers and step counts go stale until
    /// [`CabinetEnv::sync_bookkeeping`].
    pub fn step_resident(&mut self, actions: (&wgpu::Buffer, u64), outputs: (&wgpu::Buffer, u64)) -> anyhow::Result<()> {
        use super::gpu::O_WORDS;
        use crate::backend::gpu::batch::BufferCopy;
        let (n, k) = (self.envs, self.action_dim());
        let device = self.device.as_ref().ok_or_else(|| anyhow::anyhow!("step_resident needs the GPU engine (--backend gpu)"))?;
        let gpu = self.engine.as_gpu().expect("the device task runs on the GPU engine");
        let (action_bytes, output_bytes) = ((n * k * 4) as u64, (n * O_WORDS * 4) as u64);
        for (what, (buffer, offset), bytes) in [("actions", actions, action_bytes), ("outputs", outputs, output_bytes)] {
            anyhow::ensure!(
                offset % 4 == 0 && offset + bytes <= buffer.size(),
                "step_resident: the {what} buffer holds {} bytes from offset {offset}; the step needs {bytes}",
                buffer.size().saturating_sub(offset)
            );
        }
        let copy_in =
            BufferCopy { from: actions.0, from_offset: actions.1, to: &device.actions, to_offset: 0, bytes: action_bytes };
        let copy_out =
            BufferCopy { from: &device.outputs, from_offset: 0, to: outputs.0, to_offset: outputs.1, bytes: output_bytes };
        gpu.run_sequence_with(&[copy_in], &["apply_actions", "control_step", "task_observe"], &[copy_out]);
        self.mirrors_stale = true;
        self.bookkeeping_stale = true;
        Ok(())
    }

    /// Reads the episode numbers and steps within the episode back from the device after
    /// [`CabinetEnv::step_resident`] (one read-back; nothing to do otherwise).
    pub fn sync_bookkeeping(&mut self) -> anyhow::Result<()> {
        use super::gpu::{TS_EPISODE, TS_STEP};
        if !self.bookkeeping_stale {
            return Ok(());
        }
        let device = self.device.as_ref().expect("bookkeeping goes stale only on the GPU engine");
        let gpu = self.engine.as_gpu().expect("the device task runs on the GPU engine");
        let words = gpu.ctx.read(&device.task_state)?;
        let n = self.envs;
        for e in 0..n {
            self.episode[e] = words[TS_EPISODE * n + e] as u32;
            self.step_in_episode[e] = words[TS_STEP * n + e] as u32;
        }
        self.bookkeeping_stale = false;
        Ok(())
    }

    /// Every environment's state and parameters as they are now (read back from a GPU), for a view of
    /// the batch.
    pub fn snapshot(&mut self) -> anyhow::Result<(Soa<State<f32>>, &Soa<Params<f32>>)> {
        let state = self.engine.read_state()?;
        if self.mirrors_stale {
            self.refresh_mirrors_from(&state)?;
        }
        Ok((state, &self.params))
    }

    /// Brings the host mirrors (targets, parameters, features, handle start) up to date with the device.
    fn refresh_mirrors(&mut self) -> anyhow::Result<()> {
        if !self.mirrors_stale {
            return Ok(());
        }
        let state = self.engine.read_state()?;
        self.refresh_mirrors_from(&state)
    }

    fn refresh_mirrors_from(&mut self, state: &Soa<State<f32>>) -> anyhow::Result<()> {
        let gpu = self.engine.as_gpu().expect("mirrors go stale only on the GPU engine");
        self.params = gpu.read_params()?;
        for e in 0..self.envs {
            let s = state.get(e);
            let p = self.params.get(e);
            for d in 0..MAX_DOFS {
                self.targets[d * self.envs + e] = s.q_target[d];
            }
            self.last_features[e] = features(&self.scene, &self.frames, &p, &s);
            self.handle_start[e] = features(&self.scene, &self.frames, &p, &self.reset_state).handle_point;
        }
        self.mirrors_stale = false;
        Ok(())
    }

    /// Starts environment `e`'s episode over in the world its parameters now describe (after a
    /// correction of the twin), from the arm pose `arm` (rad, arm order: where the real arm is, at
    /// rest) or, without it, from where the simulated arm is: the drawer is closed again, the gripper
    /// opens, the contacts let go, and the episode's clock, return and handle start restart, so that the
    /// policy plans anew. Returns the new observation.
    pub fn replan(&mut self, e: usize, arm: Option<&[f32]>) -> anyhow::Result<[f32; OBS_DIM]> {
        anyhow::ensure!(self.device.is_none(), "replan: the twin runs on the CPU engine");
        anyhow::ensure!(e < self.envs, "replan: environment {e} of {}", self.envs);
        self.engine.set_params(&self.params)?;
        let mut all = self.engine.read_state()?;
        let mut s = all.get(e);
        if let Some(q) = arm {
            anyhow::ensure!(
                q.len() == self.scene.arm_dofs.len(),
                "replan: {} arm angles for {} joints",
                q.len(),
                self.scene.arm_dofs.len()
            );
            for (i, &d) in self.scene.arm_dofs.iter().enumerate() {
                s.q[d] = q[i];
                s.qd[d] = 0.0;
                s.qd_filtered[d] = 0.0;
                s.integral[d] = 0.0;
                s.q_target[d] = q[i];
                s.history.iter_mut().for_each(|h| h[d] = q[i]);
                self.targets[d * self.envs + e] = q[i];
            }
        }
        let drawer = self.scene.drawer_dof;
        s.q[drawer] = self.reset_state.q[drawer];
        s.qd[drawer] = 0.0;
        s.qd_filtered[drawer] = 0.0;
        s.spring = self.reset_state.spring;
        all.set(e, &s);
        self.engine.write_state(&all)?;
        self.gripped[e] = false;
        let g = &self.scene.tree.dofs[self.scene.gripper_dof];
        self.targets[self.scene.gripper_dof * self.envs + e] = g.upper;
        self.push_targets()?;
        self.step_in_episode[e] = 0;
        self.returns[e] = 0.0;
        let p = self.params.get(e);
        self.handle_start[e] = features(&self.scene, &self.frames, &p, &self.reset_state).handle_point;
        let f = features(&self.scene, &self.frames, &p, &s);
        self.last_features[e] = f;
        Ok(self.observation(e, &s, &f))
    }

    /// Sends the position targets to the engine: the policy's own, or with [`CabinetEnv::holds_pose`]
    /// the commands that hold them.
    fn push_targets(&mut self) -> anyhow::Result<()> {
        if !self.holds_pose {
            return self.engine.set_targets(&self.targets);
        }
        let n = self.envs;
        let mut held = self.targets.clone();
        for e in 0..n {
            let pose: Vec<f32> = (0..MAX_DOFS).map(|d| self.targets[d * n + e]).collect();
            let offset = crate::physics::inverse::holding_offset(&self.scene, &self.params.get(e), &pose);
            for &d in &self.scene.arm_dofs {
                if offset[d] != 0.0 {
                    held[d * n + e] += offset[d];
                }
            }
        }
        self.engine.set_targets(&held)
    }

    /// Integrates one environment's action onto its position targets (the released code's mapping).
    fn apply(&mut self, e: usize, a: &[f32]) {
        let (n, scale) = (self.envs, self.dt * self.task.action_speed as f32);
        for i in 0..self.action_dofs.len() {
            let d = self.action_dofs[i];
            let dof = &self.scene.tree.dofs[d];
            let t = &mut self.targets[d * n + e];
            *t = (*t + scale * a[i].clamp(-1.0, 1.0)).clamp(dof.lower, dof.upper);
        }
        let g = &self.scene.tree.dofs[self.scene.gripper_dof];
        let open_fraction = match self.task.preset {
            Preset::Released => 0.5 * (a[7].clamp(-1.0, 1.0) + 1.0),
            Preset::Paper => {
                let f = &self.last_features[e];
                if (f.grasp_point - f.handle_point).length() < self.task.auto_grip_distance as f32 {
                    self.gripped[e] = true;
                }
                if self.gripped[e] {
                    0.0
                } else {
                    1.0
                }
            }
        };
        self.targets[self.scene.gripper_dof * n + e] = g.lower + open_fraction * (g.upper - g.lower);
    }

    /// The scripted demonstration's actions for every environment at their current step.
    pub fn demo_actions(&mut self) -> anyhow::Result<Vec<f32>> {
        self.demo_actions_believing(&vec![Vec3::new(0.0, 0.0, 0.0); self.envs])
    }

    /// The demonstration of an operator who believes each environment's handle stands `handle_error[e]`
    /// (world frame, m) from where it truly is: its waypoints move, the world does not. The Twin-Net's
    /// dataset uses it to show what touching the cabinet early, or closing on air, feels like.
    pub fn demo_actions_believing(&mut self, handle_error: &[Vec3<f32>]) -> anyhow::Result<Vec<f32>> {
        anyhow::ensure!(
            handle_error.len() == self.envs,
            "demo: {} handle errors for {} environments",
            handle_error.len(),
            self.envs
        );
        self.refresh_mirrors()?;
        let k = self.action_dim();
        let mut out = vec![0.0f32; self.envs * k];
        out.par_chunks_mut(k).enumerate().for_each(|(e, a)| {
            let p = self.params.get(e);
            let roots: [Transform<f32>; 2] = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
            let q_target: Vec<f32> = (0..MAX_DOFS).map(|d| self.targets[d * self.envs + e]).collect();
            let mut believed = self.last_features[e];
            believed.handle_point += handle_error[e];
            demo_action(
                &self.scene,
                &self.task,
                &roots,
                &q_target,
                &believed,
                self.handle_start[e] + handle_error[e],
                self.step_in_episode[e] as usize,
                self.dt,
                a,
            );
        });
        Ok(out)
    }
}

/// One environment's present on the CPU engine: the solver's state and parameters and the task's
/// bookkeeping, all that [`CabinetEnv::load_envs`] needs to bring the environment back to this instant.
#[derive(Clone, Copy, Debug)]
pub struct EnvSnapshot {
    pub state: State<f32>,
    pub params: Params<f32>,
    pub episode: u32,
    pub step_in_episode: u32,
    pub episode_return: f32,
    pub gripped: bool,
    /// The drives' position targets (the integrated actions), per DOF.
    pub targets: [f32; MAX_DOFS],
    /// Where the handle stood when the episode began (the demonstration plans from it).
    pub handle_start: [f32; 3],
}

// Hooks for the Python bindings: masked resets, state save and restore, per-environment parameters.
impl CabinetEnv {
    /// Starts episode `n` in each listed environment `(e, n)`, as [`CabinetEnv::restart`] does for all
    /// (the same randomisation and noise as the automatic reset into episode `n`), and leaves the
    /// others where they are. Returns the listed environments' first observations, in order.
    pub fn restart_some(&mut self, which: &[(usize, u32)]) -> anyhow::Result<Vec<[f32; OBS_DIM]>> {
        self.sync_bookkeeping()?;
        // On a GPU the device's parameters and targets of the other environments must survive the
        // host's writes below.
        self.refresh_mirrors()?;
        let mut mask = vec![false; self.envs];
        for &(e, n) in which {
            anyhow::ensure!(e < self.envs, "restart: environment {e} of {}", self.envs);
            mask[e] = true;
            self.episode[e] = n;
            self.begin_episode(e);
        }
        self.engine.set_params(&self.params)?;
        self.engine.reset(&mask)?;
        self.push_targets()?;
        let guard = self.engine.guard_resets()?;
        for &(e, _) in which {
            self.guard_seen[e] = guard[e];
        }
        if let Some(device) = &self.device {
            use super::gpu::*;
            let n = self.envs;
            let gpu = self.engine.as_gpu().expect("the device task runs on the GPU engine");
            let mut words = gpu.ctx.read(&device.task_state)?;
            for &(e, _) in which {
                for w in 0..TS_WORDS {
                    words[w * n + e] = 0.0;
                }
                words[TS_EPISODE * n + e] = self.episode[e] as f32;
                words[TS_GUARD_SEEN * n + e] = self.guard_seen[e] as f32;
                let f = &self.last_features[e];
                words[TS_GRIP_DIST * n + e] = (f.grasp_point - f.handle_point).length();
            }
            gpu.ctx.write(&device.task_state, 0, bytemuck::cast_slice(&words));
        }
        let s = self.reset_state;
        Ok(which.iter().map(|&(e, _)| self.observation(e, &s, &self.last_features[e])).collect())
    }

    /// Every environment's present (the CPU engine; the GPU engine keeps the task's bookkeeping on the
    /// device).
    pub fn save_envs(&mut self) -> anyhow::Result<Vec<EnvSnapshot>> {
        anyhow::ensure!(self.device.is_none(), "get_state: the state is read from the CPU engine (backend \"cpu\")");
        let state = self.engine.read_state()?;
        Ok((0..self.envs)
            .map(|e| {
                let h = self.handle_start[e];
                EnvSnapshot {
                    state: state.get(e),
                    params: self.params.get(e),
                    episode: self.episode[e],
                    step_in_episode: self.step_in_episode[e],
                    episode_return: self.returns[e],
                    gripped: self.gripped[e],
                    targets: std::array::from_fn(|d| self.targets[d * self.envs + e]),
                    handle_start: [h.x, h.y, h.z],
                }
            })
            .collect())
    }

    /// Puts each listed environment back where its snapshot found it; returns their observations (those
    /// the step into the snapshot returned: the sensor noise is keyed by episode and step).
    pub fn load_envs(&mut self, which: &[(usize, EnvSnapshot)]) -> anyhow::Result<Vec<[f32; OBS_DIM]>> {
        anyhow::ensure!(self.device.is_none(), "set_state: the state is written on the CPU engine (backend \"cpu\")");
        let mut state = self.engine.read_state()?;
        for (e, snap) in which {
            let e = *e;
            anyhow::ensure!(e < self.envs, "set_state: environment {e} of {}", self.envs);
            state.set(e, &snap.state);
            self.params.set(e, &snap.params);
            self.episode[e] = snap.episode;
            self.step_in_episode[e] = snap.step_in_episode;
            self.returns[e] = snap.episode_return;
            self.gripped[e] = snap.gripped;
            for d in 0..MAX_DOFS {
                self.targets[d * self.envs + e] = snap.targets[d];
            }
            self.handle_start[e] = Vec3::new(snap.handle_start[0], snap.handle_start[1], snap.handle_start[2]);
            self.last_features[e] = features(&self.scene, &self.frames, &snap.params, &snap.state);
        }
        self.engine.set_params(&self.params)?;
        self.engine.write_state(&state)?;
        self.push_targets()?;
        Ok(which.iter().map(|(e, snap)| self.observation(*e, &snap.state, &self.last_features[*e])).collect())
    }

    /// Replaces the physical parameters of each listed environment from now until its episode ends
    /// (the next episode draws its own from the randomisation table).
    pub fn set_env_params(&mut self, which: &[(usize, Params<f32>)]) -> anyhow::Result<()> {
        self.refresh_mirrors()?;
        for (e, p) in which {
            anyhow::ensure!(*e < self.envs, "set_params: environment {e} of {}", self.envs);
            self.params.set(*e, p);
        }
        self.engine.set_params(&self.params)?;
        if self.device.is_none() {
            let state = self.engine.read_state()?;
            for (e, p) in which {
                self.last_features[*e] = features(&self.scene, &self.frames, p, &state.get(*e));
            }
        }
        Ok(())
    }

    /// Every environment's physical parameters as the engine uses them now.
    pub fn env_params(&mut self) -> anyhow::Result<&Soa<Params<f32>>> {
        self.refresh_mirrors()?;
        Ok(&self.params)
    }
}
