//! One joint's position gain off by a factor: a softer or stiffer joint, so it lags or overshoots while
//! it moves and sags further under load. It resembles viscous damping on smooth motions (both slow the
//! joint down); the effort under a static load separates them.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct PositionGainError;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "scale", unit: "x nominal kp", lower: 0.3, upper: 2.0 }];

impl Effect for PositionGainError {
    fn name(&self) -> &'static str {
        "position_gain_error"
    }
    fn describe(&self) -> &'static str {
        "one joint's position gain scaled: lag and load-dependent sag in that joint"
    }
    fn scope(&self) -> Scope {
        Scope::ArmJoint
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn null(&self) -> Vec<f64> {
        vec![1.0]
    }
    fn apply(&self, _ctx: &Ctx, dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        let d = dof.expect("a joint effect has a joint");
        p.kp[d] *= v[0] as f32;
    }
    fn correct(&self, joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        let joint = joint.expect("a joint effect has a joint");
        let g = model
            .physics
            .drives
            .iter_mut()
            .find(|g| g.joint == joint)
            .ok_or_else(|| anyhow::anyhow!("position_gain_error: the config has no drive for joint {joint}"))?;
        g.kp *= v[0];
        Ok(())
    }
}
