//! N environments on the GPU: state and parameters in structure-of-arrays storage buffers, one thread
//! per environment, one control step (every physics substep) per queue submission. Nothing is read back
//! unless the caller asks.

use super::context::{GpuContext, GpuError};
use super::prelude::{prelude, WORKGROUP_SIZE};
use super::shaders;
use crate::backend::layout::Soa;
use crate::backend::Engine;
use crate::physics::tree::MAX_DOFS;
use crate::physics::{Params, Scene, State, StepError};
use std::sync::Arc;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Control {
    n_envs: u32,
    substeps: u32,
    physics_dt: f32,
    pad: u32,
}

/// More WGSL on top of the solver (the task's kernels), with its storage buffers bound at 7, 8, ... and
/// the entry points to build pipelines for.
pub struct Extension {
    pub source: String,
    pub buffers: Vec<wgpu::Buffer>,
    pub entries: Vec<&'static str>,
}

/// A copy of `bytes` from one device buffer to another (offsets in bytes, multiples of 4).
#[derive(Clone, Copy, Debug)]
pub struct BufferCopy<'a> {
    pub from: &'a wgpu::Buffer,
    pub from_offset: u64,
    pub to: &'a wgpu::Buffer,
    pub to_offset: u64,
    pub bytes: u64,
}

