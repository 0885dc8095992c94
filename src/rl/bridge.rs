//! A burn tensor's storage as a buffer of the simulator's wgpu device. burn's wgpu backend runs on the
//! simulator's own device and queue (`rl::device`), so the device-resident loop can hand the actor's
//! actions to the task's kernels, and take the kernels' outputs into tensors, by copies on the device:
//! nothing crosses to the host. Only with the `gpu-learner` feature.
//!
//! Ordering: burn's runtime records work and submits it to the shared queue later. Viewing a tensor
//! submits everything recorded so far, so work submitted after the view (the task's step) runs after
//! the work that produced the tensor, and after every earlier read of a buffer the step is about to
//! overwrite.

use burn::tensor::Tensor;
use burn_cubecl::{tensor::CubeTensor, Cube};
use cubecl_runtime::storage::ManagedResource;
use cubecl_wgpu::{AutoCompiler, WgpuResource, WgpuServer};

/// A tensor's bytes in a wgpu buffer. While it is held, burn's allocator neither frees nor reuses that
/// part of the buffer, even if the tensor itself is dropped.
pub struct BufferView {
    resource: ManagedResource<WgpuResource>,
    /// The tensor's shape, row-major and contiguous.
    pub shape: Vec<usize>,
}

impl BufferView {
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.resource.resource().buffer
    }

    /// Where the tensor's first element lies in [`BufferView::buffer`] (bytes).
    pub fn offset(&self) -> u64 {
        self.resource.resource().offset
    }

    pub fn bytes(&self) -> u64 {
        4 * self.shape.iter().product::<usize>() as u64
    }
}

/// The buffer behind `tensor` (f32, on the wgpu learner device), made contiguous first if it is a
/// strided view. Submits the learner's recorded work (see the module comment).
pub fn view<const D: usize>(tensor: &Tensor<D>) -> anyhow::Result<BufferView> {
    let shape = tensor.dims().to_vec();
    let tensor = tensor.clone().inner();
    let primitive: CubeTensor = tensor.try_into_primitive::<Cube>().map_err(|e| {
        anyhow::anyhow!("the device-resident loop needs the learner on the simulator's GPU (burn's wgpu backend): {e:?}")
    })?;
    let primitive = match primitive.is_contiguous() {
        true => primitive,
        false => burn_cubecl::kernel::into_contiguous(primitive),
    };
    anyhow::ensure!(
        primitive.dtype == burn::tensor::DType::F32,
        "the device-resident loop exchanges f32 tensors with the simulator, not {:?}",
        primitive.dtype
    );
    let resource = primitive
        .client
        .get_resource::<WgpuServer<AutoCompiler>>(primitive.handle.clone())
        .map_err(|e| anyhow::anyhow!("the learner's buffer is not a wgpu buffer of the simulator's device: {e:?}"))?;
    let view = BufferView { resource, shape };
    anyhow::ensure!(
        view.offset() % 4 == 0 && view.offset() + view.bytes() <= view.buffer().size(),
        "a learner tensor of {} bytes at offset {} does not lie in its buffer of {} bytes",
        view.bytes(),
        view.offset(),
        view.buffer().size()
    );
    Ok(view)
}
