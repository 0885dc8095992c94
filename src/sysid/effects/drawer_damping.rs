//! More viscous drag on the drawer's slide than the URDF's: a pull force proportional to the opening
//! speed, in the wrench and the drawer's motion during the pull only.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{joint_correction, Ctx, Effect, ParamSpec, Scope};

pub struct DrawerDamping;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "damping", unit: "N s/m", lower: 0.0, upper: 200.0 }];

impl Effect for DrawerDamping {
    fn name(&self) -> &'static str {
        "drawer_damping"
    }
    fn describe(&self) -> &'static str {
        "a speed-proportional drag on the drawer: pull force grows with the opening speed"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.damping[ctx.scene.drawer_dof] += v[0] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        let drawer = model.scene.drawer_joint.clone();
        joint_correction(model, &drawer).damping += v[0];
        Ok(())
    }
}
