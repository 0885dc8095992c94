//! The wgpu device the GPU engine runs on, and a small helper to run one compute kernel over storage
//! buffers (used by the engine's tests and by tools that check a shader stage against its Rust twin).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Which adapter to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// A hardware GPU (discrete, integrated or virtual); an error if there is none.
    Hardware,
    /// A software rasteriser (Mesa's lavapipe on Linux), on purpose: for tests on machines without a GPU.
    Software,
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no {wanted} wgpu adapter found (adapters seen: {seen}). {hint}")]
    NoAdapter { wanted: &'static str, seen: String, hint: &'static str },
    #[error("the adapter '{adapter}' refused a device: {message}")]
    Device { adapter: String, message: String },
    #[error("WGSL shader '{label}' does not compile: {message}")]
    Shader { label: String, message: String },
    #[error("{what} needs {needed} bytes in one storage buffer; the adapter '{adapter}' allows {limit}. Use fewer environments per batch")]
    BufferLimit { what: String, needed: u64, limit: u64, adapter: String },
    #[error("the GPU device was lost or failed while {doing}: {message}")]
    Lost { doing: &'static str, message: String },
}

pub struct GpuContext {
    /// Kept so that the learner (burn) can register this very device as its own.
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    /// Everything that crosses between the host and this device through the methods below.
    pub traffic: super::traffic::Traffic,
}

/// Prints `line` on stderr if no probe of this process has said which adapter it chose yet: the
/// choice is said once, however many engines a command builds.
fn say_once(line: impl FnOnce() -> String) {
    static SAID: AtomicBool = AtomicBool::new(false);
    if !SAID.swap(true, Ordering::SeqCst) {
        eprintln!("{}", line());
    }
}

/// The backends probed: Vulkan, Metal and DX12, or those `WGPU_BACKEND` names. Not GL, which a build
/// with `gpu-learner` compiles in (burn's wgpu backend takes wgpu's default features): its EGL start
/// tries a Wayland display, and on a headless machine libwayland prints `error: XDG_RUNTIME_DIR is
/// invalid or not set in the environment.` for every instance; and neither the solver's kernels nor
/// burn's need a GL adapter where Vulkan is there.
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

