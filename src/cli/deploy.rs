//! `simtwin deploy`: the twin loop against Baxter over ROS (or against the in-process emulated Baxter),
//! writing the session, the loop's report and its timing to a run folder.

use crate::cli::config::Config;
use crate::twin::emulator::{BaxterEmulator, EmulatedRobot};
use crate::twin::observer::SessionLog;
use crate::twin::policy::{DemoPolicy, Policy, SacPolicy};
use crate::twin::robot::{Robot, RobotSettings};
use crate::twin::safety::SafetyConfig;
use crate::twin::sim::TwinSim;
use crate::twin::{run_loop, LoopConfig, LoopReport};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RobotKind {
    /// Baxter (or `simtwin emulate`) over ROS 1, at ROS_MASTER_URI.
    Ros,
    /// The emulated Baxter inside this process, on simulated time (no ROS).
    Emulated,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// `demo`: the scripted demonstration runs in the twin simulator.
    #[arg(long, conflicts_with = "run")]
    pub policy: Option<String>,
    /// A training run folder whose SAC policy runs in the twin simulator.
    #[arg(long)]
    pub run: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "ros")]
    pub robot: RobotKind,
    /// The Twin-Net the Twin module uses: a `twin_net.bin` or a folder holding one (default: the one in
    /// the `--run` folder, which the main job trains; with `--policy demo` and no `--twin`, no module).
    #[arg(long)]
    pub twin: Option<PathBuf>,
    /// Run without the Twin module (the simulator is never corrected).
    #[arg(long)]
    pub no_twin: bool,
    /// With `--robot emulated`: feedback latency (s).
    #[arg(long, default_value_t = 0.0)]
    pub latency: f64,
    /// With `--robot emulated`: the emulated robot's hidden reality.
    #[arg(long)]
    pub reality: Option<PathBuf>,
    /// With `--robot emulated`: `baxter` (servos and sensors as the twin models them) or `other` (a
    /// Baxter whose servos lag and whose force and gripper read otherwise than the twin's).
    #[arg(long, value_enum, default_value = "baxter")]
    pub robot_model: crate::twin::emulator::RobotModel,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With `--robot emulated`: the emulated robot's model before its hidden reality (default: the
    /// `--config` model). Give the uncorrected configuration here to deploy a corrected twin
    /// (`--config model.toml` from `simtwin diagnose`) against a robot that lacks the correction.
    #[arg(long)]
    pub emulated_config: Option<PathBuf>,
    /// Run folder (default `runs/deploy-<time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Length of the policy phase (s); default one episode of the task. Past the episode the arm holds
    /// the simulator's last pose (a long run measures the loop's timing).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Baxter's speed ratio while deployed (0..1); Baxter's default (0.3) is given back at the end.
    #[arg(long, default_value_t = 0.5)]
    pub speed_ratio: f64,
    /// Baxter's joint-command timeout while deployed (s).
    #[arg(long, default_value_t = 0.2)]
    pub command_timeout: f64,
    /// Stop when the measured end-effector force exceeds this (N).
    #[arg(long, default_value_t = SafetyConfig::default().max_force)]
    pub max_force: f64,
    #[command(flatten)]
    pub wait: crate::cli::common::WaitArgs,
    /// Largest joint speed a command may ask for (rad/s).
    #[arg(long, default_value_t = SafetyConfig::default().max_joint_speed)]
    pub max_joint_speed: f64,
    #[arg(long, default_value = "right")]
    pub side: String,
    /// Stay on the normal scheduler (by default the node asks for real-time FIFO scheduling, so that its
    /// 100 Hz loop keeps time on a busy machine, and goes on without it if refused).
    #[arg(long)]
    pub no_realtime: bool,
    #[arg(long, default_value = "simtwin_deploy")]
    pub node_name: String,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub view: crate::view::ViewArgs,
}

