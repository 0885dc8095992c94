//! An emulated Baxter: a second simulator instance with its own hidden parameters that behaves like
//! Baxter's position mode on its interface (joint commands by name, the command timeout, the speed
//! ratio, the electric gripper's percentage, joint states and the end-effector wrench estimated from
//! joint torques, with sensor noise). The in-process [`EmulatedRobot`] and the `simtwin emulate` ROS node
//! both drive this one core, so the fast tests and the ROS tests exercise the same robot.

use super::robot::{Feedback, GripperFeedback, JointFeedback, Robot, RobotSettings, WrenchFeedback};
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::step::base_transform;
use crate::physics::ModelConfig;
use crate::physics::{control_step, Params, Scene, State};
use crate::sysid::effect::Sample;
use crate::sysid::reality::Reality;
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct EmulatorConfig {
    /// Control and publishing period (s): Baxter's SDK default of 100 Hz.
    pub period: f64,
    /// Baxter's defaults until a client sets them.
    pub command_timeout: f64,
    pub speed_ratio: f64,
    /// Added to the task's reset pose to give the arm's pose at power-on (rad, arm joint order), so the
    /// slow move to the start pose is exercised.
    pub start_offset: Vec<f64>,
    /// The name under which the gripper's finger joint appears in the joint states; `None`, as on a
    /// real Baxter, whose joint states carry no finger joint: the opening is then only on the gripper's
    /// end-effector state.
    pub finger_joint: Option<String>,
    pub servo: ServoModel,
    pub sensor: SensorModel,
}

impl Default for EmulatorConfig {
    fn default() -> EmulatorConfig {
        EmulatorConfig {
            period: 0.01,
            command_timeout: 0.2,
            speed_ratio: 0.3,
            start_offset: vec![0.1, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0],
            finger_joint: None,
            servo: ServoModel::default(),
            sensor: SensorModel::default(),
        }
    }
}

/// How the arm's servos follow a position command, beyond what the twin's drives model. The default
/// adds nothing: the emulator's servos are then the twin's own (PD drives behind Baxter's speed ratio).
/// The other settings make a robot whose servo structure the twin does not share, as a real arm's is not.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoModel {
    /// A command takes effect this long after it arrives (s): the controller's and transport's delay.
    pub delay: f64,
    /// The drive target follows the rate-limited command through a first-order lag with this time
    /// constant (s); 0: no lag.
    pub lag: f64,
    /// The drives' stiffness and damping times this (the arm's joints only).
    pub gain_scale: f64,
    /// The gripper's drive target moves at most this fraction of the stroke per second; `None`: at once.
    pub gripper_speed: Option<f64>,
}

impl Default for ServoModel {
    fn default() -> ServoModel {
        ServoModel { delay: 0.0, lag: 0.0, gain_scale: 1.0, gripper_speed: None }
    }
}

/// What the robot's sensors add beyond the hidden reality's noise: the endpoint force's calibration
/// error and drift (Baxter's wrench is estimated from joint torques and wanders with temperature and
/// cable loads), and the gripper's reported opening.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// A constant force error (N, robot base frame).
    pub force_bias: [f64; 3],
    /// A random walk on the force (N per square-root second, per axis).
    pub force_drift: f64,
    /// White noise on the force (N, per axis), on top of the reality's.
    pub force_noise: f64,
    /// The gripper's reported opening is `offset + scale x` the true one (percent), clamped to 0..100.
    pub gripper_scale: f64,
    pub gripper_offset: f64,
    /// Whether the gripper's state sets `gripping` and `missed` (Baxter's does; a stand-in may report
    /// only the opening).
    pub gripper_flags: bool,
    /// Keys the drift and the noise.
    pub seed: u64,
}

impl Default for SensorModel {
    fn default() -> SensorModel {
        SensorModel {
            force_bias: [0.0; 3],
            force_drift: 0.0,
            force_noise: 0.0,
            gripper_scale: 1.0,
            gripper_offset: 0.0,
            gripper_flags: true,
            seed: 0,
        }
    }
}

/// Which robot an emulator plays: `baxter`, whose servos and sensors are the twin's own model, or
/// `other`, a Baxter that differs from the twin in servo structure and sensing
/// ([`EmulatorConfig::other_robot`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotModel {
    #[default]
    Baxter,
    Other,
}