/// Mesa's device-selection layer (an implicit Vulkan layer, `VK_LAYER_MESA_device_select`) orders
/// several adapters by the display's GPU: because wgpu enables the Wayland surface extension, it
/// connects to a Wayland display while the adapters are enumerated, with the same message on a
/// headless machine (one with a GPU and lavapipe beside it has two adapters). The probe ranks the
/// adapters itself, so the layer's order is not needed: it is turned off (its own switch,
/// `NODEVICE_SELECT=1`) where no Wayland display is named, unless the user set the switch. Set once,
/// at the first probe, early in a command, before the simulator's or the learner's threads work.
fn quiet_device_select() {
    static DONE: std::sync::Once = std::sync::Once::new();
    DONE.call_once(|| {
        if cfg!(target_os = "linux")
            && std::env::var_os("NODEVICE_SELECT").is_none()
            && std::env::var_os("WAYLAND_DISPLAY").is_none()
        {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    });
}

/// Why the adapter `info` describes was chosen (of `hardware` hardware adapters), for the probe's
/// one line.
fn reason(choice: AdapterChoice, info: &wgpu::AdapterInfo, hardware: usize) -> String {
    match choice {
        AdapterChoice::Software => "a software adapter, as asked (--adapter software)".into(),
        AdapterChoice::Hardware if hardware == 1 => format!("the only hardware adapter ({:?})", info.device_type),
        AdapterChoice::Hardware => {
            format!(
                "the first {:?} of {hardware} hardware adapters (discrete before integrated before virtual)",
                info.device_type
            )
        }
    }
}

impl GpuContext {
    pub fn new(choice: AdapterChoice) -> Result<Arc<GpuContext>, GpuError> {
        quiet_device_select();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends = backends();
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(backends()));
        let seen = adapters
            .iter()
            .map(|a| {
                let i = a.get_info();
                format!("{} ({:?}, {:?})", i.name, i.device_type, i.backend)
            })
            .collect::<Vec<_>>();
        let software = |a: &wgpu::Adapter| a.get_info().device_type == wgpu::DeviceType::Cpu;
        let hardware = adapters.iter().filter(|a| !software(a)).count();
        // Prefer discrete over integrated over virtual; a software adapter only when asked for.
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        };
        let adapter = adapters
            .into_iter()
            .filter(|a| software(a) == (choice == AdapterChoice::Software))
            .min_by_key(|a| rank(a))
            .ok_or_else(|| GpuError::NoAdapter {
                wanted: if choice == AdapterChoice::Software { "software" } else { "hardware" },
                seen: if seen.is_empty() { "none".into() } else { seen.join(", ") },
                hint: if choice == AdapterChoice::Software {
                    "On Debian: apt-get install mesa-vulkan-drivers (lavapipe)"
                } else {
                    "Use --backend cpu, or --adapter software to run the shaders on the CPU"
                },
            })?;
        let info = adapter.get_info();
        // The adapter's own limits and features, as burn's runtime asks for them, so that one device can
        // serve both the simulator and the learner later.
        let mut features = adapter.features();
        features.remove(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS);
        let desc = wgpu::DeviceDescriptor {
            label: Some("simtwin"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| GpuError::Device { adapter: info.name.clone(), message: e.to_string() })?;
        say_once(|| format!("GPU: {} ({:?}), {}", info.name, info.backend, reason(choice, &info, hardware)));
        Ok(Arc::new(GpuContext { instance, adapter, device, queue, info, traffic: Default::default() }))
    }

    /// A hardware adapter if there is one; `None` otherwise (the caller falls back to the CPU), said once
    /// in one line. Probed once per process when there is none: a machine does not grow a GPU, and
    /// every probe costs an instance and an enumeration.
    pub fn hardware_if_any() -> Option<Arc<GpuContext>> {
        static ABSENT: AtomicBool = AtomicBool::new(false);
        if ABSENT.load(Ordering::SeqCst) {
            return None;
        }
        match GpuContext::new(AdapterChoice::Hardware) {
            Ok(ctx) => Some(ctx),
            Err(e) => {
                ABSENT.store(true, Ordering::SeqCst);
                let line = match &e {
                    GpuError::NoAdapter { seen, .. } => format!(
                        "GPU: none in hardware (wgpu sees: {seen}; a software adapter runs only with \
                         --adapter software), so the CPU engine runs"
                    ),
                    other => format!("GPU: not usable ({other}), so the CPU engine runs"),
                };
                say_once(|| line);
                None
            }
        }
    }

    /// Bytes this device's allocator holds now (on backends that report it).
    pub fn allocated_bytes(&self) -> Option<u64> {
        Some(self.device.generate_allocator_report()?.total_allocated_bytes)
    }

    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.device_type, self.info.backend)
    }

    /// Compiles WGSL, reporting errors with the label instead of panicking in wgpu's error handler.
    pub fn shader(&self, label: &str, source: &str) -> Result<wgpu::ShaderModule, GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Shader { label: label.to_string(), message: err.to_string() });
        }
        Ok(module)
    }

    /// Uploads `data` into `buffer` at `offset` (bytes); counted.
    pub fn write(&self, buffer: &wgpu::Buffer, offset: u64, data: &[u8]) {
        self.traffic.upload(data.len());
        self.queue.write_buffer(buffer, offset, data);
    }

    /// Submits one command buffer; counted.
    pub fn submit(&self, commands: wgpu::CommandBuffer) {
        self.traffic.submission();
        self.queue.submit([commands]);
    }

    pub fn storage(&self, label: &str, words: &[f32]) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.traffic.upload(std::mem::size_of_val(words));
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(words),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        })
    }

    /// Copies a storage buffer back to the host and waits.
    pub fn read(&self, buffer: &wgpu::Buffer) -> Result<Vec<f32>, GpuError> {
        let size = buffer.size();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
        self.submit(enc.finish());
        self.traffic.read_back(size);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(120)) })
            .map_err(|e| GpuError::Lost { doing: "reading a buffer back", message: e.to_string() })?;
        rx.recv()
            .map_err(|e| GpuError::Lost { doing: "reading a buffer back", message: e.to_string() })?
            .map_err(|e| GpuError::Lost { doing: "reading a buffer back", message: e.to_string() })?;
        let view =
            slice.get_mapped_range().map_err(|e| GpuError::Lost { doing: "reading a buffer back", message: e.to_string() })?;
        let out = bytemuck::cast_slice(&view).to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    /// Runs `entry` of `source` once with `threads` invocations (workgroups of 64) over `buffers`, bound
    /// in order at group 0, and returns every buffer's contents afterwards.
    pub fn run_kernel(
        &self,
        label: &str,
        source: &str,
        entry: &str,
        buffers: &[&[f32]],
        threads: u32,
    ) -> Result<Vec<Vec<f32>>, GpuError> {
        let module = self.shader(label, source)?;
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        let bufs: Vec<wgpu::Buffer> = buffers.iter().enumerate().map(|(i, w)| self.storage(&format!("{label}.{i}"), w)).collect();
        let entries: Vec<wgpu::BindGroupEntry> = bufs
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: None });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(threads.div_ceil(64), 1, 1);
        }
        self.submit(enc.finish());
        bufs.iter().map(|b| self.read(b)).collect()
    }
}
