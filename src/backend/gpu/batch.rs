//! N environments on the GPU: state and parameters in structure-of-arrays storage buffers, one thread
//! per environment, one control step (every physics substep) per queue submission. Nothing is read back
//! unless the caller asks.

use super::context::{GpuContext, GpuError};
use super::prelude::{prelude, WORKGROUP_SIZE};
use super::shaders;
use crate::backend::layout::Soa;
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

pub struct GpuBatch {
    pub ctx: Arc<GpuContext>,
    envs: usize,
    pipeline: wgpu::ComputePipeline,
    bind: wgpu::BindGroup,
    state: wgpu::Buffer,
    params: wgpu::Buffer,
    status: wgpu::Buffer,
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

impl GpuBatch {
    pub fn new(
        ctx: Arc<GpuContext>,
        scene: &Scene<f32>,
        params: &Params<f32>,
        initial: &State<f32>,
        envs: usize,
        physics_dt: f32,
        substeps: usize,
    ) -> Result<GpuBatch, GpuError> {
        let state_bytes = (Soa::<State<f32>>::WORDS * envs * 4) as u64;
        let limit = ctx.device.limits().max_storage_buffer_binding_size as u64;
        if state_bytes > limit {
            return Err(GpuError::BufferLimit {
                what: format!("the state of {envs} environments"),
                needed: state_bytes,
                limit,
                adapter: ctx.info.name.clone(),
            });
        }
        let module = ctx.shader("simtwin solver", &solver_source(scene))?;
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("control_step"),
            layout: None,
            module: &module,
            entry_point: Some("control_step"),
            compilation_options: Default::default(),
            cache: None,
        });
        let state = ctx.storage("state", Soa::new(envs, initial).words());
        let params_buf = ctx.storage("params", Soa::new(envs, params).words());
        let status = ctx.storage("status", &vec![0.0f32; envs]);
        use wgpu::util::DeviceExt;
        let control = Control { n_envs: envs as u32, substeps: substeps as u32, physics_dt, pad: 0 };
        let control_buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("control"),
            contents: bytemuck::bytes_of(&control),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("control_step"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: state.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: params_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: control_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: status.as_entire_binding() },
            ],
        });
        Ok(GpuBatch { ctx, envs, pipeline, bind, state, params: params_buf, status })
    }

    pub fn envs(&self) -> usize {
        self.envs
    }

    /// One control step of every environment: one submission, nothing read back.
    pub fn step(&self) {
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("control_step") });
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("control_step"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind, &[]);
            pass.dispatch_workgroups((self.envs as u32).div_ceil(WORKGROUP_SIZE), 1, 1);
        }
        self.ctx.queue.submit([enc.finish()]);
    }

    pub fn write_state(&self, soa: &Soa<State<f32>>) {
        assert_eq!(soa.envs(), self.envs);
        self.ctx.queue.write_buffer(&self.state, 0, bytemuck::cast_slice(soa.words()));
    }

    pub fn write_params(&self, soa: &Soa<Params<f32>>) {
        assert_eq!(soa.envs(), self.envs);
        self.ctx.queue.write_buffer(&self.params, 0, bytemuck::cast_slice(soa.words()));
    }

    /// Writes one field's words for every environment (for example the targets), `words` long per env.
    pub fn write_state_words(&self, first_word: usize, words: &[f32]) {
        self.ctx.queue.write_buffer(&self.state, (first_word * self.envs * 4) as u64, bytemuck::cast_slice(words));
    }

    pub fn read_state(&self) -> Result<Soa<State<f32>>, GpuError> {
        let words = self.ctx.read(&self.state)?;
        Ok(Soa::from_words(self.envs, words))
    }

    /// The failure of each environment, if any (a failed environment is not stepped again).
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
