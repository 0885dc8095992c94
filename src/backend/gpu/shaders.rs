//! The WGSL sources, one file per solver stage as in `src/physics/`, embedded in the binary.

pub const MATH: &str = include_str!("../../../shaders/math.wgsl");
pub const COLLISION: &str = include_str!("../../../shaders/collision.wgsl");
pub const KINEMATICS: &str = include_str!("../../../shaders/kinematics.wgsl");
pub const DYNAMICS: &str = include_str!("../../../shaders/dynamics.wgsl");
pub const DRIVES: &str = include_str!("../../../shaders/drives.wgsl");
pub const CONTACTS: &str = include_str!("../../../shaders/contacts.wgsl");
pub const SENSING: &str = include_str!("../../../shaders/sensing.wgsl");
pub const INTEGRATION: &str = include_str!("../../../shaders/integration.wgsl");
pub const STEP: &str = include_str!("../../../shaders/step.wgsl");
pub const RANDOM: &str = include_str!("../../../shaders/random.wgsl");
pub const TASK: &str = include_str!("../../../shaders/task.wgsl");
