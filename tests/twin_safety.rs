//! The safety pieces on their own: command clamps, sequence tracking, the emulated Baxter's position
//! mode (refusals, speed ratio, command timeout) and the hidden-reality file.

use simtwin::config::Config;
use simtwin::sysid::reality::Reality;
use simtwin::twin::emulator::{BaxterEmulator, CommandError, EmulatorConfig};
use simtwin::twin::safety::{CommandLimiter, SequenceTracker, Stop};

#[test]
fn commands_are_clamped_to_limits_and_speed() {
    let names = vec!["a".to_string(), "b".to_string()];
    let mut l = CommandLimiter::new(names, vec![-1.0, -1.0], vec![1.0, 1.0], 0.01);
    let c = l.limit(&[2.0, 0.05], &[0.985, 0.0], 0.01).unwrap();
    assert!((c[0] - 0.99).abs() < 1e-12 && (c[1] - 0.01).abs() < 1e-12, "{c:?}");
    assert_eq!((l.clamped_to_limits, l.clamped_to_speed), (1, 1));
    let err = l.limit(&[f64::NAN, 0.0], &[0.0, 0.0], 0.01).unwrap_err();
    assert!(matches!(err, Stop::NonFinite { ref what } if what.contains("command for a")), "{err}");
}

#[test]
fn sequence_gaps_and_regressions_are_counted() {
    let mut t = SequenceTracker::default();
    for (seq, stamp) in [(1, 0.01), (2, 0.02), (5, 0.05), (4, 0.04), (6, 0.06), (7, 0.055)] {
        t.see(seq, stamp);
    }
    assert_eq!((t.received, t.dropped, t.reordered), (6, 2, 2));
    // A publisher that never numbers its messages: judged by stamps only.
    let mut t = SequenceTracker::default();
    for (seq, stamp) in [(0, 0.01), (0, 0.02), (0, 0.015), (0, 0.03)] {
        t.see(seq, stamp);
    }
    assert_eq!((t.dropped, t.reordered), (0, 1));
}

fn emulator() -> BaxterEmulator {
    let cfg = Config::default_embedded();
    let ecfg = EmulatorConfig { start_offset: vec![0.0; 7], ..EmulatorConfig::default() };
    BaxterEmulator::new(&cfg.model, &Reality::default(), ecfg).unwrap()
}

#[test]
fn emulator_refuses_unknown_joints_and_other_modes() {
    let mut e = emulator();
    let err = e.command(1, &["right_s0".into(), "left_s0".into()], &[0.0, 0.0]).unwrap_err();
    assert!(matches!(&err, CommandError::UnknownJoint(n, _) if n == "left_s0"), "{err}");
    assert!(err.to_string().contains("right_s0, right_s1"), "{err}");
    assert_eq!(e.command(2, &["right_s0".into()], &[0.0]).unwrap_err(), CommandError::Mode(2));
    assert!(matches!(e.command(1, &["right_s0".into()], &[0.0, 1.0]).unwrap_err(), CommandError::Length { .. }));
    assert_eq!((e.accepted, e.refused), (0, 3));
}

#[test]
fn emulator_honours_the_speed_ratio_and_the_timeout() {
    let mut e = emulator();
    e.set_speed_ratio(0.2);
    let names: Vec<String> = e.arm_names.clone();
    let start = e.measure(0.0).0.position.clone();
    let s0 = |js: &simtwin::twin::robot::JointFeedback| js.position[js.names.iter().position(|n| n == "right_s0").unwrap()];
    let q0 = s0(&e.measure(0.0).0);
    let mut target = vec![0.0; 7];
    for (i, n) in names.iter().enumerate() {
        let js = e.measure(0.0).0;
        target[i] = js.position[js.names.iter().position(|m| m == n).unwrap()];
    }
    target[0] -= 0.5;
    for _ in 0..50 {
        e.command(1, &names, &target).unwrap();
        e.step().unwrap();
    }
    // 0.2 of s0's 1.5 rad/s for 0.5 s: at most 0.15 rad (plus tracking lag, never more).
    let moved = q0 - s0(&e.measure(0.0).0);
    assert!(moved > 0.08 && moved < 0.151, "s0 moved {moved:.3} rad in 0.5 s at speed ratio 0.2");
    assert_eq!(e.timeouts, 0);
    for _ in 0..25 {
        e.step().unwrap();
    }
    assert_eq!(e.timeouts, 1, "no command for 0.25 s > 0.2 s: out of position mode");
    let held = s0(&e.measure(0.0).0);
    for _ in 0..50 {
        e.step().unwrap();
    }
    assert!((s0(&e.measure(0.0).0) - held).abs() < 0.01, "the arm holds after the timeout");
    let _ = start;
}

#[test]
fn emulator_hides_the_reality_of_its_file() {
    // The cabinet 3 cm closer and a force-sensor bias: the drawer sits elsewhere than the nominal model
    // says, and the measured wrench carries the bias.
    let cfg = Config::default_embedded();
    let text = "[[effect]]\nname = \"cabinet_offset\"\ndx = 0.03\ndy = 0.0\n[[effect]]\nname = \"force_sensor_bias\"\nfx = 2.0\nfy = 0.0\nfz = 0.0\n";
    let reality = Reality::from_toml_str(text, "reality.toml").unwrap();
    let ecfg = EmulatorConfig { start_offset: vec![0.0; 7], ..EmulatorConfig::default() };
    let mut hidden = BaxterEmulator::new(&cfg.model, &reality, ecfg.clone()).unwrap();
    let mut nominal = BaxterEmulator::new(&cfg.model, &Reality::default(), ecfg).unwrap();
    hidden.step().unwrap();
    nominal.step().unwrap();
    let (fh, fn_) = (hidden.measure(0.01).1.force[0], nominal.measure(0.01).1.force[0]);
    assert!((fh - fn_ - 2.0).abs() < 1e-6, "bias: {fh} vs {fn_}");
}
