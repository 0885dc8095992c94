//! The ROS `Robot`: Baxter over ROS 1. Publishes position-mode joint commands and gripper commands,
//! subscribes to the joint states and the endpoint state, and sets the command timeout and speed ratio
//! on start (restoring Baxter's defaults on finish: Baxter does not publish its current values, so the
//! documented defaults are what can be given back).

use super::msgs::{baxter_core_msgs, seconds, sensor_msgs, std_msgs};
use super::topics::{Topics, GRIPPER_ID, POSITION_MODE};
use crate::twin::robot::{Feedback, GripperFeedback, JointFeedback, Robot, RobotSettings, WrenchFeedback};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Baxter's defaults, given back on finish.
pub const DEFAULT_SETTINGS: RobotSettings = RobotSettings { command_timeout: 0.2, speed_ratio: 0.3 };

pub struct RosRobot {
    topics: Topics,
    epoch: Instant,
    command: rosrust::Publisher<baxter_core_msgs::JointCommand>,
    gripper: rosrust::Publisher<baxter_core_msgs::EndEffectorCommand>,
    timeout: rosrust::Publisher<std_msgs::Float64>,
    speed: rosrust::Publisher<std_msgs::Float64>,
    inbox: Arc<Mutex<Vec<Feedback>>>,
    _subscribers: Vec<rosrust::Subscriber>,
    last_gripper: Option<f64>,
    gripper_sequence: u32,
    /// How long to wait for Baxter (or the emulator) to subscribe to the commands.
    pub connect_timeout: Duration,
    started: bool,
    last_nodelay: Instant,
}

impl RosRobot {
    /// Publishers and subscribers for `side`'s arm; [`super::topics::init`] must have run.
    pub fn new(side: &str) -> anyhow::Result<RosRobot> {
        let topics = Topics::new(side);
        let epoch = Instant::now();
        let ros = |what: &str, e: rosrust::error::Error| anyhow::anyhow!("ROS: {what}: {e}");
        // Queue of one: a late command is worth nothing once a newer one exists (as baxter_interface).
        let command = rosrust::publish(&topics.joint_command, 1).map_err(|e| ros(&topics.joint_command, e))?;
        let gripper = rosrust::publish(&topics.gripper_command, 10).map_err(|e| ros(&topics.gripper_command, e))?;
        let mut timeout = rosrust::publish(&topics.command_timeout, 1).map_err(|e| ros(&topics.command_timeout, e))?;
        let mut speed = rosrust::publish(&topics.speed_ratio, 1).map_err(|e| ros(&topics.speed_ratio, e))?;
        timeout.set_latching(true);
        speed.set_latching(true);
        let inbox: Arc<Mutex<Vec<Feedback>>> = Arc::default();
        let received = move || epoch.elapsed().as_secs_f64();
        let b = inbox.clone();
        let joints = rosrust::subscribe(&topics.joint_states, 100, move |m: sensor_msgs::JointState| {
            let f = JointFeedback {
                seq: m.header.seq,
                stamp: seconds(&m.header.stamp),
                received: received(),
                names: m.name,
                position: m.position,
                velocity: m.velocity,
                effort: m.effort,
            };
            b.lock().unwrap().push(Feedback::Joints(f));
        })
        .map_err(|e| ros(&topics.joint_states, e))?;
        let b = inbox.clone();
        let endpoint = rosrust::subscribe(&topics.endpoint_state, 100, move |m: baxter_core_msgs::EndpointState| {
            let (f, t) = (&m.wrench.force, &m.wrench.torque);
            let w = WrenchFeedback {
                seq: m.header.seq,
                stamp: seconds(&m.header.stamp),
                received: received(),
                force: [f.x, f.y, f.z],
                torque: [t.x, t.y, t.z],
            };
            b.lock().unwrap().push(Feedback::Wrench(w));
        })
        .map_err(|e| ros(&topics.endpoint_state, e))?;
        let b = inbox.clone();
        let grip = rosrust::subscribe(&topics.gripper_state, 10, move |m: baxter_core_msgs::EndEffectorState| {
            let g = GripperFeedback {
                stamp: seconds(&m.timestamp),
                received: received(),
                position_percent: m.position as f64,
                gripping: m.gripping == 1,
                missed: m.missed == 1,
            };
            b.lock().unwrap().push(Feedback::Gripper(g));
        })
        .map_err(|e| ros(&topics.gripper_state, e))?;
        Ok(RosRobot {
            topics,
            epoch,
            command,
            gripper,
            timeout,
            speed,
            inbox,
            _subscribers: vec![joints, endpoint, grip],
            last_gripper: None,
            gripper_sequence: 0,
            connect_timeout: Duration::from_secs(10),
            started: false,
            last_nodelay: Instant::now(),
        })
    }

