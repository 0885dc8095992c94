//! The robot's gravity compensation off by a factor: a configuration-dependent torque error on every
//! joint that carries weight (shoulder, elbow), the arm sagging or lifting against its command.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct GravityCompensationError;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "error", unit: "fraction", lower: -0.3, upper: 0.3 }];

impl Effect for GravityCompensationError {
    fn name(&self) -> &'static str {
        "gravity_compensation_error"
    }
    fn describe(&self) -> &'static str {
        "the robot's gravity model scaled by (1 + error): configuration-dependent torque on the loaded joints"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.gravity_comp *= (1.0 + v[0]) as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.physics.gravity_comp *= 1.0 + v[0];
        Ok(())
    }
}
