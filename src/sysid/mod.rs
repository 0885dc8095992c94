//! Finding what the model is missing: the library of candidate effects ([`effect`], one file per effect
//! in [`effects`]), the hidden-reality format ([`reality`]), measured-like data from the scripted
//! demonstration ([`record`]), replay of measured commands on the batched simulator ([`replay`]),
//! residuals and where they sit ([`residual`]), fitting and model selection ([`fit`]) and the report
//! ([`report`]).

pub mod effect;
pub mod effects;
pub mod reality;
pub mod record;

pub use effect::{library, Effect, ParamSpec, Sample, Scope};
pub use reality::{EffectInstance, Reality, SensorNoise};
