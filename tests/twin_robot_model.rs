//! The emulated robot's own servo and sensor models: what `EmulatorConfig::other_robot` changes against
//! the twin's model, each on its own, and Baxter's gripper state (opening, gripping, missed).

use simtwin::config::Config;
use simtwin::sysid::reality::Reality;
use simtwin::twin::emulator::{BaxterEmulator, EmulatorConfig, SensorModel, ServoModel};
use simtwin::twin::transfer::tolerable;

fn emulator(ecfg: EmulatorConfig) -> BaxterEmulator {
    let cfg = Config::default_embedded();
    // No start offset: the arm starts at rest where the commands below start from.
    let ecfg = EmulatorConfig { start_offset: vec![0.0; 7], ..ecfg };
    BaxterEmulator::new(&cfg.model, &Reality::default(), ecfg).unwrap()
}

fn joint(e: &mut BaxterEmulator, name: &str) -> f64 {
    let (js, _) = e.measure(e.time);
    js.position[js.names.iter().position(|n| n == name).unwrap()]
}

/// Commands `right_e1` 0.3 rad away from where it rests and returns its displacement after each period.
fn step_response(mut e: BaxterEmulator, periods: usize) -> Vec<f64> {
    let names = e.arm_names.clone();
    let (js, _) = e.measure(0.0);
    let mut q: Vec<f64> = names.iter().map(|n| js.position[js.names.iter().position(|m| m == n).unwrap()]).collect();
    let e1 = names.iter().position(|n| n == "right_e1").unwrap();
    let q0 = q[e1];
    q[e1] += 0.3;
    let mut out = Vec::new();
    for _ in 0..periods {
        e.command(1, &names, &q).unwrap();
        e.step().unwrap();
        out.push(joint(&mut e, "right_e1") - q0);
    }
    out
}

#[test]
fn the_servo_delay_holds_a_command_back_and_the_lag_slows_the_arm() {
    let nominal = step_response(emulator(EmulatorConfig::default()), 60);
    let delayed = step_response(
        emulator(EmulatorConfig { servo: ServoModel { delay: 0.05, ..ServoModel::default() }, ..EmulatorConfig::default() }),
        60,
    );
    let lagging = step_response(
        emulator(EmulatorConfig { servo: ServoModel { lag: 0.1, ..ServoModel::default() }, ..EmulatorConfig::default() }),
        60,
    );
    eprintln!("after 0.05 / 0.2 / 0.6 s: nominal {:.4} {:.4} {:.4}", nominal[4], nominal[19], nominal[59]);
    eprintln!("                       delayed {:.4} {:.4} {:.4}", delayed[4], delayed[19], delayed[59]);
    eprintln!("                       lagging {:.4} {:.4} {:.4}", lagging[4], lagging[19], lagging[59]);
    // The nominal arm starts at once; the delayed one has not moved in its first 50 ms (the drive
    // holds the joint against gravity to within 1e-4 rad), then follows the same path 5 periods late.
    assert!(nominal[3] > 1e-3, "{nominal:?}");
    assert!(delayed[3].abs() < 1e-4, "{delayed:?}");
    for k in 10..50 {
        assert!((delayed[k + 5] - nominal[k]).abs() < 2e-3, "period {k}: {:.4} vs {:.4}", delayed[k + 5], nominal[k]);
    }
    // A first-order lag of time constant tau behind the speed-ratio ramp: once several tau have passed
    // it trails the nominal arm by the ramp's rate times tau (a first-order lag's error on a ramp).
    let rate = (nominal[59] - nominal[49]) / 0.1;
    let trail = nominal[59] - lagging[59];
    assert!((trail - rate * 0.1).abs() < 0.2 * rate * 0.1, "trails by {trail:.4} rad on a {rate:.3} rad/s ramp");
}

#[test]
fn softer_gains_follow_with_a_larger_error() {
    let stiff = step_response(emulator(EmulatorConfig::default()), 30);
    let soft = step_response(
        emulator(EmulatorConfig { servo: ServoModel { gain_scale: 0.3, ..ServoModel::default() }, ..EmulatorConfig::default() }),
        30,
    );
    assert!(soft[29] < stiff[29] - 1e-3, "soft {:.4} stiff {:.4}", soft[29], stiff[29]);
}

