//! The safety pieces on their own: command clamps, sequence tracking, the emulated Baxter's position
//! mode (refusals, speed ratio, command timeout) and the hidden-reality file.

use simtwin::config::Config;
use simtwin::twin::emulator::{BaxterEmulator, CommandError, EmulatorConfig, SensorNoise};
use simtwin::twin::reality::Reality;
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
}

fn emulator() -> BaxterEmulator {
    let cfg = Config::default_embedded();
    let (_, params) = cfg.build().unwrap();
    let ecfg = EmulatorConfig { start_offset: vec![0.0; 7], ..EmulatorConfig::default() };
    BaxterEmulator::new(&cfg, params, SensorNoise::default(), ecfg).unwrap()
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
    let start = e.joint_state(0.0).position.clone();
    let s0 = |js: &simtwin::twin::robot::JointFeedback| js.position[js.names.iter().position(|n| n == "right_s0").unwrap()];
    let q0 = s0(&e.joint_state(0.0));
    let mut target = vec![0.0; 7];
    for (i, n) in names.iter().enumerate() {
        let js = e.joint_state(0.0);
        target[i] = js.position[js.names.iter().position(|m| m == n).unwrap()];
    }
    target[0] -= 0.5;
    for _ in 0..50 {
        e.command(1, &names, &target).unwrap();
        e.step().unwrap();
    }
    // 0.2 of s0's 1.5 rad/s for 0.5 s: at most 0.15 rad (plus tracking lag, never more).
    let moved = q0 - s0(&e.joint_state(0.0));
    assert!(moved > 0.08 && moved < 0.151, "s0 moved {moved:.3} rad in 0.5 s at speed ratio 0.2");
    assert_eq!(e.timeouts, 0);
    for _ in 0..25 {
        e.step().unwrap();
    }
    assert_eq!(e.timeouts, 1, "no command for 0.25 s > 0.2 s: out of position mode");
    let held = s0(&e.joint_state(0.0));
    for _ in 0..50 {
        e.step().unwrap();
    }
    assert!((s0(&e.joint_state(0.0)) - held).abs() < 0.01, "the arm holds after the timeout");
    let _ = start;
}

#[test]
fn reality_file_moves_the_cabinet_and_delays_actuation() {
    let cfg = Config::default_embedded();
    let (scene, nominal) = cfg.build().unwrap();
    let r = Reality::from_toml_str(
        "seed = 3\n[noise]\nposition = 0.001\n[[effect]]\nname = \"cabinet_offset\"\ndx = 0.03\n[[effect]]\nname = \"actuator_delay\"\ndelay = 0.01\n[[effect]]\nname = \"handle_size\"\nradius = 0.008\n",
        "test.toml",
    )
    .unwrap();
    let mut p = nominal;
    r.apply_to_params(&scene, cfg.physics.physics_dt(), &mut p).unwrap();
    assert!((p.cabinet_base[0] - nominal.cabinet_base[0] - 0.03).abs() < 1e-6);
    assert_eq!(p.delay, 6.0);
    assert_eq!(p.handle_radius, 0.008);
    assert_eq!((r.seed, r.noise.position), (3, 0.001));
    let bad = Reality::from_toml_str("[[effect]]\nname = \"cabinet_offset\"\ndq = 1.0\n", "bad.toml").unwrap();
    let err = bad.apply_to_params(&scene, cfg.physics.physics_dt(), &mut p).unwrap_err().to_string();
    assert!(err.contains("bad.toml") && err.contains("dq"), "{err}");
}
