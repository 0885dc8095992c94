//! Actuation latency: the drives act on the command of `delay` seconds ago (transport, the robot's
//! command loop). Shows as a lag of every joint behind its command, growing with the joint's speed.

use crate::physics::state::MAX_DELAY;
use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct ActuatorDelay;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "delay", unit: "s", lower: 0.0, upper: 0.05 }];

impl Effect for ActuatorDelay {
    fn name(&self) -> &'static str {
        "actuator_delay"
    }
    fn describe(&self) -> &'static str {
        "commands reach the drives late: every joint lags its command by the same time"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        // The solver delays by whole physics steps.
        let steps = (p.delay as f64 + v[0] / ctx.physics_dt).round().clamp(0.0, (MAX_DELAY - 1) as f64);
        p.delay = steps as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.corrections.actuator_delay += v[0];
        Ok(())
    }
}
