//! What the twin loop needs from a robot, real or emulated: send joint position targets and gripper
//! commands, receive time-stamped joint states and the end-effector wrench, and keep time.

/// Joint states as measured (Baxter's `/robot/joint_states`: every joint of the robot, by name).
#[derive(Clone, Debug, serde::Serialize)]
pub struct JointFeedback {
    /// Header sequence number and stamp (s, the robot's clock).
    pub seq: u32,
    pub stamp: f64,
    /// When it arrived (s, the loop's clock: [`Robot::now`]).
    pub received: f64,
    pub names: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// The end-effector wrench as the robot estimates it (Baxter: from its joint torques), robot base frame.
#[derive(Clone, Debug, serde::Serialize)]
pub struct WrenchFeedback {
    pub seq: u32,
    pub stamp: f64,
    pub received: f64,
    /// N and N m.
    pub force: [f64; 3],
    pub torque: [f64; 3],
}

/// The electric gripper as Baxter reports it (`baxter_core_msgs/EndEffectorState` on
/// `/robot/end_effector/<side>_gripper/state`): the opening in percent of travel and two flags. A real
/// Baxter's joint states carry no finger joint, so this is the gripper's only measured opening.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GripperFeedback {
    pub stamp: f64,
    pub received: f64,
    /// 0 closed, 100 open.
    pub position_percent: f64,
    /// Closed on something: the fingers stopped before closing fully.
    pub gripping: bool,
    /// Closed on nothing: the fingers closed fully.
    pub missed: bool,
}

#[derive(Clone, Debug, serde::Serialize)]
pub enum Feedback {
    Joints(JointFeedback),
    Wrench(WrenchFeedback),
    Gripper(GripperFeedback),
}

impl Feedback {
    pub fn received(&self) -> f64 {
        match self {
            Feedback::Joints(j) => j.received,
            Feedback::Wrench(w) => w.received,
            Feedback::Gripper(g) => g.received,
        }
    }
}

/// What the loop sets on the robot at the start and gives back at the end.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct RobotSettings {
    /// Baxter leaves position mode and holds its angles when no command arrives for this long (s).
    pub command_timeout: f64,
    /// Fraction of each joint's maximum speed position mode may use (0..1).
    pub speed_ratio: f64,
}

/// A robot the twin loop drives. The robot owns the clock: [`Robot::now`] and [`Robot::wait_until`] are
/// wall-clock time for a real robot and simulated time for an in-process emulation, so the same loop runs
/// in real time over ROS and as fast as the CPU allows in tests.
pub trait Robot {
    fn describe(&self) -> String;
    /// Applies `settings` before the first command.
    fn start(&mut self, settings: &RobotSettings) -> anyhow::Result<()>;
    /// Position targets (rad) for the named arm joints, in position mode.
    fn send_joint_positions(&mut self, names: &[String], positions: &[f64]) -> anyhow::Result<()>;
    /// Gripper position, 0 closed .. 100 open.
    fn send_gripper(&mut self, position_percent: f64) -> anyhow::Result<()>;
    /// Everything that arrived since the last call, in arrival order.
    fn receive(&mut self) -> anyhow::Result<Vec<Feedback>>;
    /// Seconds on the loop's clock.
    fn now(&self) -> f64;
    /// Returns at `t` on the loop's clock (at once if it is past).
    fn wait_until(&mut self, t: f64) -> anyhow::Result<()>;
    /// Gives back what [`Robot::start`] changed; called whatever way the loop ended.
    fn finish(&mut self) -> anyhow::Result<()>;
}