impl RobotModel {
    pub fn config(self, seed: u64) -> EmulatorConfig {
        match self {
            RobotModel::Baxter => EmulatorConfig::default(),
            RobotModel::Other => EmulatorConfig::other_robot(seed),
        }
    }
}

impl EmulatorConfig {
    /// A Baxter that is not the twin: its servos lag and are softer, its commands are delayed, its
    /// gripper is slower and reads off, its force estimate is biased, drifts and is noisier, and its
    /// joint states carry no finger joint. What each robot of a lab differs by and the twin does not
    /// model; the Twin module must hold on it (the tests and `transfer --robot other` use it).
    pub fn other_robot(seed: u64) -> EmulatorConfig {
        EmulatorConfig {
            servo: ServoModel { delay: 0.03, lag: 0.05, gain_scale: 0.6, gripper_speed: Some(1.5) },
            sensor: SensorModel {
                force_bias: [2.5, -1.5, 4.0],
                force_drift: 0.4,
                force_noise: 0.8,
                gripper_scale: 0.95,
                gripper_offset: 2.0,
                gripper_flags: true,
                seed,
            },
            ..EmulatorConfig::default()
        }
    }
}

/// Why a command was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CommandError {
    #[error("joint command names unknown joint '{0}'; this arm's joints are {1}")]
    UnknownJoint(String, String),
    #[error("joint command has {names} names but {values} values")]
    Length { names: usize, values: usize },
    #[error("joint command mode {0}: only position mode (1) is emulated")]
    Mode(i32),
    #[error("joint command for {0} is {1}, not a finite angle")]
    NonFinite(String, f64),
}

pub struct BaxterEmulator {
    scene: Arc<Scene<f32>>,
    params: Params<f32>,
    state: State<f32>,
    physics_dt: f32,
    substeps: usize,
    cfg: EmulatorConfig,
    /// The hidden reality: its effects are in `params`, its sensor effects and noise apply to what is
    /// measured.
    reality: Reality,
    pub arm_names: Vec<String>,
    /// The command being followed (rad, arm order); `None` while out of position mode, holding.
    command: Option<Vec<f64>>,
    /// The last command received, and the commands received but not yet in effect (with when they
    /// take effect): the servo's delay.
    received: Option<Vec<f64>>,
    pending: std::collections::VecDeque<(f64, Vec<f64>)>,
    /// The rate-limited command before the servo's lag (rad, arm order), and the gripper drive's target.
    servo_target: Vec<f32>,
    gripper_target: f32,
    /// The force sensor's drift (N) and the draws that move it and add its noise.
    drift: [f64; 3],
    sensor_draws: crate::backend::random::Draws,
    last_command: f64,
    pub command_timeout: f64,
    pub speed_ratio: f64,
    gripper_percent: f64,
    pub time: f64,
    joint_seq: u32,
    endpoint_seq: u32,
    pub accepted: u64,
    pub refused: u64,
    pub timeouts: u64,
    pub max_opening: f64,
}

