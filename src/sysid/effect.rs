//! The candidate effects: each a named change to the model (or to the sensors) with bounded parameters.
//! A new effect is one file in `effects/` implementing [`Effect`], listed in [`library`].

use crate::physics::{JointCorrection, ModelConfig, Params, Scene};

/// One parameter of an effect: name, unit, the bounds a fit searches and a typical scale (for the
/// first grid and for reports).
#[derive(Clone, Copy, Debug)]
pub struct ParamSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub lower: f64,
    pub upper: f64,
}

/// Where an effect acts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// The whole robot or scene (one instance).
    Global,
    /// One arm joint (one instance per joint, named by `joint`).
    ArmJoint,
}

/// What an effect sees of the model when it is applied.
pub struct Ctx<'a> {
    pub scene: &'a Scene<f32>,
    pub physics_dt: f64,
}

/// A measured sample that sensor effects change: joints in the recording's order (arm joints, then
/// the gripper), the end-effector wrench in the robot base frame and the drawer opening.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sample {
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
    pub wrench: [f64; 6],
    pub drawer: Option<f64>,
}

pub trait Effect: Send + Sync {
    fn name(&self) -> &'static str;
    /// One line: what it is physically and how it shows in the residuals.
    fn describe(&self) -> &'static str;
    fn scope(&self) -> Scope;
    fn params(&self) -> &'static [ParamSpec];
    /// Changes the simulator's parameters of one environment; `dof` is the joint's DOF for
    /// [`Scope::ArmJoint`].
    fn apply(&self, _ctx: &Ctx, _dof: Option<usize>, _values: &[f64], _p: &mut Params<f32>) {}
    /// Changes a sample as the robot's sensors would report it (sensor effects only).
    fn apply_sensor(&self, _values: &[f64], _s: &mut Sample) {}
    /// Writes the effect into the model (and nothing of the task's or the learner's settings), so that
    /// every command loading it simulates the corrected model. `joint` is the joint's name for
    /// [`Scope::ArmJoint`].
    fn correct(&self, joint: Option<&str>, values: &[f64], model: &mut ModelConfig) -> anyhow::Result<()>;
    /// The parameter values at which the effect changes nothing.
    fn null(&self) -> Vec<f64> {
        vec![0.0; self.params().len()]
    }
    /// Whether `diagnose` searches for it (some effects only exist to describe a hidden reality).
    fn searched(&self) -> bool {
        true
    }
    /// A property of the robot's servo or sensors that every model of it shares, fitted before the
    /// effects as a nuisance ([`crate::sysid::fit::Searcher::run`]) and never named as an effect.
    fn nuisance(&self) -> bool {
        false
    }
}

/// Every effect, in the order reports list them.
pub fn library() -> Vec<Box<dyn Effect>> {
    use super::effects::*;
    vec![
        Box::new(actuator_delay::ActuatorDelay),
        Box::new(joint_viscous_damping::JointViscousDamping),
        Box::new(joint_coulomb_friction::JointCoulombFriction),
        Box::new(payload::Payload),
        Box::new(gravity_compensation_error::GravityCompensationError),
        Box::new(joint_position_offset::JointPositionOffset),
        Box::new(position_gain_error::PositionGainError),
        Box::new(cabinet_offset::CabinetOffset),
        Box::new(cabinet_yaw::CabinetYaw),
        Box::new(drawer_damping::DrawerDamping),
        Box::new(drawer_friction::DrawerFriction),
        Box::new(force_sensor_bias::ForceSensorBias),
        Box::new(handle_size::HandleSize),
        Box::new(servo_velocity_filter::ServoVelocityFilter),
        Box::new(servo_damping_scale::ServoDampingScale),
    ]
}

pub fn find(name: &str) -> Option<Box<dyn Effect>> {
    library().into_iter().find(|e| e.name() == name)
}

/// The `[[corrections.joints]]` entry of `joint`, created if missing.
pub fn joint_correction<'a>(model: &'a mut ModelConfig, joint: &str) -> &'a mut JointCorrection {
    let j = &mut model.corrections.joints;
    if let Some(i) = j.iter().position(|c| c.joint == joint) {
        return &mut j[i];
    }
    j.push(JointCorrection { joint: joint.into(), ..Default::default() });
    j.last_mut().unwrap()
}
