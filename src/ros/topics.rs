//! Baxter's topic names for one arm (baxter_interface 1.2.0).

#[derive(Clone, Debug)]
pub struct Topics {
    pub joint_command: String,
    pub joint_states: String,
    pub endpoint_state: String,
    pub command_timeout: String,
    pub speed_ratio: String,
    pub gripper_command: String,
    pub gripper_state: String,
}

impl Topics {
    /// `side`: `right` or `left`.
    pub fn new(side: &str) -> Topics {
        Topics {
            joint_command: format!("/robot/limb/{side}/joint_command"),
            joint_states: "/robot/joint_states".into(),
            endpoint_state: format!("/robot/limb/{side}/endpoint_state"),
            command_timeout: format!("/robot/limb/{side}/joint_command_timeout"),
            speed_ratio: format!("/robot/limb/{side}/set_speed_ratio"),
            gripper_command: format!("/robot/end_effector/{side}_gripper/command"),
            gripper_state: format!("/robot/end_effector/{side}_gripper/state"),
        }
    }
}

/// Baxter's position mode in `JointCommand.mode`.
pub const POSITION_MODE: i32 = 1;
/// The electric gripper's end-effector id.
pub const GRIPPER_ID: u32 = 65538;

/// Starts this process's ROS node (once per process), without rosrust's own Ctrl-C handler so that the
/// caller's handler can stop commanding first. Names the environment variables to set when it fails.
pub fn init(name: &str) -> anyhow::Result<()> {
    if rosrust::is_initialized() {
        return Ok(());
    }
    rosrust::try_init_with_options(name, false).map_err(|e| {
        anyhow::anyhow!(
            "cannot start the ROS node '{name}': {e}; is a ROS master running at ROS_MASTER_URI={}? (set ROS_MASTER_URI, and ROS_IP to this machine's address)",
            std::env::var("ROS_MASTER_URI").unwrap_or_else(|_| "(unset: http://localhost:11311)".into())
        )
    })
}

/// Sleeps until `deadline` on a monotonic clock: the thread sleeps to within a millisecond, then
/// yields until the deadline, for sub-millisecond periods without burning a core.
pub fn sleep_until(deadline: std::time::Instant) {
    let now = std::time::Instant::now();
    if deadline <= now {
        return;
    }
    let left = deadline - now;
    if left > std::time::Duration::from_micros(1500) {
        std::thread::sleep(left - std::time::Duration::from_micros(1000));
    }
    while std::time::Instant::now() < deadline {
        std::thread::yield_now();
    }
}
