//! The GPU engine: the solver's stages as WGSL compute shaders (`shaders/`), one thread per environment,
//! state in structure-of-arrays storage buffers.

pub mod batch;
pub mod context;
pub mod prelude;
pub mod shaders;
pub mod traffic;
pub use batch::GpuBatch;
pub use context::{AdapterChoice, GpuContext, GpuError};
pub use traffic::TrafficCount;
