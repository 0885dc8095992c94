//! The learner's device: the simulator's own wgpu device when the simulator runs on a GPU (burn
//! registers the existing device and queue, so observations, replay and networks share one device),
//! else burn's ndarray backend on the CPU. Always wrapped in autodiff. The GPU learner is the
//! `gpu-learner` cargo feature (it brings in burn's cubecl stack); a build without it learns on the CPU
//! beside a GPU simulation, and the device's name in every report says so.

use crate::task::CabinetEnv;
use burn::tensor::Device;

/// The device to learn on beside `env`, and its name for reports.
pub fn learner_device(env: &CabinetEnv) -> anyhow::Result<(Device, String)> {
    match env.engine.as_gpu() {
        None => Ok((cpu_device(), "ndarray (CPU)".into())),
        #[cfg(not(feature = "gpu-learner"))]
        Some(_) => {
            Ok((cpu_device(), "ndarray (CPU; this build has no GPU learner: rebuild with `--features gpu-learner`)".into()))
        }
        #[cfg(feature = "gpu-learner")]
        Some(gpu) => {
            use burn::tensor::wgpu::WgpuSetup;
            use std::sync::{Arc, Mutex};
            // Learner devices already registered, by simulator context: burn must see each wgpu setup
            // once.
            static REGISTERED: Mutex<Vec<(Arc<crate::backend::gpu::GpuContext>, Device)>> = Mutex::new(Vec::new());

            let ctx = &gpu.ctx;
            let mut registered = REGISTERED.lock().unwrap_or_else(|p| p.into_inner());
            if let Some((_, d)) = registered.iter().find(|(c, _)| Arc::ptr_eq(c, ctx)) {
                return Ok((d.clone(), format!("wgpu ({}), shared with the simulator", ctx.info.name)));
            }
            let setup = WgpuSetup {
                instance: ctx.instance.clone(),
                adapter: ctx.adapter.clone(),
                device: ctx.device.clone(),
                queue: ctx.queue.clone(),
                backend: ctx.info.backend,
            };
            let device = Device::wgpu_options()
                .setup(setup)
                .init()
                .map_err(|e| anyhow::anyhow!("the learner cannot use the simulator's GPU '{}': {e}", ctx.info.name))?
                .autodiff();
            registered.push((ctx.clone(), device.clone()));
            Ok((device, format!("wgpu ({}), shared with the simulator", ctx.info.name)))
        }
    }
}

/// The CPU learner device: burn-ndarray with autodiff. burn 0.22 marks ndarray deprecated in favour of
/// its new `flex` backend; ndarray is the mature one and what the figures here were measured with.
#[allow(deprecated)]
pub fn cpu_device() -> Device {
    Device::ndarray().autodiff()
}
