//! More dry friction in the drawer's slide than the URDF's: a constant extra pull force while the drawer
//! moves, and a later, sharper start.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{joint_correction, Ctx, Effect, ParamSpec, Scope};

pub struct DrawerFriction;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "friction", unit: "N", lower: 0.0, upper: 60.0 }];

impl Effect for DrawerFriction {
    fn name(&self) -> &'static str {
        "drawer_friction"
    }
    fn describe(&self) -> &'static str {
        "a constant friction force on the drawer while it slides"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.friction[ctx.scene.drawer_dof] += v[0] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        let drawer = model.scene.drawer_joint.clone();
        joint_correction(model, &drawer).friction += v[0];
        Ok(())
    }
}
