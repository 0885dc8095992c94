//! Viscous friction in one joint beyond the URDF's: a torque proportional to the joint's speed, so the
//! joint lags its command while it moves and the effort carries a velocity-proportional term.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{joint_correction, Ctx, Effect, ParamSpec, Scope};

pub struct JointViscousDamping;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "damping", unit: "N m s/rad", lower: 0.0, upper: 40.0 }];

impl Effect for JointViscousDamping {
    fn name(&self) -> &'static str {
        "joint_viscous_damping"
    }
    fn describe(&self) -> &'static str {
        "a velocity-proportional torque in one joint"
    }
    fn scope(&self) -> Scope {
        Scope::ArmJoint
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        let d = dof.expect("a joint effect has a joint");
        p.damping[d] += v[0] as f32;
    }
    fn correct(&self, joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        joint_correction(model, joint.expect("a joint effect has a joint")).damping += v[0];
        Ok(())
    }
}