pub fn policy(args: &Args, twin: &TwinSim) -> anyhow::Result<Box<dyn Policy>> {
    match (args.policy.as_deref(), &args.run) {
        (Some("demo"), None) => Ok(Box::new(DemoPolicy)),
        (Some(other), _) => anyhow::bail!("--policy {other}: the only scripted policy is `demo` (a trained one: --run RUN)"),
        (None, Some(run)) => {
            let trained = Config::of_run(run)?;
            Ok(Box::new(SacPolicy::load(run, &trained.task, &trained.sac, &twin.env)?))
        }
        (None, None) => anyhow::bail!("say which policy: --policy demo or --run RUN"),
    }
}

/// What a deploy run writes and prints.
#[derive(serde::Serialize)]
pub struct DeployReport {
    #[serde(flatten)]
    pub report: LoopReport,
    /// With `--robot emulated`: the emulated drawer's true opening at the end and its largest (m).
    pub emulated_opening: Option<f64>,
    pub emulated_max_opening: Option<f64>,
    /// Whether the Twin module ran, what it corrected, and where it left the twin's cabinet relative to
    /// the nominal one along world x (m).
    pub twin_module: bool,
    pub corrections: Vec<crate::twin::module::CorrectionRecord>,
    pub twin_cabinet_offset_m: f64,
    /// What the module calibrated on the free-space approach, and every reading it doubted, with why.
    pub twin_calibration: Option<crate::twin::module::Calibration>,
    pub twin_doubts: Vec<crate::twin::module::Doubt>,
    /// Where the module believes the cabinet stands (offset from the nominal place along the approach
    /// axis) and the offsets its evidence still allows.
    pub twin_estimate: Option<crate::twin::module::EstimateReport>,
}

