//! The reference solver, one file per stage as in MuJoCo's engine: kinematics, dynamics (mass matrix and
//! bias forces), collision (primitive geometry), contacts (force model), drives (position mode, limits,
//! friction), sensing and integration, put together by `step`; `inverse` solves the drives at rest for the command that holds a pose. Everything is generic over
//! [`math::Real`]: `f32` for simulation (as the shaders), `f64` for checks. What the solver is given to
//! step is the model's configuration ([`config`]: the scene, the solver's settings and the
//! [`corrections`] diagnose finds).

pub mod collision;
pub mod config;
pub mod contacts;
pub mod corrections;
pub mod drives;
pub mod dynamics;
pub mod integration;
pub mod inverse;
pub mod kinematics;
pub mod math;
pub mod scene;
pub mod sensing;
pub mod state;
pub mod step;
pub mod tree;

pub use config::ModelConfig;
pub use corrections::{Corrections, JointCorrection};
pub use scene::Scene;
pub use state::{ContactParams, Params, SolverConfig, State};
pub use step::{control_step, physics_step, StepError};
