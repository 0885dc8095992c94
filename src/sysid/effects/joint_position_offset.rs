//! Encoder calibration of one joint: the drive believes the joint is `offset` further than it is, so the
//! joint settles that far from its command at every configuration (a constant position residual).
//! The recorded angle is the true one here; where the robot reports its own (offset) encoder angle, the
//! offset shows only through the end-effector pose and the contact.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{joint_correction, Ctx, Effect, ParamSpec, Scope};

pub struct JointPositionOffset;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "offset", unit: "rad", lower: -0.1, upper: 0.1 }];

impl Effect for JointPositionOffset {
    fn name(&self) -> &'static str {
        "joint_position_offset"
    }
    fn describe(&self) -> &'static str {
        "an encoder offset in one joint: a constant position residual"
    }
    fn scope(&self) -> Scope {
        Scope::ArmJoint
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        let d = dof.expect("a joint effect has a joint");
        p.q_offset[d] += v[0] as f32;
    }
    fn correct(&self, joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        joint_correction(model, joint.expect("a joint effect has a joint")).position_offset += v[0];
        Ok(())
    }
}