/// The Twin module of a deploy (and where its net came from), unless `--no-twin`.
fn twin_module(args: &Args, cfg: &Config, twin: &TwinSim) -> anyhow::Result<Option<crate::twin::module::TwinModule>> {
    if args.no_twin {
        return Ok(None);
    }
    let source = match (&args.twin, &args.run) {
        (Some(t), _) => t.clone(),
        (None, Some(run)) => run.clone(),
        (None, None) => {
            eprintln!("deploy: no Twin-Net given (--twin DIR), so the Twin module is off");
            return Ok(None);
        }
    };
    let file = crate::twin::training::find_net(&source)?;
    let (net, _) = crate::twin::net::load(&file, &crate::rl::device::cpu_device())?;
    eprintln!("deploy: the Twin module corrects the cabinet's position from force ({})", file.display());
    Ok(Some(crate::twin::module::TwinModule::new(net, &cfg.twin.module, twin)))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    anyhow::ensure!((0.0..=1.0).contains(&args.speed_ratio), "--speed-ratio {}: must be in 0..1", args.speed_ratio);
    anyhow::ensure!(args.command_timeout > 0.0, "--command-timeout must be positive");
    anyhow::ensure!(args.duration.is_none_or(|d| d > 0.0), "--duration must be positive");
    // The emulated robot's model, read before anything is written.
    let robot_model = match &args.emulated_config {
        Some(path) => Config::load(Some(path))?.model,
        None => cfg.model.clone(),
    };
    let mut twin = TwinSim::new(&cfg.model, &cfg.task)?;
    let nominal_x = twin.params().cabinet_base[0] as f64;
    let mut policy = policy(&args, &twin)?;
    let out = crate::io::files::run_folder("deploy", args.out.clone())?;
    let loop_cfg = LoopConfig {
        settings: RobotSettings { command_timeout: args.command_timeout, speed_ratio: args.speed_ratio },
        safety: SafetyConfig { max_force: args.max_force, max_joint_speed: args.max_joint_speed, ..SafetyConfig::default() },
        duration: args.duration,
        wait_for_arm: args.wait.wait_for_arm()?,
        ..LoopConfig::default()
    };
    let interrupt = Arc::new(AtomicBool::new(false));
    let mut log = SessionLog::default();
    let mut module = twin_module(&args, &cfg, &twin)?;
    let mut view = crate::view::View::open(&args.view, twin.env.scene.clone(), 1)?;
    let mut viewed;
    let mut observers: Vec<&mut dyn crate::twin::observer::Observer> = vec![&mut log];
    match view.as_mut() {
        // The view draws what the module read and changed on each tick, so it calls the module itself.
        Some(v) => {
            viewed = crate::twin::view::Viewed::new(v, module.as_mut(), 0);
            observers.push(&mut viewed);
        }
        None => {
            if let Some(m) = module.as_mut() {
                observers.push(m);
            }
        }
    }
    let (report, emulated, clock) = match args.robot {
        RobotKind::Ros => {
            let (mut robot, clock) = ros_robot(&args.side, &args.node_name, args.no_realtime, &interrupt)?;
            eprintln!("deploy: {} with policy {}", robot.describe(), policy.name());
            (run_loop(&mut robot, &mut twin, policy.as_mut(), &mut observers, &loop_cfg, &interrupt)?, None, clock)
        }
        RobotKind::Emulated => {
            let reality = crate::cli::emulate::hidden_reality(args.reality.as_deref())?;
            let emulator = BaxterEmulator::new(&robot_model, &reality, args.robot_model.config(reality.seed))?;
            let mut robot = EmulatedRobot::new(emulator);
            robot.latency = args.latency;
            // Simulated time from zero, for the loop and for the emulated stamps alike.
            let offset = unix_now();
            let clock = BagClock { offset, stamps_offset: offset };
            let r = run_loop(&mut robot, &mut twin, policy.as_mut(), &mut observers, &loop_cfg, &interrupt)?;
            (r, Some((robot.emulator.opening(), robot.emulator.max_opening)), clock)
        }
    };
    drop(observers);
    if let Some(rrd) = &args.view.rerun {
        eprintln!(
            "deploy: wrote {} (the twin and, translucent, the robot; open it with `rerun {}`)",
            rrd.display(),
            rrd.display()
        );
    }
    let corrections = module.as_ref().map(|m| m.log.clone());
    let report = DeployReport {
        report,
        emulated_opening: emulated.map(|e| e.0),
        emulated_max_opening: emulated.map(|e| e.1),
        twin_module: module.is_some(),
        corrections: corrections.clone().unwrap_or_default(),
        twin_cabinet_offset_m: twin.params().cabinet_base[0] as f64 - nominal_x,
        twin_calibration: module.as_ref().and_then(|m| m.calibration.clone()),
        twin_doubts: module.as_ref().map(|m| m.doubts.clone()).unwrap_or_default(),
        twin_estimate: module.as_ref().and_then(|m| m.estimate(&twin)),
    };
    if let Some(m) = &module {
        crate::io::write_atomic(&out.join("twin_readings.csv"), m.readings_csv().as_bytes())?;
        m.readings_plot().save_png(&out.join("twin_states.png"))?;
        crate::io::write_atomic(&out.join("corrections.json"), serde_json::to_string_pretty(&m.log)?.as_bytes())?;
    }
    write_run(&out, &report, &log)?;
    write_session_bag(&out.join("session.bag"), &log, &clock)?;
    print_report(&report, &out);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    match &report.report.stop {
        None => Ok(()),
        Some(stop) => anyhow::bail!("deploy stopped: {stop}"),
    }
}