impl BaxterEmulator {
    /// The robot of `model`'s scene with `reality`'s hidden effects (the format of `--reality`).
    pub fn new(model: &ModelConfig, reality: &Reality, ecfg: EmulatorConfig) -> anyhow::Result<Self> {
        let (scene, mut params) = model.build()?;
        reality.apply_to_params(&scene, model.physics.physics_dt(), &mut params)?;
        let servo = &ecfg.servo;
        anyhow::ensure!(
            servo.delay >= 0.0 && servo.lag >= 0.0 && servo.gain_scale > 0.0 && servo.gripper_speed.is_none_or(|v| v > 0.0),
            "emulated robot: the servo model needs delay >= 0, lag >= 0, gain_scale > 0 and a positive gripper speed (got {servo:?})"
        );
        for &d in &scene.arm_dofs {
            params.kp[d] *= servo.gain_scale as f32;
            params.kd[d] *= servo.gain_scale as f32;
        }
        let scene = Arc::new(scene);
        let mut q = scene.reset_configuration();
        anyhow::ensure!(ecfg.start_offset.len() == scene.arm_dofs.len(), "emulator start offset: one value per arm joint");
        for (i, &d) in scene.arm_dofs.iter().enumerate() {
            let dof = &scene.tree.dofs[d];
            q[d] = (q[d] + ecfg.start_offset[i] as f32).clamp(dof.lower, dof.upper);
        }
        let substeps = ((ecfg.period / model.physics.physics_dt()).round() as usize).max(1);
        let physics_dt = (ecfg.period / substeps as f64) as f32;
        let arm_names = scene.arm_dofs.iter().map(|&d| scene.tree.dofs[d].name.clone()).collect();
        let servo_target = scene.arm_dofs.iter().map(|&d| q[d]).collect();
        let gripper_target = q[scene.gripper_dof];
        let sensor_draws = crate::backend::random::Draws::new(ecfg.sensor.seed, 0, 0, crate::backend::random::Stream::Emulator);
        Ok(BaxterEmulator {
            received: None,
            pending: std::collections::VecDeque::new(),
            servo_target,
            gripper_target,
            drift: [0.0; 3],
            sensor_draws,
            state: State::at_rest(&q),
            scene,
            params,
            physics_dt,
            substeps,
            reality: reality.clone(),
            arm_names,
            command: None,
            last_command: f64::NEG_INFINITY,
            command_timeout: ecfg.command_timeout,
            speed_ratio: ecfg.speed_ratio,
            gripper_percent: 100.0,
            time: 0.0,
            joint_seq: 0,
            endpoint_seq: 0,
            accepted: 0,
            refused: 0,
            timeouts: 0,
            max_opening: 0.0,
            cfg: ecfg,
        })
    }

    pub fn period(&self) -> f64 {
        self.cfg.period
    }

    /// A position-mode command: joint names and angles, as in `baxter_core_msgs/JointCommand`. Joints
    /// not named keep their previous command.
    pub fn command(&mut self, mode: i32, names: &[String], positions: &[f64]) -> Result<(), CommandError> {
        let result = self.check_command(mode, names, positions);
        let idx = match result {
            Ok(idx) => idx,
            Err(e) => {
                self.refused += 1;
                return Err(e);
            }
        };
        let mut c = self.received.clone().unwrap_or_else(|| self.arm_q());
        for (k, &i) in idx.iter().enumerate() {
            c[i] = positions[k];
        }
        self.received = Some(c.clone());
        self.pending.push_back((self.time + self.cfg.servo.delay, c));
        self.last_command = self.time;
        self.accepted += 1;
        Ok(())
    }

    fn check_command(&self, mode: i32, names: &[String], positions: &[f64]) -> Result<Vec<usize>, CommandError> {
        if mode != 1 {
            return Err(CommandError::Mode(mode));
        }
        if names.len() != positions.len() {
            return Err(CommandError::Length { names: names.len(), values: positions.len() });
        }
        names
            .iter()
            .zip(positions)
            .map(|(n, &p)| {
                let i = self.arm_names.iter().position(|a| a == n);
                let i = i.ok_or_else(|| CommandError::UnknownJoint(n.clone(), self.arm_names.join(", ")))?;
                if !p.is_finite() {
                    return Err(CommandError::NonFinite(n.clone(), p));
                }
                Ok(i)
            })
            .collect()
    }

    pub fn set_gripper(&mut self, percent: f64) {
        if percent.is_finite() {
            self.gripper_percent = percent.clamp(0.0, 100.0);
        }
    }

    pub fn set_speed_ratio(&mut self, r: f64) {
        if r.is_finite() {
            self.speed_ratio = r.clamp(0.0, 1.0);
        }
    }

    pub fn set_command_timeout(&mut self, t: f64) {
        if t.is_finite() && t > 0.0 {
            self.command_timeout = t;
        }
    }

    fn arm_q(&self) -> Vec<f64> {
        self.scene.arm_dofs.iter().map(|&d| self.state.q[d] as f64).collect()
    }

