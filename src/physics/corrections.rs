//! Effects added to the nominal model (`[corrections]`), found by `simtwin diagnose`: part of the model
//! the simulator steps, so they live beside the solver's parameters they change.

use super::{Params, Scene};
use serde::{Deserialize, Serialize};

/// Effects added to the nominal model (`[corrections]`): what `simtwin diagnose` writes when it finds
/// that the measured robot differs from the model in ways the URDF and `[physics]` do not describe.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Corrections {
    /// Actuation delay (s), rounded to physics steps.
    #[serde(default)]
    pub actuator_delay: f64,
    /// A mass at the end effector that the robot's gravity compensation does not know of (kg).
    #[serde(default)]
    pub payload_mass: f64,
    /// Bias of the measured end-effector force (N, robot base frame): a sensor property, removed from
    /// measured wrenches by the commands that compare them with the simulation.
    #[serde(default)]
    pub wrench_bias: [f64; 3],
    /// Per joint (arm joints and the drawer), added to the URDF's values.
    #[serde(default)]
    pub joints: Vec<JointCorrection>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointCorrection {
    pub joint: String,
    /// Viscous damping (N m s/rad or N s/m) and Coulomb friction (N m or N) added to the URDF's.
    #[serde(default)]
    pub damping: f64,
    #[serde(default)]
    pub friction: f64,
    /// Offset between where the drive thinks the joint is and where it is (rad).
    #[serde(default)]
    pub position_offset: f64,
}

impl Corrections {
    pub fn is_empty(&self) -> bool {
        *self == Corrections::default()
    }

    /// Adds the corrections to nominal parameters.
    pub fn apply(&self, scene: &Scene<f32>, physics_dt: f64, p: &mut Params<f32>) -> anyhow::Result<()> {
        p.delay = (self.actuator_delay / physics_dt).round().clamp(0.0, (super::state::MAX_DELAY - 1) as f64) as f32;
        p.payload_mass += self.payload_mass as f32;
        for j in &self.joints {
            let d = scene.tree.dof_index(&j.joint).ok_or_else(|| {
                anyhow::anyhow!(
                    "corrections.joints: '{}' is not a joint of the scene (try one of {})",
                    j.joint,
                    scene.spec.arm_joints.join(", ")
                )
            })?;
            p.damping[d] += j.damping as f32;
            p.friction[d] += j.friction as f32;
            p.q_offset[d] += j.position_offset as f32;
        }
        Ok(())
    }
}
