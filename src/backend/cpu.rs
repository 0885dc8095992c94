//! The CPU engine: N environments in structure-of-arrays buffers, stepped in parallel with rayon, each
//! environment by the reference solver in `physics`.

use super::layout::Soa;
use super::Engine;
use crate::physics::{control_step, Params, Scene, State, StepError};
use rayon::prelude::*;
use std::sync::Arc;

pub struct CpuBatch {
    pub scene: Arc<Scene<f32>>,
    pub physics_dt: f32,
    pub substeps: usize,
    pub state: Soa<State<f32>>,
    pub params: Soa<Params<f32>>,
    /// The state an environment is put back to by `reset` and by the guard.
    pub reset_state: State<f32>,
    /// The last solver failure of each environment (kept after the guard reset it), and the count.
    pub failed: Vec<Option<StepError>>,
    pub guard_resets: Vec<u32>,
}

impl CpuBatch {
    pub fn new(
        scene: Arc<Scene<f32>>,
        params: &Params<f32>,
        reset_state: &State<f32>,
        envs: usize,
        physics_dt: f32,
        substeps: usize,
    ) -> CpuBatch {
        CpuBatch {
            scene,
            physics_dt,
            substeps,
            state: Soa::new(envs, reset_state),
            params: Soa::new(envs, params),
            reset_state: *reset_state,
            failed: vec![None; envs],
            guard_resets: vec![0; envs],
        }
    }

    pub fn envs(&self) -> usize {
        self.state.envs()
    }

    pub fn set_state(&mut self, e: usize, s: &State<f32>) {
        self.state.set(e, s);
    }

    /// One control step of every environment.
    pub fn step(&mut self) {
        self.step_with(|_, _| {});
    }

    /// One control step of every environment, calling `act(env, state)` first on the environment's own
    /// thread (to write its targets) so that no separate pass over the buffers is needed.
    pub fn step_with(&mut self, act: impl Fn(usize, &mut State<f32>) + Sync) {
        let scene = &*self.scene;
        let (h, substeps) = (self.physics_dt, self.substeps);
        let state = self.state.shared();
        let params = &self.params;
        let reset = &self.reset_state;
        self.failed.par_iter_mut().zip(self.guard_resets.par_iter_mut()).enumerate().with_min_len(8).for_each(
            |(e, (failed, resets))| {
                // SAFETY: this closure is the only one that sees environment `e`.
                let mut s = unsafe { state.get(e) };
                act(e, &mut s);
                let p = params.get(e);
                if let Err(err) = control_step(scene, &p, &mut s, h, substeps) {
                    *failed = Some(err);
                    *resets += 1;
                    s = *reset;
                }
                unsafe { state.set(e, &s) };
            },
        );
    }
}

impl Engine for CpuBatch {
    fn describe(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }
    fn envs(&self) -> usize {
        self.state.envs()
    }
    fn set_targets(&mut self, targets: &[f32]) -> anyhow::Result<()> {
        let first = std::mem::offset_of!(State<f32>, q_target) / 4;
        let n = self.envs();
        anyhow::ensure!(
            targets.len() == crate::physics::tree::MAX_DOFS * n,
            "targets: {} values for {n} environments",
            targets.len()
        );
        self.state.words_mut()[first * n..first * n + targets.len()].copy_from_slice(targets);
        Ok(())
    }
    fn set_params(&mut self, params: &Soa<Params<f32>>) -> anyhow::Result<()> {
        anyhow::ensure!(
            params.envs() == self.envs(),
            "parameters for {} environments, the engine has {}",
            params.envs(),
            self.envs()
        );
        self.params = Soa::from_words(params.envs(), params.words().to_vec());
        Ok(())
    }
    fn step(&mut self) -> anyhow::Result<()> {
        CpuBatch::step(self);
        Ok(())
    }
    fn read_words(&mut self, first: usize, count: usize) -> anyhow::Result<Vec<f32>> {
        let n = self.envs();
        Ok(self.state.words()[first * n..(first + count) * n].to_vec())
    }
    fn read_state(&mut self) -> anyhow::Result<Soa<State<f32>>> {
        Ok(Soa::from_words(self.envs(), self.state.words().to_vec()))
    }
    fn write_state(&mut self, state: &Soa<State<f32>>) -> anyhow::Result<()> {
        anyhow::ensure!(state.envs() == self.envs(), "a state of {} environments, the engine has {}", state.envs(), self.envs());
        self.state = Soa::from_words(state.envs(), state.words().to_vec());
        Ok(())
    }
    fn reset(&mut self, mask: &[bool]) -> anyhow::Result<()> {
        anyhow::ensure!(mask.len() == self.envs(), "reset mask of {} for {} environments", mask.len(), self.envs());
        let r = self.reset_state;
        for (e, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
            self.state.set(e, &r);
            self.failed[e] = None;
        }
        Ok(())
    }
    fn guard_resets(&mut self) -> anyhow::Result<Vec<u32>> {
        Ok(self.guard_resets.clone())
    }
}