    /// One period: position mode moves each joint's target toward its command at the speed ratio of the
    /// joint's maximum speed (then through the servo model's lag); after the command timeout the arm
    /// holds where it is.
    pub fn step(&mut self) -> anyhow::Result<()> {
        if self.received.is_some() && self.time - self.last_command > self.command_timeout {
            (self.command, self.received) = (None, None);
            self.pending.clear();
            self.timeouts += 1;
            for (i, &d) in self.scene.arm_dofs.iter().enumerate() {
                self.state.q_target[d] = self.state.q[d];
                self.servo_target[i] = self.state.q[d];
            }
        }
        while self.pending.front().is_some_and(|(due, _)| *due <= self.time + 1e-9) {
            self.command = self.pending.pop_front().map(|(_, c)| c);
        }
        let servo = &self.cfg.servo;
        let follow = if servo.lag > 0.0 { 1.0 - (-self.cfg.period / servo.lag).exp() } else { 1.0 } as f32;
        if let Some(c) = &self.command {
            for (i, &d) in self.scene.arm_dofs.iter().enumerate() {
                let dof = &self.scene.tree.dofs[d];
                let max_step = (self.speed_ratio * dof.velocity as f64 * self.cfg.period) as f32;
                let wanted = (c[i] as f32).clamp(dof.lower, dof.upper);
                let s = &mut self.servo_target[i];
                *s += (wanted - *s).clamp(-max_step, max_step);
                let t = &mut self.state.q_target[d];
                *t += follow * (*s - *t);
            }
        }
        let g = &self.scene.tree.dofs[self.scene.gripper_dof];
        let goal = g.lower + (self.gripper_percent / 100.0) as f32 * (g.upper - g.lower);
        self.gripper_target = match servo.gripper_speed {
            Some(v) => {
                let max_step = (v * self.cfg.period) as f32 * (g.upper - g.lower);
                self.gripper_target + (goal - self.gripper_target).clamp(-max_step, max_step)
            }
            None => goal,
        };
        self.state.q_target[self.scene.gripper_dof] = self.gripper_target;
        control_step(&self.scene, &self.params, &mut self.state, self.physics_dt, self.substeps)
            .map_err(|e| anyhow::anyhow!("emulated robot: the simulator failed at t = {:.2} s: {e}", self.time))?;
        self.time += self.cfg.period;
        let walk = self.cfg.sensor.force_drift * self.cfg.period.sqrt();
        if walk > 0.0 {
            for d in self.drift.iter_mut() {
                *d += walk * self.sensor_draws.normal() as f64;
            }
        }
        self.max_opening = self.max_opening.max(self.opening());
        Ok(())
    }

    /// The true drawer opening (m): what the experiment is judged by, never sent to the loop.
    pub fn opening(&self) -> f64 {
        self.state.q[self.scene.drawer_dof] as f64
    }

    /// One measurement as Baxter reports it: the joint states (every joint by name, the other arm and
    /// the head at rest, the right arm in Baxter's alphabetical order) and the wrench estimated from joint
    /// torques (robot base frame), with the reality's sensor effects and noise. `stamp`: the robot's clock.
    pub fn measure(&mut self, stamp: f64) -> (JointFeedback, WrenchFeedback) {
        let mut dofs = self.scene.arm_dofs.clone();
        dofs.push(self.scene.gripper_dof);
        let w = self.state.estimated_wrench;
        let mut sample = Sample {
            position: dofs.iter().map(|&d| self.state.q[d] as f64).collect(),
            velocity: dofs.iter().map(|&d| self.state.qd[d] as f64).collect(),
            effort: dofs.iter().map(|&d| self.state.tau_actuator[d] as f64).collect(),
            wrench: w.map(|x| x as f64),
            drawer: None,
        };
        self.joint_seq += 1;
        self.reality.apply_to_sample(self.joint_seq as u64, &mut sample);
        let mut order: Vec<usize> = (0..self.arm_names.len()).collect();
        order.sort_by(|&a, &b| self.arm_names[a].cmp(&self.arm_names[b]));
        if self.cfg.finger_joint.is_some() {
            order.push(self.arm_names.len());
        }
        let mut names = vec!["head_nod".to_string(), "head_pan".to_string()];
        names.extend(["e0", "e1", "s0", "s1", "w0", "w1", "w2"].map(|j| format!("left_{j}")));
        let rest = names.len();
        let (mut position, mut velocity, mut effort) = (vec![0.0; rest], vec![0.0; rest], vec![0.0; rest]);
        for i in order {
            let name = match &self.cfg.finger_joint {
                Some(finger) if i == self.arm_names.len() => finger.clone(),
                _ => self.scene.tree.dofs[dofs[i]].name.clone(),
            };
            names.push(name);
            position.push(sample.position[i]);
            velocity.push(sample.velocity[i]);
            effort.push(sample.effort[i]);
        }
        let js = JointFeedback { seq: self.joint_seq, stamp, received: stamp, names, position, velocity, effort };
        self.endpoint_seq += 1;
        let ws = sample.wrench;
        let sensor = &self.cfg.sensor;
        let mut force = [ws[0], ws[1], ws[2]];
        for (i, f) in force.iter_mut().enumerate() {
            *f += sensor.force_bias[i] + self.drift[i];
            if sensor.force_noise > 0.0 {
                *f += sensor.force_noise * self.sensor_draws.normal() as f64;
            }
        }
        let wf = WrenchFeedback { seq: self.endpoint_seq, stamp, received: stamp, force, torque: [ws[3], ws[4], ws[5]] };
        (js, wf)
    }

