//! The twin loop against the in-process emulated Baxter (no ROS): the demonstration opens the drawer
//! through the loop, and each safety stop is provoked and named.

use simtwin::config::Config;
use simtwin::sysid::reality::Reality;
use simtwin::twin::emulator::{BaxterEmulator, EmulatedRobot, EmulatorConfig, Faults};
use simtwin::twin::looper::DONE_HOLD;
use simtwin::twin::observer::{Phase, SessionLog};
use simtwin::twin::policy::DemoPolicy;
use simtwin::twin::safety::Stop;
use simtwin::twin::sim::TwinSim;
use simtwin::twin::{run_loop, LoopConfig, LoopReport};
use std::sync::atomic::AtomicBool;

/// The nominal robot with sensor noise as Baxter's.
const NOISY: &str = "seed = 1\n[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n";

fn emulated(cfg: &Config, faults: Faults) -> EmulatedRobot {
    let reality = Reality::from_toml_str(NOISY, "noise").unwrap();
    EmulatedRobot::with_faults(BaxterEmulator::new(&cfg.model, &reality, EmulatorConfig::default()).unwrap(), faults)
}

fn run(robot: &mut EmulatedRobot, duration: Option<f64>, interrupt: bool) -> (LoopReport, SessionLog) {
    let cfg = Config::default_embedded();
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let mut log = SessionLog::default();
    let loop_cfg = LoopConfig { duration, ..LoopConfig::default() };
    let report = run_loop(robot, &mut twin, &mut DemoPolicy, &mut [&mut log], &loop_cfg, &AtomicBool::new(interrupt)).unwrap();
    (report, log)
}

#[test]
fn demonstration_opens_the_emulated_drawer_through_the_loop() {
    let cfg = Config::default_embedded();
    let mut robot = emulated(&cfg, Faults::default());
    let (report, log) = run(&mut robot, None, false);
    assert_eq!(report.stop, None, "{report:#?}");
    let opening = robot.emulator.opening();
    eprintln!(
        "twin {:.3} m, emulated {:.3} m (largest {:.3}), approach {:.2} s, max force {:.1} N, {} commands",
        report.sim_opening,
        opening,
        robot.emulator.max_opening,
        report.approach_seconds,
        report.max_measured_force,
        report.commands
    );
    assert!(opening >= 0.3, "the emulated drawer opened {opening:.3} m through the loop, the task needs 0.3 m");
    // The arm went to the start pose first, then followed the twin at 100 Hz for the whole episode.
    assert!(
        report.approach_seconds > 0.2,
        "the arm started away from the start pose; the approach took {:.2} s",
        report.approach_seconds
    );
    let policy_ticks = log.ticks.iter().filter(|t| t.phase == Phase::Policy).count();
    let expected = (report.policy_seconds * 100.0).round() as usize;
    assert!(policy_ticks.abs_diff(expected) <= 2, "{policy_ticks} policy ticks in {:.2} s", report.policy_seconds);
    // The demonstration pulls the drawer to its stop, so the task ends there and the arm holds still
    // for DONE_HOLD before the loop ends, short of the policy's episode.
    let done = report.task_done_at.expect("the demonstration opens the twin's drawer fully");
    assert!(
        (report.policy_seconds - done - DONE_HOLD).abs() < 0.05,
        "done at {done:.2} s, ended at {:.2} s",
        report.policy_seconds
    );
    assert!(report.sim_steps < cfg.task.episode_steps - 1, "{} steps", report.sim_steps);
    assert_eq!((report.joint_states.dropped, report.joint_states.reordered), (0, 0));
    assert!(robot.refusals.is_empty(), "{:?}", robot.refusals);
    // Baxter's defaults are back after the run.
    assert_eq!((robot.emulator.command_timeout, robot.emulator.speed_ratio), (0.2, 0.3));
}

fn stop_of(faults: Faults) -> (Stop, EmulatedRobot, LoopReport) {
    let cfg = Config::default_embedded();
    let mut robot = emulated(&cfg, faults);
    let (report, _) = run(&mut robot, Some(3.0), false);
    (report.stop.clone().expect("the fault must stop the loop"), robot, report)
}