pub struct GpuBatch {
    pub ctx: Arc<GpuContext>,
    envs: usize,
    step_pipeline: wgpu::ComputePipeline,
    reset_pipeline: wgpu::ComputePipeline,
    extra_pipelines: Vec<(&'static str, wgpu::ComputePipeline)>,
    bind: wgpu::BindGroup,
    state: wgpu::Buffer,
    params: wgpu::Buffer,
    status: wgpu::Buffer,
    mask: wgpu::Buffer,
    guard: wgpu::Buffer,
}

/// The whole solver shader for a scene: the generated prelude, then every stage.
pub fn solver_source(scene: &Scene<f32>) -> String {
    [
        prelude(scene).as_str(),
        shaders::MATH,
        shaders::COLLISION,
        shaders::KINEMATICS,
        shaders::DYNAMICS,
        shaders::DRIVES,
        shaders::CONTACTS,
        shaders::SENSING,
        shaders::INTEGRATION,
        shaders::STEP,
    ]
    .join("\n")
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

impl GpuBatch {
    pub fn new(
        ctx: Arc<GpuContext>,
        scene: &Scene<f32>,
        params: &Params<f32>,
        reset_state: &State<f32>,
        envs: usize,
        physics_dt: f32,
        substeps: usize,
    ) -> Result<GpuBatch, GpuError> {
        GpuBatch::with_extension(ctx, scene, params, reset_state, envs, physics_dt, substeps, None)
    }

    #[allow(clippy::too_many_arguments)]
    pub fn with_extension(
        ctx: Arc<GpuContext>,
        scene: &Scene<f32>,
        params: &Params<f32>,
        reset_state: &State<f32>,
        envs: usize,
        physics_dt: f32,
        substeps: usize,
        extension: Option<Extension>,
    ) -> Result<GpuBatch, GpuError> {
        let limits = ctx.device.limits();
        let limit = (limits.max_storage_buffer_binding_size as u64).min(limits.max_buffer_size);
        for (what, words) in [("state", Soa::<State<f32>>::WORDS), ("parameters", Soa::<Params<f32>>::WORDS)] {
            let needed = (words * envs * 4) as u64;
            if needed > limit {
                return Err(GpuError::BufferLimit {
                    what: format!("the {what} of {envs} environments"),
                    needed,
                    limit,
                    adapter: ctx.info.name.clone(),
                });
            }
        }
        let mut source = solver_source(scene);
        if let Some(x) = &extension {
            source = format!("{source}\n{}", x.source);
        }
        let module = ctx.shader("simtwin solver", &source)?;
        use wgpu::BufferBindingType::{Storage, Uniform};
        let mut layout_entries = vec![
            entry(0, Storage { read_only: false }),
            entry(1, Storage { read_only: false }),
            entry(2, Uniform),
            entry(3, Storage { read_only: false }),
            entry(4, Storage { read_only: true }),
            entry(5, Storage { read_only: true }),
            entry(6, Storage { read_only: false }),
        ];
        let extra_buffers = extension.as_ref().map_or(0, |x| x.buffers.len());
        for k in 0..extra_buffers {
            layout_entries.push(entry(7 + k as u32, Storage { read_only: false }));
        }
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("solver"), entries: &layout_entries });
        let pipeline_layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("solver"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |name: &str| {
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(name),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        // Pipeline errors (a binding that does not match the layout) come back as errors, not panics.
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (step_pipeline, reset_pipeline) = (pipeline("control_step"), pipeline("reset_masked"));
        let extra_pipelines: Vec<_> =
            extension.as_ref().map_or(Vec::new(), |x| x.entries.iter().map(|e| (*e, pipeline(e))).collect());
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader { label: "simtwin solver pipelines".into(), message: err.to_string() });
        }
        let state = ctx.storage("state", Soa::new(envs, reset_state).words());
        let params_buf = ctx.storage("params", Soa::new(envs, params).words());
        let zeros = vec![0.0f32; envs];
        let status = ctx.storage("status", &zeros);
        let mask = ctx.storage("reset mask", &zeros);
        let guard = ctx.storage("guard resets", &zeros);
        let reset = ctx.storage("reset state", bytemuck::cast_slice(std::slice::from_ref(reset_state)));
        use wgpu::util::DeviceExt;
        let control = Control { n_envs: envs as u32, substeps: substeps as u32, physics_dt, pad: 0 };
        let control_buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("control"),
            contents: bytemuck::bytes_of(&control),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut entries = vec![
            wgpu::BindGroupEntry { binding: 0, resource: state.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: params_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: control_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: status.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 4, resource: reset.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 5, resource: mask.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 6, resource: guard.as_entire_binding() },
        ];
        if let Some(x) = &extension {
            for (k, b) in x.buffers.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry { binding: 7 + k as u32, resource: b.as_entire_binding() });
            }
        }
        let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("solver"),
            layout: &layout,
            entries: &entries,
        });
        Ok(GpuBatch {
            ctx,
            envs,
            step_pipeline,
            reset_pipeline,
            extra_pipelines,
            bind,
            state,
            params: params_buf,
            status,
            mask,
            guard,
        })
    }

    /// Runs the named entry points (the solver's `control_step` and `reset_masked`, or an extension's)
    /// one after the other in one submission.
    pub fn run_sequence(&self, names: &[&str]) {
        self.run_sequence_with(&[], names, &[]);
    }

    /// As [`GpuBatch::run_sequence`], with copies between device buffers before and after the kernels
    /// in the same submission: how another user of this device (the learner) hands buffers to the
    /// kernels and takes their results without anything crossing to the host.
    pub fn run_sequence_with(&self, before: &[BufferCopy], names: &[&str], after: &[BufferCopy]) {
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("sequence") });
        for c in before {
            enc.copy_buffer_to_buffer(c.from, c.from_offset, c.to, c.to_offset, c.bytes);
        }
        for name in names {
            let pipeline = match *name {
                "control_step" => &self.step_pipeline,
                "reset_masked" => &self.reset_pipeline,
                other => {
                    &self.extra_pipelines.iter().find(|(n, _)| *n == other).unwrap_or_else(|| panic!("no entry point {other}")).1
                }
            };
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(name), timestamp_writes: None });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.bind, &[]);
            pass.dispatch_workgroups((self.envs as u32).div_ceil(WORKGROUP_SIZE), 1, 1);
        }
        for c in after {
            enc.copy_buffer_to_buffer(c.from, c.from_offset, c.to, c.to_offset, c.bytes);
        }
        self.ctx.submit(enc.finish());
    }

    pub fn write_mask(&self, mask: &[bool]) {
        let words: Vec<u32> = mask.iter().map(|&m| m as u32).collect();
        self.ctx.write(&self.mask, 0, bytemuck::cast_slice(&words));
    }

    pub fn read_params(&self) -> Result<Soa<Params<f32>>, GpuError> {
        Ok(Soa::from_words(self.envs, self.ctx.read(&self.params)?))
    }

    /// One control step of every environment: one submission, nothing read back.
    pub fn step(&self) {
        self.run_sequence(&["control_step"]);
    }

    pub fn write_state(&self, soa: &Soa<State<f32>>) {
        assert_eq!(soa.envs(), self.envs);
        self.ctx.write(&self.state, 0, bytemuck::cast_slice(soa.words()));
    }

    pub fn write_params(&self, soa: &Soa<Params<f32>>) {
        assert_eq!(soa.envs(), self.envs);
        self.ctx.write(&self.params, 0, bytemuck::cast_slice(soa.words()));
    }

    /// Writes state words from `first_word` on for every environment (`[word][env]`).
    pub fn write_state_words(&self, first_word: usize, words: &[f32]) {
        self.ctx.write(&self.state, (first_word * self.envs * 4) as u64, bytemuck::cast_slice(words));
    }

    pub fn read_state(&self) -> Result<Soa<State<f32>>, GpuError> {
        let words = self.ctx.read(&self.state)?;
        Ok(Soa::from_words(self.envs, words))
    }

    /// The last failure of each environment (the guard has put it back to the reset state).
    pub fn failures(&self) -> Result<Vec<Option<StepError>>, GpuError> {
        let words = self.ctx.read(&self.status)?;
        Ok(words
            .iter()
            .map(|w| match w.to_bits() {
                0 => None,
                1 => Some(StepError::NonFiniteInput),
                2 => Some(StepError::NotFinite),
                _ => Some(StepError::NotPositiveDefinite),
            })
            .collect())
    }
}