    /// The end effector's pose in the robot base frame: position (m) and quaternion (w, x, y, z).
    pub fn endpoint_pose(&self) -> ([f64; 3], [f64; 4]) {
        let roots = [base_transform(&self.params.robot_base), base_transform(&self.params.cabinet_base)];
        let mut kin = Kinematics::default();
        forward_kinematics(&self.scene.tree, &roots, &self.state.q, &mut kin);
        let ee = kin.x[self.scene.endpoint_body];
        let ee = crate::physics::math::Transform { rot: ee.rot, pos: ee.point(self.scene.endpoint_local) };
        let local = roots[0].inverse().compose(&ee);
        (local.pos.to_array().map(|v| v as f64), local.quat_wxyz())
    }

    /// The gripper as its end-effector state reports it: the opening (with the sensor model's scale
    /// and offset), and whether a closed gripper holds something (it stopped short of closing) or
    /// closed on nothing.
    pub fn gripper_state(&self, stamp: f64) -> GripperFeedback {
        let g = &self.scene.tree.dofs[self.scene.gripper_dof];
        let q = self.state.q[self.scene.gripper_dof];
        let percent = (100.0 * (q - g.lower) / (g.upper - g.lower)).clamp(0.0, 100.0) as f64;
        let sensor = &self.cfg.sensor;
        let closing = self.gripper_percent < 50.0;
        let settled = self.state.qd[self.scene.gripper_dof].abs() < 0.01 * (g.upper - g.lower);
        GripperFeedback {
            stamp,
            received: stamp,
            position_percent: (sensor.gripper_offset + sensor.gripper_scale * percent).clamp(0.0, 100.0),
            gripping: sensor.gripper_flags && closing && settled && percent > 1.0,
            missed: sensor.gripper_flags && closing && settled && percent <= 1.0,
        }
    }
}

/// Faults an in-process emulated robot can inject, to provoke each safety stop in tests.
#[derive(Clone, Debug, Default)]
pub struct Faults {
    /// From this time on (s), no feedback is delivered.
    pub silent_after: Option<f64>,
    /// From this time on, the measured force has this much added along x (N).
    pub force_spike: Option<(f64, f64)>,
    /// From the first time to the second, the measured force has this much added along x (N): a
    /// knock that no contact of the arm's own explains.
    pub force_pulse: Option<(f64, f64, f64)>,
    /// At this time, one joint position reads NaN.
    pub nan_at: Option<f64>,
    /// From this time on, joint states name `right_e1` as `right_elbow`.
    pub rename_at: Option<f64>,
    /// From this time on, the joint states report the positions of that moment and no velocity: an
    /// arm that no longer follows its commands (held back, or stalled), whose feedback still flows.
    pub stuck_after: Option<f64>,
}

/// The emulated Baxter inside the process, on simulated time: [`Robot::wait_until`] steps it, so a test
/// runs the loop as fast as the CPU allows. Feedback arrives the instant it is measured.
pub struct EmulatedRobot {
    pub emulator: BaxterEmulator,
    pub faults: Faults,
    /// Feedback reaches the loop this long after it is measured (s): the network and the robot's own
    /// filtering, which a real Baxter has and the loop must live with.
    pub latency: f64,
    /// Measured, not yet delivered: (arrival time, feedback).
    in_flight: std::collections::VecDeque<(f64, Feedback)>,
    inbox: Vec<Feedback>,
    settings: Option<RobotSettings>,
    /// Commands refused (unknown names and the like), with why.
    pub refusals: Vec<String>,
    /// The positions [`Faults::stuck_after`] holds the joint states at.
    stuck_at: Option<Vec<f64>>,
}