#[test]
fn stale_feedback_stops_commanding_and_the_arm_holds() {
    let (stop, mut robot, report) = stop_of(Faults { silent_after: Some(1.5), ..Faults::default() });
    match &stop {
        Stop::Stale { age, limit, .. } => assert!(*age > *limit && *age < *limit + 0.02, "{stop}"),
        other => panic!("expected a stale-feedback stop, got {other}"),
    }
    let t_stop = robot.emulator.time;
    assert!((1.58..1.62).contains(&t_stop), "stopped at {t_stop:.3} s, feedback ended at 1.5 s");
    // No more commands: after Baxter's timeout the arm leaves position mode and holds.
    let sent = report.commands;
    for _ in 0..40 {
        robot.emulator.step().unwrap();
    }
    assert_eq!(robot.emulator.timeouts, 1, "the emulated arm must time out once");
    assert_eq!(report.commands, sent);
}

#[test]
fn excessive_wrench_stops() {
    let (stop, _, _) = stop_of(Faults { force_spike: Some((1.0, 150.0)), ..Faults::default() });
    assert!(matches!(stop, Stop::Wrench { force, .. } if force > 100.0), "{stop}");
    assert!(stop.to_string().contains("limit 100"), "{stop}");
}

#[test]
fn non_finite_feedback_stops() {
    let (stop, _, _) = stop_of(Faults { nan_at: Some(1.2), ..Faults::default() });
    assert!(matches!(&stop, Stop::NonFinite { what } if what.contains("right_w")), "{stop}");
}

#[test]
fn wrong_joint_names_stop_and_say_which() {
    let (stop, _, _) = stop_of(Faults { rename_at: Some(0.8), ..Faults::default() });
    match &stop {
        Stop::JointNames { missing, detail } => {
            assert_eq!(missing, &vec!["right_e1".to_string()]);
            assert!(detail.contains("right_elbow"), "{detail}");
        }
        other => panic!("expected a joint-name stop, got {other}"),
    }
}

#[test]
fn interrupt_stops_before_any_command() {
    let cfg = Config::default_embedded();
    let mut robot = emulated(&cfg, Faults::default());
    let (report, _) = run(&mut robot, Some(3.0), true);
    assert_eq!(report.stop, Some(Stop::Interrupted));
    assert_eq!(report.commands, 0);
    assert_eq!(robot.emulator.accepted, 0);
}

#[test]
fn no_feedback_at_all_is_a_start_stop() {
    let (stop, robot, report) = stop_of(Faults { silent_after: Some(0.0), ..Faults::default() });
    assert!(matches!(&stop, Stop::Start { detail } if detail.contains("no feedback")), "{stop}");
    assert_eq!((report.commands, robot.emulator.accepted), (0, 0));
}

/// A policy that pulls on once the drawer is at its stop (the demonstration told to pull 0.8 m; the
/// drawer travels 0.4 m), as the learned one does. With the hold the loop ends without a stop, the
/// drawer open; without it the same policy loads the stop with a larger force.
#[test]
fn a_policy_that_pulls_on_against_the_stop_is_held_still() {
    let mut cfg = Config::default_embedded();
    cfg.task.demo.waypoints[2] = 0.8;
    let mut outcome = Vec::new();
    for hold_when_done in [true, false] {
        let mut robot = emulated(&cfg, Faults::default());
        let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
        let loop_cfg = LoopConfig { hold_when_done, ..LoopConfig::default() };
        let report = run_loop(&mut robot, &mut twin, &mut DemoPolicy, &mut [], &loop_cfg, &AtomicBool::new(false)).unwrap();
        eprintln!(
            "hold {hold_when_done}: stop {:?}, done at {:?}, max force {:.1} N, drawer {:.3} m",
            report.stop.as_ref().map(|s| s.to_string()),
            report.task_done_at,
            report.max_measured_force,
            robot.emulator.opening()
        );
        outcome.push((report, robot.emulator.opening()));
    }
    let ((held, held_opening), (free, _)) = (&outcome[0], &outcome[1]);
    assert_eq!(held.stop, None, "{held:#?}");
    assert!(held.task_done_at.is_some() && *held_opening >= 0.3, "drawer {held_opening:.3} m");
    assert!(free.task_done_at.is_none());
    assert!(
        free.stop.is_some() || free.max_measured_force > held.max_measured_force + 10.0,
        "pulling on should load the stop: largest force {:.1} N held, {:.1} N not held",
        held.max_measured_force,
        free.max_measured_force
    );
}
