//! What a scene is made of, by name: which URDFs, where they stand, which joints play which role and
//! which collision elements touch. Read from the `[scene]` table of the config.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Robot URDF, relative to `assets/` unless absolute.
    pub robot_urdf: String,
    pub cabinet_urdf: String,
    /// Robot base in the world: position (m) and yaw about world z (rad).
    pub robot_base: [f64; 3],
    pub robot_yaw: f64,
    /// Cabinet base in the world (nominal; environments may shift it).
    pub cabinet_base: [f64; 3],
    pub cabinet_yaw: f64,
    /// Arm joints in action order.
    pub arm_joints: Vec<String>,
    /// The gripper's driven finger joint (its mirror follows through the URDF mimic).
    pub gripper_joint: String,
    pub drawer_joint: String,
    /// Link whose origin is the end-effector point (Baxter's `right_gripper` endpoint).
    pub endpoint_link: String,
    /// Collision element pairs `[robot side, cabinet side]` that the solver collides.
    pub contact_pairs: Vec<[String; 2]>,
}
