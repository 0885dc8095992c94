//! The cabinet turned about its base frame's vertical axis (the scene's `cabinet_yaw`): the handle
//! stands a little aside and its bar at an angle to the gripper's closing direction. Part of a hidden
//! reality (the transfer sweeps place the cabinet by x, y and yaw, as the paper's randomisation of its
//! initial pose); `diagnose` does not search it, `cabinet_offset` covers a displaced cabinet there.

use crate::physics::ModelConfig;
use crate::physics::Params;
use crate::sysid::effect::{Ctx, Effect, ParamSpec, Scope};

pub struct CabinetYaw;

const PARAMS: &[ParamSpec] = &[ParamSpec { name: "dyaw", unit: "rad", lower: -0.2, upper: 0.2 }];

impl Effect for CabinetYaw {
    fn name(&self) -> &'static str {
        "cabinet_yaw"
    }
    fn describe(&self) -> &'static str {
        "the cabinet turned about its base's vertical axis"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, v: &[f64], p: &mut Params<f32>) {
        p.cabinet_base[3] += v[0] as f32;
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        model.scene.cabinet_yaw += v[0];
        Ok(())
    }
    fn searched(&self) -> bool {
        false
    }
}
