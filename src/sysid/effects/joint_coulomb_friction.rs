//! Coulomb friction in one joint beyond the URDF's: a constant torque against the motion, so the joint
//! stops short of its command (a dead band) and the effort steps when the direction changes.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{joint_correction, Ctx, Effect, ParamSpec, Scope};

pub struct JointCoulombFriction;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "friction", unit: "N m", lower: 0.0, upper: 10.0 }];

impl Effect for JointCoulombFriction {
    fn name(&self) -> &'static str {
        "joint_coulomb_friction"
    }
    fn describe(&self) -> &'static str {
        "a constant torque against the motion of one joint"
    }
    fn scope(&self) -> Scope {
        Scope::ArmJoint
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        let d = dof.expect("a joint effect has a joint");
        p.friction[d] += v[0] as f32;
    }
    fn correct(&self, joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        joint_correction(model, joint.expect("a joint effect has a joint")).friction += v[0];
        Ok(())
    }
}