#[test]
fn joint_states_carry_a_finger_joint_only_where_named() {
    let mut e = emulator(EmulatorConfig::default());
    let (js, _) = e.measure(0.0);
    assert!(!js.names.iter().any(|n| n.contains("finger")), "{:?}", js.names);
    assert_eq!(js.names.len(), js.position.len());
    let mut e = emulator(EmulatorConfig { finger_joint: Some("r_gripper_l_finger_joint".into()), ..EmulatorConfig::default() });
    let (js, _) = e.measure(0.0);
    assert_eq!(js.names.last().map(String::as_str), Some("r_gripper_l_finger_joint"));
}

#[test]
fn the_gripper_state_reports_a_miss_when_it_closes_on_air() {
    // A gripper that takes about a second to close, as Baxter's: the miss comes once it has closed.
    let slow = ServoModel { gripper_speed: Some(1.0), ..ServoModel::default() };
    let mut e = emulator(EmulatorConfig { servo: slow, ..EmulatorConfig::default() });
    let g = e.gripper_state(0.0);
    assert!(g.position_percent > 95.0 && !g.gripping && !g.missed, "{g:?}");
    e.set_gripper(0.0);
    let mut first_miss = None;
    for k in 0..150 {
        e.step().unwrap();
        let g = e.gripper_state(e.time);
        assert!(!g.gripping, "gripping air at {:.2} s: {g:?}", e.time);
        if g.missed && first_miss.is_none() {
            first_miss = Some(k);
        }
    }
    let g = e.gripper_state(e.time);
    assert!(g.missed && g.position_percent < 1.0, "{g:?}");
    // Not while the fingers are still moving: the gripper has not missed before it has closed.
    assert!(first_miss.unwrap() > 80, "missed after {first_miss:?} periods");
    e.set_gripper(100.0);
    for _ in 0..100 {
        e.step().unwrap();
    }
    let g = e.gripper_state(e.time);
    assert!(!g.missed && g.position_percent > 95.0, "{g:?}");
}

#[test]
fn a_slow_gripper_and_its_reported_opening() {
    let slow = EmulatorConfig {
        servo: ServoModel { gripper_speed: Some(1.0), ..ServoModel::default() },
        sensor: SensorModel { gripper_scale: 0.9, gripper_offset: 5.0, ..SensorModel::default() },
        ..EmulatorConfig::default()
    };
    let (mut fast, mut slow) = (emulator(EmulatorConfig::default()), emulator(slow));
    for e in [&mut fast, &mut slow] {
        e.set_gripper(0.0);
        for _ in 0..20 {
            e.step().unwrap();
        }
    }
    // 0.2 s at one stroke per second leaves the slow gripper at least 70% open (as reported: 5 + 0.9 x).
    let (f, s) = (fast.gripper_state(0.2).position_percent, slow.gripper_state(0.2).position_percent);
    assert!(s > 5.0 + 0.9 * 70.0 && f < s - 20.0, "fast {f:.1}%, slow {s:.1}%");
}

#[test]
fn the_force_sensor_model_adds_its_bias_and_drifts() {
    let sensor = SensorModel { force_bias: [3.0, -2.0, 1.0], force_drift: 1.0, seed: 5, ..SensorModel::default() };
    let mut e = emulator(EmulatorConfig { sensor, ..EmulatorConfig::default() });
    let mut plain = emulator(EmulatorConfig::default());
    let mut d = Vec::new();
    for _ in 0..400 {
        e.step().unwrap();
        plain.step().unwrap();
        let (_, w) = e.measure(e.time);
        let (_, p) = plain.measure(plain.time);
        d.push([0, 1, 2].map(|i| w.force[i] - p.force[i]));
    }
    // At the start the difference is the bias; four seconds of a 1 N/sqrt(s) walk move it by about 2 N
    // per axis, and not by 0 (the same rest, the same physics: only the sensor differs).
    for i in 0..3 {
        assert!((d[0][i] - [3.0, -2.0, 1.0][i]).abs() < 0.2, "{:?}", d[0]);
    }
    let moved: f64 = (0..3).map(|i| (d[399][i] - d[0][i]).powi(2)).sum::<f64>().sqrt();
    assert!(moved > 0.2 && moved < 10.0, "drift moved the force by {moved:.2} N");
}

#[test]
fn the_tolerable_range_takes_offsets_in_any_order() {
    let offsets = [0.02, -0.01, 0.0, 0.01, -0.02, 0.03];
    let success = [1.0, 1.0, 1.0, 1.0, 0.5, 0.0];
    assert_eq!(tolerable(&offsets, &success, 0.9), Some([-0.01, 0.02]));
    assert_eq!(tolerable(&offsets, &[1.0, 1.0, 0.0, 1.0, 1.0, 1.0], 0.9), None);
}
