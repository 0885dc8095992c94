//! A constant bias of the measured end-effector force (a miscalibrated torque offset behind Baxter's
//! wrench estimate): a constant wrench residual in every phase, the joints unaffected.

use crate::physics::ModelConfig;
use crate::sysid::effect::{Effect, ParamSpec, Sample, Scope};

pub struct ForceSensorBias;

const PARAMS: &[ParamSpec] = &[
    ParamSpec { name: "fx", unit: "N", lower: -20.0, upper: 20.0 },
    ParamSpec { name: "fy", unit: "N", lower: -20.0, upper: 20.0 },
    ParamSpec { name: "fz", unit: "N", lower: -20.0, upper: 20.0 },
];

impl Effect for ForceSensorBias {
    fn name(&self) -> &'static str {
        "force_sensor_bias"
    }
    fn describe(&self) -> &'static str {
        "a constant offset of the measured force: a constant wrench residual, joints unaffected"
    }
    fn scope(&self) -> Scope {
        Scope::Global
    }
    fn params(&self) -> &'static [ParamSpec] {
        PARAMS
    }
    fn apply_sensor(&self, v: &[f64], s: &mut Sample) {
        for (w, b) in s.wrench.iter_mut().zip(&v[..3]) {
            *w += b;
        }
    }
    fn correct(&self, _joint: Option<&str>, v: &[f64], model: &mut ModelConfig) -> anyhow::Result<()> {
        for (w, b) in model.corrections.wrench_bias.iter_mut().zip(&v[..3]) {
            *w += b;
        }
        Ok(())
    }
}