/// Seconds since the Unix epoch: the bag is dated in wall-clock time, the loop's clock plus an offset.
fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// Baxter over ROS for the twin loop: the node asks for real-time scheduling (unless `no_realtime`;
/// it goes on without it if refused), Ctrl-C sets `interrupt`, and the clock dates the session's bag.
pub fn ros_robot(
    side: &str,
    node_name: &str,
    no_realtime: bool,
    interrupt: &Arc<AtomicBool>,
) -> anyhow::Result<(crate::ros::robot::RosRobot, BagClock)> {
    // The simulator's thread pool starts now, on the normal scheduler: its workers spin while they
    // look for work, which must not happen at real-time priority.
    let _ = rayon::current_num_threads();
    if !no_realtime {
        if let Err(e) = crate::ros::topics::realtime(crate::ros::topics::REALTIME_PRIORITY) {
            eprintln!("{node_name}: {e}; running on the normal scheduler");
        }
    }
    crate::ros::topics::init(node_name)?;
    let i = interrupt.clone();
    ctrlc::set_handler(move || i.store(true, Ordering::Relaxed))
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C handler: {e}"))?;
    let robot = crate::ros::robot::RosRobot::new(side)?;
    let clock = BagClock { offset: unix_now() - robot.now(), stamps_offset: 0.0 };
    Ok((robot, clock))
}

/// Converts the loop's clock (and the robot's stamps) to wall-clock time for the bag.
pub struct BagClock {
    pub offset: f64,
    pub stamps_offset: f64,
}

/// The session as a ROS 1 bag with Baxter's topics, as `rosbag record` would have written it on the
/// robot's network: every command sent (bag time: when it was sent) and every joint state, endpoint
/// state and gripper state received (bag time: when it arrived; header sequence numbers and stamps as
/// received), so that `simtwin diagnose --measured session.bag` replays it.
pub fn write_session_bag(path: &Path, log: &SessionLog, clock: &BagClock) -> anyhow::Result<()> {
    use crate::io::bag::{BagWriter, Compression, Time};
    use crate::io::recording::topics;
    use crate::io::rosmsg::{baxter_core_msgs as baxter, geometry_msgs, sensor_msgs, std_msgs, vector3, RosMessage};
    use crate::twin::observer::Event;
    use crate::twin::robot::Feedback;
    let mut w = BagWriter::new(path, Compression::None);
    let js = w.add_topic::<sensor_msgs::JointState>(topics::JOINT_STATES);
    let jc = w.add_topic::<baxter::JointCommand>(topics::JOINT_COMMAND);
    let ep = w.add_topic::<baxter::EndpointState>(topics::ENDPOINT_STATE);
    let gc = w.add_topic::<baxter::EndEffectorCommand>(topics::GRIPPER_COMMAND);
    let gs = w.add_topic::<baxter::EndEffectorState>(topics::GRIPPER_STATE);
    let at = |t: f64| Time::from_secs(t + clock.offset);
    let stamp = |t: f64| rosrust::Time::from(Time::from_secs(t + clock.stamps_offset));
    let mut gripper_sequence = 0;
    for e in &log.events {
        match e {
            Event::Command { t, names, positions } => {
                let m = baxter::JointCommand {
                    mode: baxter::JointCommand::POSITION_MODE,
                    command: positions.clone(),
                    names: names.clone(),
                };
                w.write(jc, at(*t), RosMessage::encode(&m));
            }
            Event::Gripper { t, percent } => {
                gripper_sequence += 1;
                let m = baxter::EndEffectorCommand {
                    id: crate::ros::topics::GRIPPER_ID,
                    command: baxter::EndEffectorCommand::CMD_GO.into(),
                    args: format!("{{\"position\": {percent:.1}}}"),
                    sender: "simtwin".into(),
                    sequence: gripper_sequence,
                };
                w.write(gc, at(*t), RosMessage::encode(&m));
            }
            Event::Feedback(Feedback::Joints(j)) => {
                let m = sensor_msgs::JointState {
                    header: std_msgs::Header { seq: j.seq, stamp: stamp(j.stamp), frame_id: String::new() },
                    name: j.names.clone(),
                    position: j.position.clone(),
                    velocity: j.velocity.clone(),
                    effort: j.effort.clone(),
                };
                w.write(js, at(j.received), RosMessage::encode(&m));
            }
            Event::Feedback(Feedback::Wrench(x)) => {
                let m = baxter::EndpointState {
                    header: std_msgs::Header { seq: x.seq, stamp: stamp(x.stamp), frame_id: "base".into() },
                    pose: geometry_msgs::Pose {
                        orientation: geometry_msgs::Quaternion { w: 1.0, ..Default::default() },
                        ..Default::default()
                    },
                    wrench: geometry_msgs::Wrench { force: vector3(&x.force), torque: vector3(&x.torque) },
                    ..Default::default()
                };
                w.write(ep, at(x.received), RosMessage::encode(&m));
            }
            Event::Feedback(Feedback::Gripper(g)) => {
                let m = baxter::EndEffectorState {
                    timestamp: stamp(g.stamp),
                    id: crate::ros::topics::GRIPPER_ID,
                    enabled: 1,
                    calibrated: 1,
                    ready: 1,
                    gripping: g.gripping as u8,
                    missed: g.missed as u8,
                    position: g.position_percent as f32,
                    ..Default::default()
                };
                w.write(gs, at(g.received), RosMessage::encode(&m));
            }
        }
    }
    w.finish()
}

