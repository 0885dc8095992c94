//! The WGSL sources, one file per solver stage as in `src/physics/`, embedded in the binary.

pub const MATH: &str = include_str!("../../../shaders/math.wgsl");
pub const COLLISION: &str = include_str!("../../../shaders/collision.wgsl");
