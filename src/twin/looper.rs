//! The twin loop: the policy runs in the twin simulator in real time, the robot follows the simulated
//! arm's joint positions at 100 Hz, and every measured sample goes, beside the simulated one, to the
//! observers. Before the policy starts, the arm is moved slowly to the simulator's start pose: the
//! policy was trained from that pose, and resetting the simulator to wherever the arm happens to be
//! would start it outside what it learned. Every command passes the safety clamps and every sample the
//! safety checks; a failed check ends the loop at once, with nothing more sent. The task ends when the
//! twin's drawer is fully open: the arm then holds still rather than pull against the drawer's stop.
//! The same loop plays a command file instead of a policy ([`play_script`]: `simtwin excite`'s
//! identification trajectory on the robot, through the same approach, clamps and stops).

use super::metrics::{Timing, TimingReport};
use super::observer::{Observer, Phase, Sample};
use super::policy::Policy;
use super::robot::{Feedback, GripperFeedback, JointFeedback, Robot, RobotSettings, WrenchFeedback};
use super::safety::{arm_state, check_wrench, CommandLimiter, SafetyConfig, SequenceTracker, Stop};
use super::sim::TwinSim;
use std::sync::atomic::{AtomicBool, Ordering};

/// The default of [`LoopConfig::wait_for_arm`] (rad): above the twin's own servo's tracking error (the
/// emulated Baxter, which follows as the twin does, stays within 0.034 rad of the commands of the
/// demonstration, p99 0.032), so that a robot that follows as the twin expects never waits.
pub const WAIT_FOR_ARM: f64 = 0.04;

/// How long the arm holds still (s) after the task is done, so the robot settles on the last command.
pub const DONE_HOLD: f64 = 0.5;

#[derive(Clone, Debug)]
pub struct LoopConfig {
    /// Command rate (Hz): Baxter's SDK default.
    pub rate_hz: f64,
    pub settings: RobotSettings,
    pub safety: SafetyConfig,
    /// How long the policy phase lasts (s); `None`: until the policy's episode ends (a correction of
    /// the twin starts a new one). After the episode the simulator holds its last state and the arm
    /// keeps following it.
    pub duration: Option<f64>,
    /// How long to wait for the first joint state and wrench (s).
    pub first_feedback_timeout: f64,
    /// Hold the arm still once the twin's drawer is fully open (see [`DONE_HOLD`]); false: the policy
    /// runs on to the end of its episode.
    pub hold_when_done: bool,
    /// How long the arm rests at the start pose before the policy starts (s): free-space feedback at
    /// rest, on which observers calibrate (the Twin module's force bias and noise).
    pub rest_before_policy: f64,
    /// The twin waits for the robot (rad): the twin's clock runs with the loop's while the arm's
    /// largest joint error from the last command is within this, and while the arm is on its way
    /// (moving toward the command) slows as the error grows and stops at twice it, so that on a robot
    /// whose servos lag more than the twin's the simulated hand does not close on a handle the real
    /// hand has not reached; it also stops while the robot's gripper is still on its way to its
    /// command (see `gripper_moving`), so that the twin does not pull before the real fingers have
    /// closed. Never more than `MAX_WAIT` at a stretch. `None`: the twin runs on the loop's clock.
    pub wait_for_arm: Option<f64>,
    /// A script starts once the arm has stopped (its speed under `ARM_MOVING`) within this of the
    /// script's first command (rad), as well as once it is within the approach tolerance: an
    /// identification measures how far the arm stands from its commands (an unknown payload, a
    /// compensation error), so it waits for the arm to settle rather than to arrive. `None`: the
    /// approach tolerance alone, as for a policy.
    pub settle_tolerance: Option<f64>,
}

