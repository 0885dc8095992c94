//! The twin waits for the robot (`LoopConfig::wait_for_arm`), and the loop plays a command script.
//! Against the in-process emulated Baxter: the twin's own servo model, and one whose servos and
//! gripper lag the twin's (`RobotModel::Other`).

use simtwin::config::Config;
use simtwin::sysid::reality::Reality;
use simtwin::twin::emulator::{BaxterEmulator, EmulatedRobot, Faults, RobotModel};
use simtwin::twin::observer::{Phase, SessionLog};
use simtwin::twin::policy::DemoPolicy;
use simtwin::twin::sim::TwinSim;
use simtwin::twin::{play_script, run_loop, LoopConfig, LoopReport, Script};
use std::sync::atomic::AtomicBool;

const NOISY: &str = "seed = 3\n[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n";

fn robot(cfg: &Config, model: RobotModel, extra: &str) -> EmulatedRobot {
    let reality = Reality::from_toml_str(&format!("{NOISY}{extra}"), "test reality").unwrap();
    EmulatedRobot::new(BaxterEmulator::new(&cfg.model, &reality, model.config(3)).unwrap())
}

fn demo(robot: &mut EmulatedRobot, wait: Option<f64>) -> LoopReport {
    let cfg = Config::default_embedded();
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let loop_cfg = LoopConfig { wait_for_arm: wait, ..LoopConfig::default() };
    run_loop(robot, &mut twin, &mut DemoPolicy, &mut [], &loop_cfg, &AtomicBool::new(false)).unwrap()
}

#[test]
fn the_twin_waits_for_a_lagging_robot_and_not_for_its_own() {
    let cfg = Config::default_embedded();
    let wait = LoopConfig::default().wait_for_arm;
    assert!(wait.is_some(), "the twin waits by default");
    let mut own = robot(&cfg, RobotModel::Baxter, "");
    let r = demo(&mut own, wait);
    assert_eq!(r.stop, None, "{r:#?}");
    assert!(own.emulator.opening() >= 0.3, "own robot: {:.3} m", own.emulator.opening());
    // A robot that follows as the twin expects is never waited for.
    assert!(r.twin_waited_s < 0.05, "the twin waited {:.2} s for its own servo model", r.twin_waited_s);

    let mut other = robot(&cfg, RobotModel::Other, "");
    let r = demo(&mut other, wait);
    assert_eq!(r.stop, None, "{r:#?}");
    assert!(other.emulator.opening() >= 0.3, "other robot: {:.3} m", other.emulator.opening());
    // Its gripper closes at 1.5 strokes/s and its arm lags by 80 ms: the twin waits for both.
    assert!(r.twin_waited_s > 0.2, "the twin waited {:.2} s for a robot that lags it", r.twin_waited_s);
    eprintln!("waited {:.2} s for the other robot", r.twin_waited_s);

    let mut off = robot(&cfg, RobotModel::Other, "");
    let r = demo(&mut off, None);
    assert_eq!(r.twin_waited_s, 0.0, "without the wait the twin runs on the loop's clock");
}

/// An arm that stops following (held back by what the twin lacks, or stalled) is not waited for: the
/// twin waits only for an arm on its way, so the loop runs as without the wait.
#[test]
fn a_stuck_arm_does_not_hold_the_twin() {
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str(NOISY, "test reality").unwrap();
    let stuck = |wait: Option<f64>| {
        let emulator = BaxterEmulator::new(&cfg.model, &reality, RobotModel::Baxter.config(3)).unwrap();
        // Half a second into the policy phase (after the approach and the rest at the start pose).
        let faults = Faults { stuck_after: Some(3.0), ..Faults::default() };
        let mut robot = EmulatedRobot::with_faults(emulator, faults);
        let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
        let loop_cfg = LoopConfig { wait_for_arm: wait, hold_when_done: false, ..LoopConfig::default() };
        run_loop(&mut robot, &mut twin, &mut DemoPolicy, &mut [], &loop_cfg, &AtomicBool::new(false)).unwrap()
    };
    let waited = stuck(LoopConfig::default().wait_for_arm);
    let unwaited = stuck(None);
    assert!(waited.twin_waited_s < 0.1, "the twin waited {:.2} s for an arm that stopped", waited.twin_waited_s);
    assert!(
        (waited.policy_seconds - unwaited.policy_seconds).abs() < 0.1 + waited.twin_waited_s,
        "policy phase {:.2} s with the wait, {:.2} s without",
        waited.policy_seconds,
        unwaited.policy_seconds
    );
}

#[test]
fn a_script_is_played_through_the_loop_and_followed() {
    let cfg = Config::default_embedded();
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let start = twin.start_pose();
    // Two seconds: at rest, then the first arm joint swings by 0.2 rad and back.
    let commands: Vec<Vec<f64>> = (0..=200)
        .map(|i| {
            let mut q = start.clone();
            q[0] += 0.2 * (std::f64::consts::PI * i as f64 / 200.0).sin();
            q
        })
        .collect();
    let script = Script { commands, rate: 100.0 };
    assert!((script.duration() - 2.0).abs() < 1e-12);
    let half = script.at(1.0);
    assert!((half[0] - start[0] - 0.2).abs() < 1e-9, "mid-script command {}", half[0]);
    let between = script.at(0.005);
    let expected = 0.5 * (0.2 * (std::f64::consts::PI / 200.0).sin());
    assert!((between[0] - start[0] - expected).abs() < 1e-12, "interpolated between the first two commands");

    let mut r = robot(&cfg, RobotModel::Baxter, "");
    let mut log = SessionLog::default();
    let report =
        play_script(&mut r, &mut twin, &script, &mut [&mut log], &LoopConfig::default(), &AtomicBool::new(false)).unwrap();
    assert_eq!(report.stop, None, "{report:#?}");
    assert!((report.policy_seconds - 2.0).abs() < 0.02, "played {:.2} s", report.policy_seconds);
    assert_eq!(report.sim_steps, 0, "the twin is not stepped while a script plays");
    let played: Vec<_> = log.ticks.iter().filter(|t| t.phase == Phase::Policy).collect();
    assert!(played.len().abs_diff(200) <= 2, "{} ticks of a 2 s script", played.len());
    // The arm followed the swing: at its top the measured joint is within a few servo lags of it.
    let top = played.iter().map(|t| t.measured_q[0] - start[0]).fold(f64::MIN, f64::max);
    assert!((top - 0.2).abs() < 0.03, "the measured swing peaked at {top:.3} rad for 0.2");

    let bad = Script { commands: vec![vec![0.0; 3]], rate: 100.0 };
    let err = play_script(&mut r, &mut twin, &bad, &mut [], &LoopConfig::default(), &AtomicBool::new(false)).unwrap_err();
    assert!(err.to_string().contains("arm positions"), "{err}");
}
