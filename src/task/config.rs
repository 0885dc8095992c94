//! The `[task]` table: episode, observation and action presets, reward coefficients, randomisation and
//! sensor noise, abstract-state thresholds and the scripted demonstration.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Control steps per episode (500 at 60 Hz in the paper's code).
    pub episode_steps: usize,
    /// The drawer opening (m) at the end of an episode that counts as success.
    pub success_opening: f64,
    /// `released` (16-D observation, 8-D action: seven arm joints and the gripper) or `paper` (16-D
    /// observation, 6-D action; e0 held at its reset angle, gripper closed automatically).
    pub preset: Preset,
    /// Joint-velocity action scale: target += dt * a * action_speed (rad/s per unit action).
    pub action_speed: f64,
    /// What to do with a NaN or infinite action: `error` (name the environment and index) or `zero`
    /// (replace it by zero and count it).
    pub non_finite_actions: NonFinite,
    /// Paper preset: the gripper closes once the grasp point is this close to the handle (m).
    pub auto_grip_distance: f64,
    pub reward: RewardConfig,
    pub randomization: Randomization,
    /// Sensor uncertainty, added to observations only (never to the dynamics).
    pub observation_noise: f64,
    pub abstract_state: AbstractStateConfig,
    pub demo: DemoConfig,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    Released,
    Paper,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum NonFinite {
    Error,
    Zero,
}

/// The released code's shaping terms and their weights.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    pub dist: f64,
    pub rot: f64,
    pub around: f64,
    pub open: f64,
    pub finger: f64,
    pub action_penalty: f64,
    /// Where the grasp point should sit relative to the handle grasp point along the pull axis (m).
    pub dist_offset: f64,
    /// `[opening above (m), bonus]`, the first that applies counts (highest first).
    pub bonus: Vec<[f64; 2]>,
}

/// One randomised quantity: `value + N(mean, std)` (additive) or `value * (1 + N(mean, std))` (scaling).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    pub mean: f64,
    pub std: f64,
}

/// The paper's Table I. `enabled = false` turns every entry off at once.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    pub enabled: bool,
    /// Additive, per world axis x, y, z (m); the cabinet stands on the floor, so z defaults to 0.
    pub cabinet_position: [Noise; 3],
    /// Additive, per action component, every step.
    pub actions: Noise,
    /// Scaling of each Baxter link's rotational inertia.
    pub baxter_inertia: Noise,
    /// Scaling of Baxter's joint damping and Coulomb friction.
    pub baxter_friction: Noise,
    /// Scaling of the drawer's damping and friction and of the contact friction coefficient.
    pub cabinet_friction: Noise,
    /// Scaling of the drawer's mass.
    pub cabinet_mass: Noise,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AbstractStateConfig {
    /// Normal force on each finger pad above which it touches the handle (N).
    pub contact_force: f64,
    /// Drawer speed above which a grasped drawer is being pulled back (m/s).
    pub pull_speed: f64,
}

/// The scripted demonstration: end-effector waypoints relative to the handle along the pull axis.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoConfig {
    /// Steps of each phase: approach to the pre-grasp point, move in to the grasp, pull back.
    pub phase_steps: [usize; 3],
    /// End-effector point relative to the handle bar's axis along the pull axis (m): in front of it,
    /// at it (beyond the bar, inside the fingers), and behind it after the pull.
    pub waypoints: [f64; 3],
    /// Damped-least-squares damping.
    pub lambda: f64,
    /// Steps after arriving at the grasp before pulling (the gripper closes there).
    pub close_steps: usize,
}