impl Engine for GpuBatch {
    fn describe(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }
    fn envs(&self) -> usize {
        self.envs
    }
    fn set_targets(&mut self, targets: &[f32]) -> anyhow::Result<()> {
        anyhow::ensure!(
            targets.len() == MAX_DOFS * self.envs,
            "targets: {} values for {} environments",
            targets.len(),
            self.envs
        );
        self.write_state_words(std::mem::offset_of!(State<f32>, q_target) / 4, targets);
        Ok(())
    }
    fn set_params(&mut self, params: &Soa<Params<f32>>) -> anyhow::Result<()> {
        anyhow::ensure!(
            params.envs() == self.envs,
            "parameters for {} environments, the engine has {}",
            params.envs(),
            self.envs
        );
        self.write_params(params);
        Ok(())
    }
    fn step(&mut self) -> anyhow::Result<()> {
        GpuBatch::step(self);
        Ok(())
    }
    fn read_words(&mut self, first: usize, count: usize) -> anyhow::Result<Vec<f32>> {
        let bytes = (count * self.envs * 4) as u64;
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read words"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read words") });
        enc.copy_buffer_to_buffer(&self.state, (first * self.envs * 4) as u64, &staging, 0, bytes);
        self.ctx.submit(enc.finish());
        Ok(self.ctx.read(&staging)?)
    }
    fn read_state(&mut self) -> anyhow::Result<Soa<State<f32>>> {
        Ok(GpuBatch::read_state(self)?)
    }
    fn write_state(&mut self, state: &Soa<State<f32>>) -> anyhow::Result<()> {
        anyhow::ensure!(state.envs() == self.envs, "a state of {} environments, the engine has {}", state.envs(), self.envs);
        GpuBatch::write_state(self, state);
        Ok(())
    }
    fn reset(&mut self, mask: &[bool]) -> anyhow::Result<()> {
        anyhow::ensure!(mask.len() == self.envs, "reset mask of {} for {} environments", mask.len(), self.envs);
        self.write_mask(mask);
        self.run_sequence(&["reset_masked"]);
        Ok(())
    }
    fn guard_resets(&mut self) -> anyhow::Result<Vec<u32>> {
        Ok(self.ctx.read(&self.guard)?.iter().map(|w| w.to_bits()).collect())
    }
    fn as_gpu(&self) -> Option<&GpuBatch> {
        Some(self)
    }
    fn finish(&mut self) -> anyhow::Result<()> {
        self.ctx
            .device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(120)) })
            .map_err(|e| super::GpuError::Lost { doing: "waiting for the control steps", message: e.to_string() })?;
        Ok(())
    }
}
