//! The `[twin]` table: the Twin-Net's dataset and training, and the Twin module's rules.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TwinConfig {
    pub dataset: DatasetConfig,
    pub net: TwinNetConfig,
    pub module: ModuleConfig,
}

/// Rollouts on the batched simulator under the task's full randomisation, with what a real robot adds.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// Environments stepped together, and episodes of each, for the training set; the held-out set is
    /// a quarter as many episodes with another seed.
    pub envs: usize,
    pub episodes: usize,
    /// How wrong the policy may be about the handle along the world x axis (the approach axis), drawn
    /// uniformly in +-this per episode (m): early touches and grasps of air, as the Twin module meets them.
    pub belief_error: f64,
    /// Share of episodes with no belief error (the ordinary task).
    pub exact_belief_share: f64,
    /// Lateral belief error (world y), uniform in +-this (m).
    pub lateral_belief_error: f64,
    /// The handle's radius is scaled by a factor drawn uniformly in this range. Default: the model's
    /// handle only, as in the paper (trained on the simulated handle, deployed on a smaller real one).
    /// Thin bars hurt more than they help: the gripper's encoder reads nearly the same on a 19 mm bar
    /// as on air, so a still grasp of one is ambiguous (measured: grasping accuracy 98.7% -> 96.9%).
    pub handle_radius_scale: [f64; 2],
    /// Sensor noise: white noise on the force (N), a per-episode force bias (N, std per axis), joint
    /// position (rad; m for the gripper) and velocity (rad/s) noise.
    pub force_noise: f64,
    pub force_bias: f64,
    pub position_noise: f64,
    pub velocity_noise: f64,
    /// Measurement latency, uniform in 0..=this many control steps per episode.
    pub latency_steps: usize,
    /// What differs from robot to robot and is not the cabinet, drawn per episode, so that the net
    /// keys on touch and not on one robot's way of moving and sensing:
    /// a random walk on the force whose step is drawn in 0..this (N per square-root second)...
    pub force_drift: f64,
    /// ...the arm's inertia that the wrench estimate from joint torques misattributes: a force of m
    /// times the end effector's acceleration, m drawn in +-this (kg)...
    pub inertial_mass: f64,
    /// ...a first-order lag on the measured joint velocities, time constant drawn in 0..this (s),
    /// as a servo that follows more smoothly than the twin's drives...
    pub velocity_lag: f64,
    /// ...and the gripper's reported opening: a scale drawn in this range, an offset in +-this
    /// (fraction of the stroke), and a lag drawn in 0..this (s), as a slower gripper.
    pub gripper_scale: [f64; 2],
    pub gripper_offset: f64,
    pub gripper_lag: f64,
    /// With a trained policy given, the share of environments it drives (the rest run the demonstration).
    pub policy_share: f64,
}

impl Default for DatasetConfig {
    fn default() -> DatasetConfig {
        DatasetConfig {
            envs: 128,
            episodes: 8,
            belief_error: 0.10,
            exact_belief_share: 0.25,
            lateral_belief_error: 0.005,
            handle_radius_scale: [1.0, 1.0],
            force_noise: 0.3,
            force_bias: 0.5,
            position_noise: 0.0005,
            velocity_noise: 0.005,
            latency_steps: 4,
            force_drift: 0.5,
            inertial_mass: 3.0,
            velocity_lag: 0.08,
            gripper_scale: [0.9, 1.05],
            gripper_offset: 0.04,
            gripper_lag: 0.15,
            policy_share: 0.5,
        }
    }
}

/// The paper's Twin-Net: an MLP over the last T condensed observations, trained by negative
/// log-likelihood (Eq. 8).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TwinNetConfig {
    pub hidden: Vec<usize>,
    pub learning_rate: f64,
    pub epochs: usize,
    pub batch_size: usize,
    /// Weigh each class by the inverse of its frequency, so that the short `grasping` phase counts as
    /// much as the long approach.
    pub balance_classes: bool,
}

impl Default for TwinNetConfig {
    fn default() -> TwinNetConfig {
        TwinNetConfig { hidden: vec![64, 64], learning_rate: 1e-3, epochs: 30, batch_size: 512, balance_classes: true }
    }
}

/// When the Twin module acts, and how far it may move the cabinet.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModuleConfig {
    /// Consecutive control steps the measured and simulated abstract states must differ before the
    /// module believes it (noise makes single-step disagreements): for a touch the twin does not have,
    /// which must be answered before the arm presses hard...
    pub persistence: usize,
    /// ...and for a grasp the robot does not have, counted only while the twin pulls the drawer and the
    /// real gripper stands still (a gripper still closing behind the twin's has not missed yet).
    pub persistence_missed_touch: usize,
    /// A step counts toward a disagreement only if the Twin-Net gives the measured state at least this
    /// probability.
    pub confidence: f64,
    /// Control steps after a correction during which the module only watches (the policy replans).
    pub settle_steps: usize,
    /// The most corrections in one episode.
    pub max_corrections: usize,
    /// How far the cabinet may be moved from its nominal place along the approach axis (m).
    pub max_shift: f64,
    /// Resolution of the search for the shift that makes the simulated gripper touch (m).
    pub search_step: f64,
    /// Where the real gripper closed on air: how far beyond the current estimate to look next (m).
    pub probe: f64,
    /// Where the policy plans again from after a correction: `real_pose` (where the real arm is, the
    /// quickest) or `start_pose` (the episode's start pose, which a learned policy knows best; the arm
    /// is led back there at the loop's speed limit).
    pub replan_from: ReplanFrom,
    /// A touch the twin lacks must come with a force change (from the bias calibrated on the approach)
    /// of this many times the calibrated noise's norm: at 4, Gaussian noise passes it about once in
    /// 10^10 readings, so what passes is a force, not the sensor.
    pub evidence_sigmas: f64,
    /// ...and of at least this much (N), whatever the calibration says: the approach is slow, and the
    /// estimate from joint torques does not model the arm's own inertia, which the faster policy
    /// shows as a few newtons in free space. A touch that matters presses the position drives into the
    /// cabinet, tens of newtons within a tenth of a second.
    pub min_touch_force: f64,
    /// A correction is undone if the corrected twin has touched the cabinet for this long (s) and the
    /// robot has felt nothing: no force change, no grip. Covers the arm's lag behind the twin and the
    /// gripper's closing.
    pub confirm_within: f64,
    /// The gripper's finger joint in the joint states, read where the robot publishes no gripper state
    /// (Baxter does: `/robot/end_effector/<side>_gripper/state`, which is preferred). Default: the
    /// model's finger joint name.
    pub finger_joint: Option<String>,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ReplanFrom {
    RealPose,
    StartPose,
}

impl Default for ModuleConfig {
    fn default() -> ModuleConfig {
        ModuleConfig {
            persistence: 2,
            confidence: 0.9,
            persistence_missed_touch: 30,
            settle_steps: 20,
            max_corrections: 4,
            max_shift: 0.15,
            search_step: 0.001,
            probe: 0.10,
            replan_from: ReplanFrom::StartPose,
            evidence_sigmas: 4.0,
            min_touch_force: 5.0,
            confirm_within: 1.5,
            finger_joint: None,
        }
    }
}