fn write_run(out: &Path, report: &DeployReport, log: &SessionLog) -> anyhow::Result<()> {
    use crate::io::files::write_atomic;
    write_atomic(&out.join("report.json"), serde_json::to_string_pretty(report)?.as_bytes())?;
    write_atomic(&out.join("timing.json"), serde_json::to_string_pretty(&report.report.timing)?.as_bytes())?;
    write_atomic(&out.join("session.csv"), log.ticks_csv().as_bytes())?;
    plot_session(out, log)?;
    Ok(())
}

/// The command period over the run, and the simulated and measured arm (joint s0 and e1) over time.
fn plot_session(out: &Path, log: &SessionLog) -> anyhow::Result<()> {
    use crate::io::plot::{palette, LinePlot, Series};
    let mut periods = LinePlot::new("Command period", "time (s)", "period (ms)");
    let points = log.ticks.windows(2).map(|w| (w[1].t, (w[1].t - w[0].t) * 1e3)).collect();
    periods.series.push(Series { label: "period".into(), points, color: palette(0), markers: false });
    periods.save_png(&out.join("periods.png"))?;
    let mut follow = LinePlot::new("Arm following the twin", "time (s)", "angle (rad)");
    for (k, j) in [(0usize, "s0"), (3, "e1")] {
        if log.names.len() <= k {
            continue;
        }
        let sim = log.ticks.iter().map(|r| (r.t, r.sim_q[k])).collect();
        let meas = log.ticks.iter().filter(|r| r.measured_q.len() > k).map(|r| (r.t, r.measured_q[k])).collect();
        follow.series.push(Series { label: format!("{j} sim"), points: sim, color: palette(2 * k), markers: false });
        follow.series.push(Series { label: format!("{j} measured"), points: meas, color: palette(2 * k + 1), markers: false });
    }
    follow.save_png(&out.join("following.png"))?;
    Ok(())
}

