//! The cabinet stands elsewhere than the model says (x, y in the world): commands recorded against the
//! true handle then grasp air or push the front in the simulation; shows in the wrench, the drawer and
//! the contact phase.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct CabinetOffset;

const PARAMS: &[ParamSpec] = &[
    ParamSpec { name: "dx", unit: "m", lower: -0.08, upper: 0.08 },
    ParamSpec { name: "dy", unit: "m", lower: -0.08, upper: 0.08 },
];

impl Effect for CabinetOffset {
    fn name(&self) -> &'static str {
        "cabinet_offset"
    }
    fn describe(&self) -> &'static str {
        "the cabinet displaced in the world: contact, grasp and pull change"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.cabinet_base[0] += v[0] as f32;
        p.cabinet_base[1] += v[1] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.scene.cabinet_base[0] += v[0];
        model.scene.cabinet_base[1] += v[1];
        Ok(())
    }
}
