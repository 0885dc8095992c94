//! `simtwin emulate`: a ROS node that behaves like Baxter on the topics the bridge uses. It runs the
//! emulated Baxter of `twin::emulator` (the CPU simulator with its own hidden reality) in real time at
//! 100 Hz: accepts position-mode joint commands (refusing unknown joint names, with a message saying
//! which), honours the command timeout and the speed ratio, serves the gripper, and publishes the joint
//! states, the endpoint state (pose and the wrench estimated from joint torques) and the gripper state.

use super::msgs::{baxter_core_msgs, sensor_msgs, std_msgs};
use super::topics::Topics;
use crate::twin::emulator::BaxterEmulator;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Clone, Debug)]
pub struct EmulateConfig {
    pub side: String,
    /// Stop after this long (s).
    pub duration: Option<f64>,
    /// Stop once this long (s) has passed without a command, after the first one.
    pub exit_after_idle: Option<f64>,
}

#[derive(Default)]
struct Inbox {
    commands: Vec<baxter_core_msgs::JointCommand>,
    grippers: Vec<baxter_core_msgs::EndEffectorCommand>,
    timeout: Option<f64>,
    speed_ratio: Option<f64>,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EmulateSummary {
    pub seconds: f64,
    pub periods: u64,
    pub overruns: u64,
    pub commands_accepted: u64,
    pub commands_refused: u64,
    /// The first refusals, with why.
    pub refusals: Vec<String>,
    /// Times the arm left position mode because no command came within the timeout.
    pub command_timeouts: u64,
    pub speed_ratio: f64,
    pub command_timeout: f64,
    pub gripper_commands: u64,
    /// The true drawer opening (m): at the end and the largest.
    pub final_opening: f64,
    pub max_opening: f64,
}

fn ros_time(t: f64) -> rosrust::Time {
    rosrust::Time::from_nanos((t * 1e9) as i64)
}

/// `{"position": 42.0}` out of a gripper command's JSON arguments.
fn gripper_position(args: &str) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_str(args).ok()?;
    v.get("position")?.as_f64()
}