    fn settings(&self, s: &RobotSettings) -> anyhow::Result<()> {
        let send = |p: &rosrust::Publisher<std_msgs::Float64>, topic: &str, v: f64| {
            p.send(std_msgs::Float64 { data: v }).map_err(|e| anyhow::anyhow!("ROS: publishing {topic}: {e}"))
        };
        send(&self.timeout, &self.topics.command_timeout, s.command_timeout)?;
        send(&self.speed, &self.topics.speed_ratio, s.speed_ratio)
    }
}

impl Robot for RosRobot {
    fn describe(&self) -> String {
        format!("Baxter over ROS ({}, master {})", self.topics.joint_command, std::env::var("ROS_MASTER_URI").unwrap_or_default())
    }

    fn start(&mut self, settings: &RobotSettings) -> anyhow::Result<()> {
        // `wait_for_subscribers` returns at once when there are none, so poll the count. Only the
        // command topic is required: the settings are latched and reach a late subscriber.
        let t0 = Instant::now();
        while self.command.subscriber_count() == 0 {
            anyhow::ensure!(
                t0.elapsed() < self.connect_timeout,
                "nobody subscribed to {} within {:.0} s: is Baxter (or `simtwin emulate`) running on this master?",
                self.topics.joint_command,
                self.connect_timeout.as_secs_f64()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        let t1 = Instant::now();
        while (self.speed.subscriber_count() == 0 || self.timeout.subscriber_count() == 0)
            && t1.elapsed() < Duration::from_secs(1)
        {
            std::thread::sleep(Duration::from_millis(10));
        }
        if self.speed.subscriber_count() == 0 || self.timeout.subscriber_count() == 0 {
            eprintln!(
                "deploy: warning: nobody subscribes to {} or {}; the robot may keep its own speed ratio and command timeout",
                self.topics.speed_ratio, self.topics.command_timeout
            );
        }
        super::topics::tcp_nodelay();
        self.settings(settings)?;
        self.started = true;
        Ok(())
    }

    fn send_joint_positions(&mut self, names: &[String], positions: &[f64]) -> anyhow::Result<()> {
        let m = baxter_core_msgs::JointCommand { mode: POSITION_MODE, command: positions.to_vec(), names: names.to_vec() };
        self.command.send(m).map_err(|e| anyhow::anyhow!("ROS: publishing {}: {e}", self.topics.joint_command))
    }

    fn send_gripper(&mut self, position_percent: f64) -> anyhow::Result<()> {
        // The gripper takes goals, not a stream: send only when the goal changes.
        if self.last_gripper.is_some_and(|g| (g - position_percent).abs() < 0.5) {
            return Ok(());
        }
        self.last_gripper = Some(position_percent);
        self.gripper_sequence += 1;
        let m = baxter_core_msgs::EndEffectorCommand {
            id: GRIPPER_ID,
            command: baxter_core_msgs::EndEffectorCommand::CMD_GO.into(),
            args: format!("{{\"position\": {position_percent:.1}}}"),
            sender: "simtwin".into(),
            sequence: self.gripper_sequence,
        };
        self.gripper.send(m).map_err(|e| anyhow::anyhow!("ROS: publishing {}: {e}", self.topics.gripper_command))
    }

    fn receive(&mut self) -> anyhow::Result<Vec<Feedback>> {
        // Connections come up over the first moments (and again if a peer reconnects).
        if self.last_nodelay.elapsed() > Duration::from_millis(500) {
            super::topics::tcp_nodelay();
            self.last_nodelay = Instant::now();
        }
        Ok(std::mem::take(&mut *self.inbox.lock().unwrap()))
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn wait_until(&mut self, t: f64) -> anyhow::Result<()> {
        super::topics::sleep_until(self.epoch + Duration::from_secs_f64(t.max(0.0)));
        Ok(())
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        if self.started {
            self.settings(&DEFAULT_SETTINGS)?;
            // Latched values reach late subscribers; give the connection a moment before the node goes.
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(())
    }
}
