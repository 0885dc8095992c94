//! An unmodelled mass at the gripper that Baxter's gravity compensation does not know of: a
//! configuration-dependent sag of the shoulder and elbow, and a constant downward force in the estimated
//! wrench.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct Payload;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "mass", unit: "kg", lower: 0.0, upper: 3.0 }];

impl Effect for Payload {
    fn name(&self) -> &'static str {
        "payload"
    }
    fn describe(&self) -> &'static str {
        "an unknown mass at the gripper: configuration-dependent sag and a downward force"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.payload_mass += v[0] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.corrections.payload_mass += v[0];
        Ok(())
    }
}