/// Runs the node until `stop` is set, the duration is over or the client has gone idle.
pub fn run(emulator: &mut BaxterEmulator, cfg: &EmulateConfig, stop: &AtomicBool) -> anyhow::Result<EmulateSummary> {
    let topics = Topics::new(&cfg.side);
    let ros = |what: &str, e: rosrust::error::Error| anyhow::anyhow!("ROS: {what}: {e}");
    let inbox: Arc<Mutex<Inbox>> = Arc::default();
    let b = inbox.clone();
    let _commands = rosrust::subscribe(&topics.joint_command, 100, move |m: baxter_core_msgs::JointCommand| {
        b.lock().unwrap().commands.push(m);
    })
    .map_err(|e| ros(&topics.joint_command, e))?;
    let b = inbox.clone();
    let _grippers = rosrust::subscribe(&topics.gripper_command, 100, move |m: baxter_core_msgs::EndEffectorCommand| {
        b.lock().unwrap().grippers.push(m);
    })
    .map_err(|e| ros(&topics.gripper_command, e))?;
    let b = inbox.clone();
    let _timeout = rosrust::subscribe(&topics.command_timeout, 10, move |m: std_msgs::Float64| {
        b.lock().unwrap().timeout = Some(m.data);
    })
    .map_err(|e| ros(&topics.command_timeout, e))?;
    let b = inbox.clone();
    let _speed = rosrust::subscribe(&topics.speed_ratio, 10, move |m: std_msgs::Float64| {
        b.lock().unwrap().speed_ratio = Some(m.data);
    })
    .map_err(|e| ros(&topics.speed_ratio, e))?;
    let joint_pub =
        rosrust::publish::<sensor_msgs::JointState>(&topics.joint_states, 100).map_err(|e| ros(&topics.joint_states, e))?;
    let endpoint_pub = rosrust::publish::<baxter_core_msgs::EndpointState>(&topics.endpoint_state, 100)
        .map_err(|e| ros(&topics.endpoint_state, e))?;
    let gripper_pub = rosrust::publish::<baxter_core_msgs::EndEffectorState>(&topics.gripper_state, 10)
        .map_err(|e| ros(&topics.gripper_state, e))?;

    let period = emulator.period();
    let mut summary = EmulateSummary::default();
    let epoch = Instant::now();
    let wall0 = rosrust::now();
    let wall0 = super::msgs::seconds(&wall0);
    let mut last_command: Option<Instant> = None;
    let mut last_gripper = (0u32, String::new(), String::new());
    let mut k: u64 = 0;
    eprintln!(
        "emulate: Baxter's {} arm on {} at {:.0} Hz",
        cfg.side,
        std::env::var("ROS_MASTER_URI").unwrap_or_default(),
        1.0 / period
    );
    while !stop.load(Ordering::Relaxed) && rosrust::is_ok() {
        let elapsed = epoch.elapsed().as_secs_f64();
        if cfg.duration.is_some_and(|d| elapsed >= d) {
            break;
        }
        if let (Some(idle), Some(t)) = (cfg.exit_after_idle, last_command) {
            if t.elapsed().as_secs_f64() > idle {
                break;
            }
        }
        if k % 50 == 0 {
            super::topics::tcp_nodelay();
        }
        let taken = std::mem::take(&mut *inbox.lock().unwrap());
        if let Some(t) = taken.timeout {
            emulator.set_command_timeout(t);
        }
        if let Some(r) = taken.speed_ratio {
            emulator.set_speed_ratio(r);
        }
        for c in &taken.commands {
            match emulator.command(c.mode, &c.names, &c.command) {
                Ok(()) => last_command = Some(Instant::now()),
                Err(e) => {
                    // Once per distinct reason, not at 100 Hz.
                    let msg = format!("refused: {e}");
                    if !summary.refusals.contains(&msg) {
                        eprintln!("emulate: {msg}");
                        if summary.refusals.len() < 16 {
                            summary.refusals.push(msg);
                        }
                    }
                }
            }
        }
        for g in &taken.grippers {
            summary.gripper_commands += 1;
            match (g.command.as_str(), gripper_position(&g.args)) {
                ("go", Some(p)) => emulator.set_gripper(p),
                ("grip", _) => emulator.set_gripper(0.0),
                ("release", _) => emulator.set_gripper(100.0),
                _ => {}
            }
            last_gripper = (g.sequence, g.command.clone(), g.sender.clone());
        }
        emulator.step()?;
        let stamp = wall0 + emulator.time;
        let (js, w) = emulator.measure(stamp);
        let header = std_msgs::Header { stamp: ros_time(stamp), ..Default::default() };
        // seq 0: the publisher numbers the messages, as roscpp does.
        joint_pub
            .send(sensor_msgs::JointState {
                header: header.clone(),
                name: js.names,
                position: js.position,
                velocity: js.velocity,
                effort: js.effort,
            })
            .map_err(|e| ros(&topics.joint_states, e))?;
        let (p, q) = emulator.endpoint_pose();
        let mut ep = baxter_core_msgs::EndpointState { header: header.clone(), ..Default::default() };
        (ep.pose.position.x, ep.pose.position.y, ep.pose.position.z) = (p[0], p[1], p[2]);
        (ep.pose.orientation.w, ep.pose.orientation.x, ep.pose.orientation.y, ep.pose.orientation.z) = (q[0], q[1], q[2], q[3]);
        (ep.wrench.force.x, ep.wrench.force.y, ep.wrench.force.z) = (w.force[0], w.force[1], w.force[2]);
        (ep.wrench.torque.x, ep.wrench.torque.y, ep.wrench.torque.z) = (w.torque[0], w.torque[1], w.torque[2]);
        endpoint_pub.send(ep).map_err(|e| ros(&topics.endpoint_state, e))?;
        if k % 10 == 0 {
            let g = emulator.gripper_state(stamp);
            let m = baxter_core_msgs::EndEffectorState {
                timestamp: ros_time(stamp),
                id: super::topics::GRIPPER_ID,
                enabled: 1,
                calibrated: 1,
                ready: 1,
                moving: 0,
                gripping: g.gripping as u8,
                missed: g.missed as u8,
                error: 0,
                reverse: 0,
                position: g.position_percent as f32,
                force: 0.0,
                state: String::new(),
                command: last_gripper.1.clone(),
                command_sender: last_gripper.2.clone(),
                command_sequence: last_gripper.0,
            };
            gripper_pub.send(m).map_err(|e| ros(&topics.gripper_state, e))?;
        }
        k += 1;
        let mut next = epoch + Duration::from_secs_f64(k as f64 * period);
        let now = Instant::now();
        if now > next + Duration::from_secs_f64(period) {
            // Behind by more than a period: skip ahead rather than burst.
            let skip = ((now - next).as_secs_f64() / period).floor() as u64;
            summary.overruns += skip;
            k += skip;
            next = epoch + Duration::from_secs_f64(k as f64 * period);
        }
        super::topics::sleep_until(next);
    }
    summary.seconds = epoch.elapsed().as_secs_f64();
    summary.periods = k;
    summary.commands_accepted = emulator.accepted;
    summary.commands_refused = emulator.refused;
    summary.command_timeouts = emulator.timeouts;
    summary.speed_ratio = emulator.speed_ratio;
    summary.command_timeout = emulator.command_timeout;
    summary.final_opening = emulator.opening();
    summary.max_opening = emulator.max_opening;
    Ok(summary)
}
