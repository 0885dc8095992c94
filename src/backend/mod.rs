//! Batched engines over many environments. `cpu` steps the reference solver with rayon; the buffers use
//! the structure-of-arrays layout of `layout`, which the GPU engine will share.

pub mod cpu;
pub mod gpu;
pub mod layout;
pub mod random;