fn print_report(r: &DeployReport, out: &Path) {
    let l = &r.report;
    let t = &l.timing;
    eprintln!("robot              {}", l.robot);
    eprintln!("policy             {}", l.policy);
    eprintln!("stop               {}", l.stop.as_ref().map(|s| s.to_string()).unwrap_or_else(|| "none (ran to the end)".into()));
    eprintln!("approach / policy  {:.2} s / {:.2} s", l.approach_seconds, l.policy_seconds);
    eprintln!("commands           {} at {:.2} Hz", l.commands, t.rate_hz);
    eprintln!("period ms          p50 {:.3}  p99 {:.3}  max {:.3}", t.period_ms.p50, t.period_ms.p99, t.period_ms.max);
    eprintln!("jitter ms          p50 {:.3}  p99 {:.3}  max {:.3}", t.jitter_ms.p50, t.jitter_ms.p99, t.jitter_ms.max);
    eprintln!(
        "feedback->command  p50 {:.3}  p99 {:.3}  max {:.3} ms",
        t.feedback_to_command_ms.p50, t.feedback_to_command_ms.p99, t.feedback_to_command_ms.max
    );
    eprintln!(
        "joint states       {} received, {} dropped, {} reordered",
        l.joint_states.received, l.joint_states.dropped, l.joint_states.reordered
    );
    eprintln!(
        "endpoint states    {} received, {} dropped, {} reordered",
        l.endpoint_states.received, l.endpoint_states.dropped, l.endpoint_states.reordered
    );
    eprintln!("clamped            {} to limits, {} to speed", l.clamped_to_limits, l.clamped_to_speed);
    eprintln!("twin drawer        {:.3} m after {} steps", l.sim_opening, l.sim_steps);
    if let Some(t) = l.task_done_at {
        eprintln!("task done          at {t:.2} s of the policy: the twin's drawer fully open, the arm held still");
    }
    if let Some(o) = r.emulated_opening {
        eprintln!("emulated drawer    {o:.3} m (largest {:.3} m)", r.emulated_max_opening.unwrap_or(0.0));
    }
    if r.twin_module {
        eprintln!(
            "twin corrections   {} (the twin's cabinet now {:+.3} m along x)",
            r.corrections.len(),
            r.twin_cabinet_offset_m
        );
        for c in &r.corrections {
            eprintln!(
                "  t = {:.2} s  measured {:?}, twin {:?}: {} {:.4} -> {:.4} ({})",
                c.mismatch.t,
                c.mismatch.measured,
                c.mismatch.simulated,
                c.change.parameter,
                c.change.before,
                c.change.after,
                c.change.how
            );
            match (c.confirmed_at, &c.undone_because) {
                (Some(t), _) => eprintln!("      confirmed by the next contact at {t:.2} s"),
                (_, Some(why)) => eprintln!("      undone: {why}"),
                _ => eprintln!("      not confirmed by a contact before the end"),
            }
        }
        if let Some(e) = &r.twin_estimate {
            let allowed: Vec<String> =
                e.allowed_m.iter().map(|[lo, hi]| format!("{:+.1}..{:+.1}", 100.0 * lo, 100.0 * hi)).collect();
            eprintln!(
                "twin estimate      {:+.1} cm; the evidence ({} pieces) allows {} cm{}",
                100.0 * e.offset_m,
                e.evidence.len(),
                if allowed.is_empty() { "nothing".to_string() } else { allowed.join(", ") },
                e.gave_up.as_ref().map(|w| format!("; the nominal model handed back {w}")).unwrap_or_default()
            );
        }
        if let Some(c) = &r.twin_calibration {
            eprintln!(
                "twin calibration   {} force samples in free space: bias ({:.2}, {:.2}, {:.2}) N, noise ({:.2}, {:.2}, {:.2}) N; touches need {:.1} N; the net read a touch in {:.0}% of {} free-space readings (p up to {:.2})",
                c.samples,
                c.force_bias[0],
                c.force_bias[1],
                c.force_bias[2],
                c.force_std[0],
                c.force_std[1],
                c.force_std[2],
                c.touch_threshold,
                100.0 * c.net_free_space_touch_share,
                c.net_readings,
                c.net_free_space_max_touch
            );
        }
        for d in &r.twin_doubts {
            eprintln!(
                "  doubted at t = {:.2} s ({} readings): the net read {:?} (p {:.2}), the twin {:?}, force change {:.1} N: {}",
                d.first.t,
                d.readings,
                d.first.measured,
                d.first.probabilities[d.first.measured.index()],
                d.first.simulated,
                d.first.force_change,
                d.why
            );
        }
    } else {
        eprintln!("twin corrections   none (no Twin module)");
    }
    eprintln!("wrote              {}", out.display());
}