impl EmulatedRobot {
    pub fn new(emulator: BaxterEmulator) -> EmulatedRobot {
        EmulatedRobot::with_faults(emulator, Faults::default())
    }

    pub fn with_faults(emulator: BaxterEmulator, faults: Faults) -> EmulatedRobot {
        let mut r = EmulatedRobot {
            emulator,
            faults,
            latency: 0.0,
            in_flight: std::collections::VecDeque::new(),
            inbox: Vec::new(),
            settings: None,
            refusals: Vec::new(),
            stuck_at: None,
        };
        r.publish();
        r
    }

    fn publish(&mut self) {
        let t = self.emulator.time;
        if self.faults.silent_after.is_some_and(|s| t >= s) {
            self.deliver();
            return;
        }
        let (mut js, mut w) = self.emulator.measure(t);
        if self.faults.nan_at.is_some_and(|s| (t - s).abs() < 0.5 * self.emulator.period()) {
            let last = js.position.len() - 2;
            js.position[last] = f64::NAN;
        }
        if self.faults.stuck_after.is_some_and(|s| t >= s) {
            let held = self.stuck_at.get_or_insert_with(|| js.position.clone());
            js.position.clone_from(held);
            js.velocity.iter_mut().for_each(|v| *v = 0.0);
        }
        if self.faults.rename_at.is_some_and(|s| t >= s) {
            for n in js.names.iter_mut().filter(|n| *n == "right_e1") {
                *n = "right_elbow".into();
            }
        }
        if let Some((s, f)) = self.faults.force_spike {
            if t >= s {
                w.force[0] += f;
            }
        }
        if let Some((s, e, f)) = self.faults.force_pulse {
            if (s..e).contains(&t) {
                w.force[0] += f;
            }
        }
        let mut g = self.emulator.gripper_state(t);
        let arrival = t + self.latency;
        (js.received, w.received, g.received) = (arrival, arrival, arrival);
        self.in_flight.push_back((arrival, Feedback::Joints(js)));
        self.in_flight.push_back((arrival, Feedback::Wrench(w)));
        self.in_flight.push_back((arrival, Feedback::Gripper(g)));
        self.deliver();
    }

    /// Moves what has arrived by now into the inbox, in order.
    fn deliver(&mut self) {
        let now = self.emulator.time + 1e-9;
        while self.in_flight.front().is_some_and(|(a, _)| *a <= now) {
            let (_, f) = self.in_flight.pop_front().unwrap();
            self.inbox.push(f);
        }
    }
}

impl Robot for EmulatedRobot {
    fn describe(&self) -> String {
        "in-process emulated Baxter".into()
    }

    fn start(&mut self, settings: &RobotSettings) -> anyhow::Result<()> {
        self.settings = Some(*settings);
        self.emulator.set_command_timeout(settings.command_timeout);
        self.emulator.set_speed_ratio(settings.speed_ratio);
        Ok(())
    }

    fn send_joint_positions(&mut self, names: &[String], positions: &[f64]) -> anyhow::Result<()> {
        if let Err(e) = self.emulator.command(1, names, positions) {
            self.refusals.push(e.to_string());
        }
        Ok(())
    }

    fn send_gripper(&mut self, position_percent: f64) -> anyhow::Result<()> {
        self.emulator.set_gripper(position_percent);
        Ok(())
    }

    fn receive(&mut self) -> anyhow::Result<Vec<Feedback>> {
        Ok(std::mem::take(&mut self.inbox))
    }

    fn now(&self) -> f64 {
        self.emulator.time
    }

    fn wait_until(&mut self, t: f64) -> anyhow::Result<()> {
        let period = self.emulator.period();
        while self.emulator.time + period <= t + 1e-9 {
            self.emulator.step()?;
            self.publish();
        }
        Ok(())
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        // Baxter's defaults back, as the ROS robot does.
        self.emulator.set_command_timeout(0.2);
        self.emulator.set_speed_ratio(0.3);
        Ok(())
    }
}
