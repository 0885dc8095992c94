//! Batched engines over many environments behind one trait: `cpu` steps the reference solver with
//! rayon, `gpu` runs the same solver as WGSL compute shaders through wgpu. Both keep their state in the
//! structure-of-arrays layout of `layout` (`[word][env]`).

pub mod cpu;
pub mod gpu;
pub mod layout;
pub mod random;

use crate::physics::{Params, Scene, State};
use layout::Soa;
use std::sync::Arc;

/// N environments of one scene, stepped together.
pub trait Engine: Send + Sync {
    /// Which engine and device, for reports.
    fn describe(&self) -> String;
    fn envs(&self) -> usize;
    /// Position targets of every environment, laid out as the state's `q_target` words: `[dof][env]`
    /// for `dof < MAX_DOFS`.
    fn set_targets(&mut self, targets: &[f32]) -> anyhow::Result<()>;
    fn set_params(&mut self, params: &Soa<Params<f32>>) -> anyhow::Result<()>;
    /// One control step of every environment. An environment whose solver fails is put back to the
    /// reset state and counted (see [`Engine::guard_resets`]).
    fn step(&mut self) -> anyhow::Result<()>;
    /// State words `first..first + count` of every environment, `[word][env]`.
    fn read_words(&mut self, first: usize, count: usize) -> anyhow::Result<Vec<f32>>;
    fn read_state(&mut self) -> anyhow::Result<Soa<State<f32>>>;
    fn write_state(&mut self, state: &Soa<State<f32>>) -> anyhow::Result<()>;
    /// Puts the environments where `mask` is true back to the reset state.
    fn reset(&mut self, mask: &[bool]) -> anyhow::Result<()>;
    /// How many times the guard has reset each environment after a solver failure.
    fn guard_resets(&mut self) -> anyhow::Result<Vec<u32>>;
    /// The GPU engine behind this trait object, for callers that add their own kernels.
    fn as_gpu(&self) -> Option<&gpu::GpuBatch> {
        None
    }
    /// Waits until all submitted work has finished (for timing).
    fn finish(&mut self) -> anyhow::Result<()> {
        Ok(())
    }
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendKind {
    Cpu,
    Gpu,
    /// A hardware GPU if there is one, else the CPU (never a software adapter unless asked).
    Auto,
}

/// `--adapter` for the GPU backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AdapterKind {
    Hardware,
    /// A software adapter (Mesa's lavapipe), on purpose.
    Software,
}

/// Everything an engine is built from.
pub struct EngineSpec<'a> {
    pub scene: Arc<Scene<f32>>,
    pub params: &'a Params<f32>,
    pub reset_state: &'a State<f32>,
    pub envs: usize,
    pub physics_dt: f32,
    pub substeps: usize,
}

impl<'a> EngineSpec<'a> {
    /// The rates from the solver's configuration.
    pub fn new(
        scene: Arc<Scene<f32>>,
        params: &'a Params<f32>,
        reset_state: &'a State<f32>,
        envs: usize,
        solver: &crate::physics::SolverConfig,
    ) -> EngineSpec<'a> {
        EngineSpec { scene, params, reset_state, envs, physics_dt: solver.physics_dt() as f32, substeps: solver.substeps }
    }
}

/// Which device `--backend` and `--adapter` select: `None` for the CPU, else the GPU context.
pub fn resolve(kind: BackendKind, adapter: AdapterKind) -> anyhow::Result<Option<Arc<gpu::GpuContext>>> {
    let choice = match adapter {
        AdapterKind::Hardware => gpu::AdapterChoice::Hardware,
        AdapterKind::Software => gpu::AdapterChoice::Software,
    };
    Ok(match (kind, adapter) {
        (BackendKind::Cpu, _) => None,
        (BackendKind::Gpu, _) | (BackendKind::Auto, AdapterKind::Software) => Some(gpu::GpuContext::new(choice)?),
        (BackendKind::Auto, AdapterKind::Hardware) => gpu::GpuContext::hardware_if_any(),
    })
}

pub fn create(kind: BackendKind, adapter: AdapterKind, spec: EngineSpec) -> anyhow::Result<Box<dyn Engine>> {
    Ok(match resolve(kind, adapter)? {
        None => Box::new(cpu::CpuBatch::new(
            spec.scene.clone(),
            spec.params,
            spec.reset_state,
            spec.envs,
            spec.physics_dt,
            spec.substeps,
        )),
        Some(ctx) => Box::new(gpu::GpuBatch::new(
            ctx,
            &spec.scene,
            spec.params,
            spec.reset_state,
            spec.envs,
            spec.physics_dt,
            spec.substeps,
        )?),
    })
}
