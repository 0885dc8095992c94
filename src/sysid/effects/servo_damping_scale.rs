//! Every drive's derivative gain off by one factor. A servo's damping is where models and robots
//! disagree most without anything being wrong: the firmware's own tuning, its velocity estimate, and
//! the integrator (a linearly implicit step damps a stiff position loop by about `h kp` on top of `kd`,
//! a continuous servo does not). It shows on every joint at once, as a lag of each joint's motion in
//! proportion to its `kd` over its inertia, which a per-joint gain or damping would otherwise take up
//! joint by joint on a recording with nothing hidden. A property of the servo, fitted as a nuisance
//! before the effects; a damping or gain error at one joint remains that joint's.
//!
//! Only less damping than the model's is a nuisance: that is the direction of the integrator's excess
//! and of a filtered velocity. A robot that lags more than the model is what the effects name (a
//! delay, a joint's damping), and a scale above 1 would take their lag away before they are searched.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct ServoDampingScale;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "scale", unit: "x nominal kd", lower: 0.5, upper: 1.0 }];

impl Effect for ServoDampingScale {
    fn name(&self) -> &'static str {
        "servo_damping_scale"
    }
    fn describe(&self) -> &'static str {
        "every drive's derivative gain scaled down by one factor: all joints lag their motion less, alike"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn null(&self) -> Vec<f64> {
        vec![1.0]
    }
    fn nuisance(&self) -> bool {
        true
    }
    fn apply(&self, ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        for &d in &ctx.scene.arm_dofs {
            p.kd[d] *= v[0] as f32;
        }
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        let arm = model.scene.arm_joints.clone();
        for g in model.physics.drives.iter_mut().filter(|g| arm.contains(&g.joint)) {
            g.kd *= v[0];
        }
        Ok(())
    }
}
