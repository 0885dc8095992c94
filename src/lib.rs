//! SimTwin: zero-shot sim-to-real reinforcement learning for robot manipulation.
//!
//! Layers, each using only those above it in this list:
//! - [`model`]: robot and scene description (URDF loading, the flat articulation, collision primitives);
//! - [`physics`]: the reference solver in plain Rust (kinematics, dynamics, drives, contacts, sensing,
//!   integration), generic over `f32` (what the simulator and the shaders use) and `f64` (checks);
//! - [`backend`]: batched engines over many environments (structure-of-arrays state, rayon on the CPU);
//! - [`task`]: the open-cabinet task (observations, reward, randomisation, demonstration) over any engine;
//! - [`rl`]: soft actor-critic from demonstrations on burn (networks, replay, training, checkpoints);
//! - [`io`]: files, run folders and plots (PNG);
//! - [`view`]: the 3D view of a run through Rerun (bodies and their shapes, contacts, wrenches; the
//!   `rerun` feature), from the solver's state;
//! - [`twin`]: the twin loop (policy in the simulator, a robot following at 100 Hz, observers, safety
//!   stops) and the emulated Baxter, independent of ROS;
//! - [`ros`]: the ROS 1 bridge (rosrust): Baxter's messages, the ROS robot, the `emulate` node;
//! - [`cli`]: the command line, the only place that wires everything together; it composes each layer's
//!   section of the configuration into the file's [`config::Config`] (re-exported here as [`config`]
//!   for the library's users: each layer below takes only the sections it uses).

// `!(x > 0.0)` is deliberate throughout: it is true for NaN, which must fail those checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod backend;
pub mod cli;
pub mod io;
pub mod model;
pub mod physics;
pub mod rl;
pub mod ros;
pub mod sysid;
pub mod task;
pub mod twin;
pub mod view;

pub use cli::config;