impl Default for LoopConfig {
    fn default() -> LoopConfig {
        LoopConfig {
            rate_hz: 100.0,
            settings: RobotSettings { command_timeout: 0.2, speed_ratio: 0.5 },
            safety: SafetyConfig::default(),
            duration: None,
            first_feedback_timeout: 5.0,
            hold_when_done: true,
            rest_before_policy: 1.0,
            wait_for_arm: Some(WAIT_FOR_ARM),
            settle_tolerance: None,
        }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct LoopReport {
    pub robot: String,
    pub policy: String,
    /// Why the loop stopped early; `None` if it ran to its end.
    pub stop: Option<Stop>,
    pub approach_seconds: f64,
    pub policy_seconds: f64,
    pub commands: u64,
    pub sim_steps: usize,
    pub sim_opening: f64,
    pub clamped_to_limits: u64,
    pub clamped_to_speed: u64,
    pub joint_states: SequenceTracker,
    pub endpoint_states: SequenceTracker,
    /// Largest measured end-effector force (N).
    pub max_measured_force: f64,
    /// When the twin's drawer was first fully open (s into the policy phase): from then on the arm
    /// held still.
    pub task_done_at: Option<f64>,
    /// How far the twin's clock fell behind the loop's while it waited for the arm (s; see
    /// [`LoopConfig::wait_for_arm`]).
    pub twin_waited_s: f64,
    /// The largest difference between a command and the twin's arm pose it was sent for (rad): the
    /// holding offset of the twin's model ([`TwinSim::holding_command`]); zero with the nominal model.
    pub holding_offset_max_rad: f64,
    /// How far the measured hand (the twin's forward kinematics at the measured joints) stood from the
    /// twin's hand over the policy phase (mm).
    pub hand_tracking_mm: super::metrics::Percentiles,
    /// The largest joint error from the start pose when the policy (or script) began (rad).
    pub start_error_rad: f64,
    pub timing: TimingReport,
}

struct Latest {
    joints: Option<JointFeedback>,
    wrench: Option<WrenchFeedback>,
    gripper: Option<GripperFeedback>,
    q: Vec<f64>,
    qd: Vec<f64>,
    joint_tracker: SequenceTracker,
    wrench_tracker: SequenceTracker,
    max_force: f64,
}

impl Latest {
    fn take(&mut self, fb: &[Feedback], names: &[String], safety: &SafetyConfig) -> Result<(), Stop> {
        for f in fb {
            match f {
                Feedback::Joints(j) => {
                    self.joint_tracker.see(j.seq, j.stamp);
                    let (q, qd) = arm_state(names, j)?;
                    (self.q, self.qd) = (q, qd);
                    self.joints = Some(j.clone());
                }
                Feedback::Wrench(w) => {
                    self.wrench_tracker.see(w.seq, w.stamp);
                    check_wrench(safety, w)?;
                    let f = w.force.iter().map(|x| x * x).sum::<f64>().sqrt();
                    self.max_force = self.max_force.max(f);
                    self.wrench = Some(w.clone());
                }
                Feedback::Gripper(g) => self.gripper = Some(g.clone()),
            }
        }
        Ok(())
    }

    /// Age by arrival on the loop's clock, not by header stamp, so that an offset between the robot's
    /// clock and this machine's cannot hide stale feedback or fake it.
    fn stale(&self, now: f64, limit: f64) -> Result<(), Stop> {
        let check = |topic: &str, received: Option<f64>| match received {
            Some(r) if now - r > limit => Err(Stop::Stale { topic: topic.into(), age: now - r, limit }),
            _ => Ok(()),
        };
        check("joint states", self.joints.as_ref().map(|j| j.received))?;
        check("endpoint state", self.wrench.as_ref().map(|w| w.received))
    }
}

/// Arm position commands at a fixed rate, played instead of a policy: the arm approaches the first
/// command, rests there, then follows the commands (linearly interpolated to the loop's ticks) to the
/// last one. The twin is not stepped meanwhile; the gripper holds the twin's start opening.
#[derive(Clone, Debug)]
pub struct Script {
    /// Positions (rad) for the twin's arm joints, in their order.
    pub commands: Vec<Vec<f64>>,
    /// Commands per second.
    pub rate: f64,
}

impl Script {
    /// The script's length (s).
    pub fn duration(&self) -> f64 {
        self.commands.len().saturating_sub(1) as f64 / self.rate
    }

    /// The commanded positions `t` seconds in (held at the ends).
    pub fn at(&self, t: f64) -> Vec<f64> {
        let x = (t * self.rate).clamp(0.0, self.commands.len().saturating_sub(1) as f64);
        let i = (x.floor() as usize).min(self.commands.len().saturating_sub(2));
        let w = x - i as f64;
        let (a, b) = (&self.commands[i], &self.commands[(i + 1).min(self.commands.len() - 1)]);
        a.iter().zip(b).map(|(a, b)| a + w * (b - a)).collect()
    }
}

/// What moves the arm in the loop's second phase.
enum Driver<'a> {
    /// A policy in the twin simulator; the arm follows the simulated arm.
    Policy(&'a mut dyn Policy),
    /// A command file; the arm follows it.
    Script(&'a Script),
}

/// Runs the loop to its end or to a safety stop; `robot.finish()` is called either way. An `Err` is a
/// failure of the machinery (the simulator, the transport), not a safety stop.
pub fn run_loop(
    robot: &mut dyn Robot,
    twin: &mut TwinSim,
    policy: &mut dyn Policy,
    observers: &mut [&mut dyn Observer],
    cfg: &LoopConfig,
    interrupt: &AtomicBool,
) -> anyhow::Result<LoopReport> {
    run_driven(robot, twin, Driver::Policy(policy), observers, cfg, interrupt)
}

/// The loop with `script` in the policy's place (its phase is [`Phase::Policy`] in the samples), to the
/// script's end or a safety stop. `twin` gives the arm's joint names, limits and the gripper opening.
pub fn play_script(
    robot: &mut dyn Robot,
    twin: &mut TwinSim,
    script: &Script,
    observers: &mut [&mut dyn Observer],
    cfg: &LoopConfig,
    interrupt: &AtomicBool,
) -> anyhow::Result<LoopReport> {
    anyhow::ensure!(
        script.rate > 0.0 && !script.commands.is_empty() && script.commands.iter().all(|c| c.len() == twin.arm_names.len()),
        "the script needs at least one command of {} arm positions and a positive rate",
        twin.arm_names.len()
    );
    anyhow::ensure!(script.commands.iter().flatten().all(|x| x.is_finite()), "the script's commands must be finite numbers");
    run_driven(robot, twin, Driver::Script(script), observers, cfg, interrupt)
}

fn run_driven(
    robot: &mut dyn Robot,
    twin: &mut TwinSim,
    driver: Driver,
    observers: &mut [&mut dyn Observer],
    cfg: &LoopConfig,
    interrupt: &AtomicBool,
) -> anyhow::Result<LoopReport> {
    robot.start(&cfg.settings)?;
    let result = run_inner(robot, twin, driver, observers, cfg, interrupt);
    let finished = robot.finish();
    let report = result?;
    finished?;
    Ok(report)
}

fn run_inner(
    robot: &mut dyn Robot,
    twin: &mut TwinSim,
    mut driver: Driver,
    observers: &mut [&mut dyn Observer],
    cfg: &LoopConfig,
    interrupt: &AtomicBool,
) -> anyhow::Result<LoopReport> {
    let period = 1.0 / cfg.rate_hz;
    let names = twin.arm_names.clone();
    let scene = twin.env.scene.clone();
    let (lower, upper) =
        scene.arm_dofs.iter().map(|&d| (scene.tree.dofs[d].lower as f64, scene.tree.dofs[d].upper as f64)).unzip();
    let mut limiter = CommandLimiter::new(names.clone(), lower, upper, cfg.safety.limit_margin);
    let mut latest = Latest {
        joints: None,
        wrench: None,
        gripper: None,
        q: Vec::new(),
        qd: Vec::new(),
        joint_tracker: SequenceTracker::default(),
        wrench_tracker: SequenceTracker::default(),
        max_force: 0.0,
    };
    let mut timing = Timing::default();
    let mut report = LoopReport {
        robot: robot.describe(),
        policy: match &driver {
            Driver::Policy(p) => p.name(),
            Driver::Script(s) => format!("script ({} commands at {} Hz)", s.commands.len(), s.rate),
        },
        stop: None,
        approach_seconds: 0.0,
        policy_seconds: 0.0,
        commands: 0,
        sim_steps: 0,
        sim_opening: 0.0,
        task_done_at: None,
        clamped_to_limits: 0,
        clamped_to_speed: 0,
        joint_states: SequenceTracker::default(),
        endpoint_states: SequenceTracker::default(),
        max_measured_force: 0.0,
        twin_waited_s: 0.0,
        holding_offset_max_rad: 0.0,
        hand_tracking_mm: super::metrics::Percentiles::of(&[], 1.0),
        start_error_rad: 0.0,
        timing: timing.report(period),
    };

    // Wait for the arm to speak before commanding it; what arrives meanwhile goes to the first sample.
    let t_begin = robot.now();
    let mut arrived: Vec<Feedback> = Vec::new();
    loop {
        let fb = robot.receive()?;
        let taken = latest.take(&fb, &names, &cfg.safety);
        arrived.extend(fb);
        if let Err(stop) = taken {
            report.stop = Some(stop);
            return Ok(finish(report, &latest, &limiter, &timing, twin, period));
        }
        if latest.joints.is_some() && latest.wrench.is_some() {
            break;
        }
        if robot.now() - t_begin > cfg.first_feedback_timeout || interrupt.load(Ordering::Relaxed) {
            let got = |b: bool| if b { "received" } else { "nothing" };
            report.stop = Some(Stop::Start {
                detail: format!(
                    "no feedback within {:.1} s (joint states: {}, endpoint state: {}); is the robot (or `simtwin emulate`) running on this master?",
                    cfg.first_feedback_timeout,
                    got(latest.joints.is_some()),
                    got(latest.wrench.is_some())
                ),
            });
            return Ok(finish(report, &latest, &limiter, &timing, twin, period));
        }
        let t = robot.now() + period;
        robot.wait_until(t)?;
    }

    // Where the arm should stand, and the command that stands it there: under a policy, the command
    // that holds the twin's pose on a robot that is the twin's model (the pose itself with the nominal
    // model); a script's commands are sent as written (they are what an identification recorded).
    let command_for = |twin: &TwinSim, pose: &[f64], driver: &Driver| match driver {
        Driver::Policy(_) => twin.holding_command(pose),
        Driver::Script(_) => pose.to_vec(),
    };
    let start_pose = match &driver {
        Driver::Policy(_) => twin.start_pose(),
        Driver::Script(s) => s.commands[0].clone(),
    };
    let start_command = command_for(twin, &start_pose, &driver);
    let mut previous = latest.q.clone();
    // The twin's arm pose of the last command: where the model expects the measured arm.
    let mut expected = latest.q.clone();
    let mut hand_errors = Vec::new();
    let mut phase = Phase::Approach;
    let t0 = robot.now();
    let mut policy_start = f64::NAN;
    let mut at_start_since: Option<f64> = None;
    // The twin's time into the policy phase and the loop time it was last advanced at.
    let (mut twin_clock, mut twin_clock_at) = (0.0, f64::NAN);
    // The gripper command of the last tick, and the target it last moved to and since when.
    let mut previous_gripper = twin.gripper_percent();
    let mut waiting_since: Option<f64> = None;
    let (mut gripper_target, mut gripper_target_since) = (previous_gripper, f64::NEG_INFINITY);
    let mut tick: u64 = 0;
    loop {
        let now = robot.now();
        let fb = robot.receive()?;
        let checked = latest
            .take(&fb, &names, &cfg.safety)
            .and_then(|_| latest.stale(now, cfg.safety.stale_after))
            .and_then(|_| if interrupt.load(Ordering::Relaxed) { Err(Stop::Interrupted) } else { Ok(()) });
        arrived.extend(fb);
        if let Err(stop) = checked {
            report.stop = Some(stop);
            break;
        }
        let wanted = match phase {
            Phase::Approach => {
                // At the start when the arm stands where the model says the start command holds it
                // (or, for a script with a settle tolerance, has stopped near it).
                let error = latest.q.iter().zip(&start_pose).map(|(q, s)| (q - s).abs()).fold(0.0, f64::max);
                let still = latest.qd.iter().map(|v| v * v).sum::<f64>().sqrt() < ARM_MOVING;
                let settled = matches!(driver, Driver::Script(_)) && cfg.settle_tolerance.is_some_and(|t| error < t && still);
                let at_start = (error < cfg.safety.approach_tolerance || settled)
                    && previous.iter().zip(&start_command).all(|(c, s)| (c - s).abs() < 1e-9);
                if at_start && now - *at_start_since.get_or_insert(now) < cfg.rest_before_policy {
                    expected = start_pose.clone();
                    start_command.clone()
                } else if at_start {
                    phase = Phase::Policy;
                    policy_start = now;
                    twin_clock_at = now;
                    report.approach_seconds = now - t0;
                    report.start_error_rad = error;
                    expected = match &driver {
                        Driver::Policy(_) => twin.arm_positions_at(0.0),
                        Driver::Script(s) => s.at(0.0),
                    };
                    command_for(twin, &expected, &driver)
                } else if now - t0 > cfg.safety.approach_timeout {
                    report.stop = Some(Stop::Start {
                        detail: format!(
                            "the arm did not reach the start pose within {:.0} s (largest error {:.3} rad)",
                            cfg.safety.approach_timeout, error
                        ),
                    });
                    break;
                } else {
                    let step = cfg.safety.approach_speed * period;
                    let ramp: Vec<f64> =
                        previous.iter().zip(&start_command).map(|(c, s)| c + (s - c).clamp(-step, step)).collect();
                    expected = ramp.clone();
                    ramp
                }
            }
            Phase::Policy => {
                let tp = now - policy_start;
                match &mut driver {
                    Driver::Script(s) => {
                        if tp > s.duration() {
                            report.policy_seconds = tp;
                            break;
                        }
                        expected = s.at(tp);
                        expected.clone()
                    }
                    Driver::Policy(policy) => {
                        let mut pace = cfg.wait_for_arm.map_or(1.0, |tolerance| {
                            let error = latest.q.iter().zip(&expected).map(|(q, c)| (q - c).abs()).fold(0.0, f64::max);
                            // Waited for only while it is on its way: an arm held back by what the
                            // twin lacks (a cabinet nearer than the twin's) stands still, and then
                            // the twin goes on, so that the touch shows and the module can correct.
                            let toward: f64 =
                                latest.qd.iter().zip(latest.q.iter().zip(&expected)).map(|(v, (q, c))| v * (c - q)).sum();
                            let speed = latest.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
                            let error = if toward > 0.0 && speed > ARM_MOVING { error } else { 0.0 };
                            let gripper_behind = latest
                                .gripper
                                .as_ref()
                                .is_some_and(|g| gripper_moving(g, previous_gripper, now - gripper_target_since));
                            if gripper_behind {
                                0.0
                            } else {
                                pace(error, tolerance)
                            }
                        });
                        // Whatever holds the robot back, the twin waits at most `MAX_WAIT` at a stretch.
                        if pace < 1.0 {
                            if now - *waiting_since.get_or_insert(now) > MAX_WAIT {
                                pace = 1.0;
                            }
                        } else {
                            waiting_since = None;
                        }
                        twin_clock += (now - twin_clock_at) * pace;
                        twin_clock_at = now;
                        report.twin_waited_s = tp - twin_clock;
                        // Once the twin's drawer is fully open the policy stops and the arm holds
                        // where the task ended: for `DONE_HOLD` seconds, then the loop ends (with a
                        // set duration, until it runs out).
                        if cfg.hold_when_done && report.task_done_at.is_none() && twin.drawer_fully_open() {
                            report.task_done_at = Some(tp);
                        }
                        let held_long_enough = report.task_done_at.is_some_and(|t| tp - t >= DONE_HOLD);
                        // Without a set duration, the policy's episode ends the loop; a replan after a
                        // correction gives it a new one.
                        if cfg.duration.map_or(twin.finished() || held_long_enough, |d| tp >= d) {
                            report.policy_seconds = tp;
                            break;
                        }
                        if report.task_done_at.is_none() {
                            twin.advance_to(twin_clock, &mut **policy)?;
                        }
                        if latest.q.len() == expected.len() {
                            let (real, sim) = (twin.hand_position(&latest.q), twin.hand_position(&expected));
                            hand_errors.push((0..3).map(|i| (real[i] - sim[i]).powi(2)).sum::<f64>().sqrt());
                        }
                        expected = twin.arm_positions_at(twin_clock);
                        let command = twin.holding_command(&expected);
                        let held = command.iter().zip(&expected).map(|(c, q)| (c - q).abs()).fold(0.0, f64::max);
                        report.holding_offset_max_rad = report.holding_offset_max_rad.max(held);
                        command
                    }
                }
            }
        };
        let command = match limiter.limit(&wanted, &previous, cfg.safety.max_joint_speed * period) {
            Ok(c) => c,
            Err(stop) => {
                report.stop = Some(stop);
                break;
            }
        };
        // Where the model expects the arm under the command actually sent (the clamps applied): the
        // command less its holding offset, which with the nominal model is the command itself.
        expected = command.iter().zip(&wanted).zip(&expected).map(|((c, w), p)| c - (w - p)).collect();
        let gripper = twin.gripper_percent();
        if (gripper - gripper_target).abs() > GRIPPER_TOLERANCE {
            (gripper_target, gripper_target_since) = (gripper, now);
        }
        previous_gripper = gripper;
        robot.send_joint_positions(&names, &command)?;
        robot.send_gripper(gripper)?;
        let sent = robot.now();
        timing.sends.push(sent);
        if let Some(j) = &latest.joints {
            timing.latency.push(sent - j.received);
        }
        report.commands += 1;
        let simulated = twin.simulated();
        let sample = Sample {
            tick,
            t: sent,
            phase,
            names: &names,
            command: &command,
            gripper_percent: gripper,
            arrived: &arrived,
            joints: latest.joints.as_ref(),
            measured_q: &latest.q,
            measured_qd: &latest.qd,
            wrench: latest.wrench.as_ref(),
            gripper: latest.gripper.as_ref(),
            simulated: &simulated,
        };
        for o in observers.iter_mut() {
            o.observe(&sample, twin)?;
        }
        arrived.clear();
        previous = command;
        tick += 1;
        // Absolute deadlines, so that the rate does not drift; a loop more than a period late skips the
        // ticks it missed rather than bursting to catch up.
        let mut next = t0 + tick as f64 * period;
        let late = robot.now() - next;
        if late > period {
            let skip = (late / period).floor() as u64;
            timing.overruns += skip;
            tick += skip;
            next = t0 + tick as f64 * period;
        }
        robot.wait_until(next)?;
    }
    for o in observers.iter_mut() {
        o.end(&arrived)?;
    }
    if report.policy_seconds == 0.0 && policy_start.is_finite() {
        report.policy_seconds = robot.now() - policy_start;
    }
    report.hand_tracking_mm = super::metrics::Percentiles::of(&hand_errors, 1e3);
    Ok(finish(report, &latest, &limiter, &timing, twin, period))
}

/// How far (percent of travel) the reported gripper opening may be from its command and count as there:
/// a robot's reported opening has its own offset and scale (a few percent).
const GRIPPER_TOLERANCE: f64 = 10.0;

/// The longest the twin waits for the gripper after its command moved (s): a slow gripper's full
/// stroke, so that a gripper that stalls without saying so does not hold the twin for ever.
const GRIPPER_WAIT: f64 = 2.0;

/// Whether the robot's gripper is still on its way to `command` (percent), `since` seconds after the
/// command moved there: its reported opening is off by more than [`GRIPPER_TOLERANCE`], it has not
/// said that it settled (closed on something, or closed on nothing), and [`GRIPPER_WAIT`] has not
/// passed. While it is, the twin waits (see [`LoopConfig::wait_for_arm`]): a policy that pulls as it
/// closes would otherwise pull the real hand away before the real fingers have closed.
fn gripper_moving(g: &GripperFeedback, command: f64, since: f64) -> bool {
    (g.position_percent - command).abs() > GRIPPER_TOLERANCE && !g.gripping && !g.missed && since < GRIPPER_WAIT
}

/// Below this joint speed (rad/s, the norm over the arm) the arm is not on its way to its command.
const ARM_MOVING: f64 = 0.05;

/// The longest the twin waits at a stretch (s), for the arm or the gripper.
const MAX_WAIT: f64 = 2.0;

/// How fast the twin's clock runs (0..1) with the arm `error` rad from the last command: in step up to
/// `tolerance`, slowing linearly to a stop at twice it.
fn pace(error: f64, tolerance: f64) -> f64 {
    (2.0 - error / tolerance).clamp(0.0, 1.0)
}

fn finish(
    mut r: LoopReport,
    latest: &Latest,
    limiter: &CommandLimiter,
    timing: &Timing,
    twin: &TwinSim,
    period: f64,
) -> LoopReport {
    let sim = twin.simulated();
    r.sim_steps = sim.step;
    r.sim_opening = sim.opening;
    r.clamped_to_limits = limiter.clamped_to_limits;
    r.clamped_to_speed = limiter.clamped_to_speed;
    r.joint_states = latest.joint_tracker.clone();
    r.endpoint_states = latest.wrench_tracker.clone();
    r.max_measured_force = latest.max_force;
    r.timing = timing.report(period);
    r
}
