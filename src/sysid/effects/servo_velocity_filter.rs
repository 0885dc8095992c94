//! The servo's derivative term on a low-passed velocity (servo firmware differentiates the encoder and
//! filters the difference), where the model's acts on the true one. The lag takes damping away in
//! proportion to each joint's `kd` over its inertia: the arm tracks as if its joints were lighter, much
//! as a higher position gain on every joint at once would look, while the efforts follow the true
//! inertia. A property of the robot's servo rather than a physical effect: `diagnose` fits it as a
//! nuisance before the effects (it is searched only there) and writes it into the model.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct ServoVelocityFilter;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "time_constant", unit: "s", lower: 0.0, upper: 0.03 }];

impl Effect for ServoVelocityFilter {
    fn name(&self) -> &'static str {
        "servo_velocity_filter"
    }
    fn describe(&self) -> &'static str {
        "the drives' derivative term acts on a low-passed velocity: every joint's damping lags its motion"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn nuisance(&self) -> bool {
        true
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.velocity_filter += v[0] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.physics.drive_velocity_filter += v[0];
        Ok(())
    }
}
