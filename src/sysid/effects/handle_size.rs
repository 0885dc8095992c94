//! A handle bar of another size than the model's (radius, half length): changes where the fingers close
//! and how the grasp holds. Part of a hidden reality (as the emulator's rig); `diagnose` does not search
//! it, since the recorded signals barely depend on it once the grasp holds.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct HandleSize;

const PARAMS: &[ParamSpec] = &[
    ParamSpec { name: "radius", unit: "m", lower: 0.003, upper: 0.03 },
    ParamSpec { name: "half_length", unit: "m", lower: 0.02, upper: 0.2 },
];

impl Effect for HandleSize {
    fn name(&self) -> &'static str {
        "handle_size"
    }
    fn describe(&self) -> &'static str {
        "the handle bar's radius and half length (absolute values)"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.handle_radius = v[0] as f32;
        p.handle_half_length = v[1] as f32;
    }
    fn correct(&self, _joint: Option<&str>, _v: &[f64], _model: &mut ModelConfig) -> anyhow::Result<()> {
        anyhow::bail!("handle_size: the handle's size comes from the cabinet URDF; edit assets/cabinet/cabinet.urdf")
    }
    fn searched(&self) -> bool {
        false
    }
}
