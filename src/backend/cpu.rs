//! The CPU engine: N environments in structure-of-arrays buffers, stepped in parallel with rayon, each
//! environment by the reference solver in `physics`.

use super::layout::Soa;
use crate::physics::{control_step, Params, Scene, State, StepError};
use rayon::prelude::*;
use std::sync::Arc;

pub struct CpuBatch {
    pub scene: Arc<Scene<f32>>,
    pub physics_dt: f32,
    pub substeps: usize,
    pub state: Soa<State<f32>>,
    pub params: Soa<Params<f32>>,
    /// The first solver failure of each environment since it was last set; a failed environment is not
    /// stepped again until its state is replaced.
    pub failed: Vec<Option<StepError>>,
}

impl CpuBatch {
    pub fn new(
        scene: Arc<Scene<f32>>,
        params: &Params<f32>,
        initial: &State<f32>,
        envs: usize,
        physics_dt: f32,
        substeps: usize,
    ) -> CpuBatch {
        CpuBatch {
            scene,
            physics_dt,
            substeps,
            state: Soa::new(envs, initial),
            params: Soa::new(envs, params),
            failed: vec![None; envs],
        }
    }

    pub fn envs(&self) -> usize {
        self.state.envs()
    }

    pub fn set_state(&mut self, e: usize, s: &State<f32>) {
        self.state.set(e, s);
        self.failed[e] = None;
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
        self.failed.par_iter_mut().enumerate().with_min_len(8).for_each(|(e, failed)| {
            if failed.is_some() {
                return;
            }
            // SAFETY: this closure is the only one that sees environment `e`.
            let mut s = unsafe { state.get(e) };
            act(e, &mut s);
            let p = params.get(e);
            if let Err(err) = control_step(scene, &p, &mut s, h, substeps) {
                *failed = Some(err);
            }
            unsafe { state.set(e, &s) };
        });
    }
}
