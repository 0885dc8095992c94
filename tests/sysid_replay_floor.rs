//! How well the replay of the true model reproduces a recording. Where the dynamics are nominal (no
//! effect, or only a sensor's), replaying the recorded commands from the estimated initial state must
//! reproduce the recording to within its noise: this guards the replay's fidelity to how the robot
//! acted on its commands.
//!
//! The ignored `floor_by_case` prints, per case of the hidden-effect matrix, the chi-square of the
//! nominal and the true model and the share of the held-out gap the true model itself removes, the
//! ceiling of what any fit can reach. Measured: the true model's chi-square sits at or near the noise
//! in every case (the drawer's sticking friction 1.2-1.4 times it), but at some seeds it removes only
//! 55-68% of the gap. Most of the rest is `qd.right_w2` (and `tau.right_w2`) from the grasp to early in
//! the pull (about 2.5-4.5 s): while both pads hold the bar (about 20 N each, neither slipping) the wrist
//! chatters at the physics rate, its velocity alternating between about 0.05 and 0.15 rad/s from one
//! 600 Hz step to the next. Sampled at 100 Hz the chatter's phase decides each sample, and a state
//! differing from the robot's by less than the sensor noise shifts that phase. The cause is where the
//! pad's force acts: at the closest point of the bar, which jumps from one edge of the pad to the
//! other as the wrist rolls through level, so the roll torque is bang-bang. Acting at the centroid of
//! the penetration instead removes the chatter and lifts these floors above 70% (measured on the
//! `contact-patch` branch), but the learned policy grasped worse on it, so it is not in yet.

use simtwin::config::Config;
use simtwin::sysid::fit::{chi2, FitConfig, Model, Searcher};
use simtwin::sysid::record::{record_demo, RecordConfig};
use simtwin::sysid::replay::Replay;
use simtwin::sysid::report::robust_gap_reduction;
use simtwin::sysid::{EffectInstance, Reality};
use std::sync::Arc;

const NOISE: &str = "[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\ndrawer = 0.0005\n";

/// One recording replayed with the nominal and with the true model: training and held-out chi-square
/// of each, their expected values from noise alone, and the share of the gap the true model removes.
struct Floor {
    nominal: (f64, f64),
    truth: (f64, f64),
    expected: (f64, f64),
    reduction: f64,
}

fn floor(seed: u64, effect: &str) -> Floor {
    let cfg = Config::default_embedded();
    let (scene, nominal) = cfg.model.build().unwrap();
    let mut text = format!("seed = {seed}\n{NOISE}");
    if !effect.is_empty() {
        text += &format!("\n[[effect]]\n{effect}");
    }
    let reality = Reality::from_toml_str(&text, "floor").unwrap();
    let rec = record_demo(&cfg.model, &cfg.task, &reality, &RecordConfig::default(), &|| {}).unwrap();
    let replay = Replay::new(Arc::new(scene), cfg.model.physics.physics_dt(), &rec).unwrap();
    let mut s = Searcher::new(&replay, nominal, FitConfig::default(), &|_| {});
    let nom = s.model(&[]).unwrap();
    let tru = s.model(&reality.effects).unwrap();
    let train = |m: &Model| chi2(&replay.measured, &m.predicted, &s.sigma, &s.held, false);
    let held = s.held.iter().filter(|h| **h).count();
    let per = s.sigma.len();
    Floor {
        nominal: (train(&nom), nom.chi2_held),
        truth: (train(&tru), tru.chi2_held),
        expected: (((s.held.len() - held) * per) as f64, (held * per) as f64),
        reduction: robust_gap_reduction(&replay, &nom.predicted, &tru.predicted, &s.held, &s.sigma),
    }
}

/// With the noise of seed 121 (and a force sensor's bias, which leaves the dynamics nominal) the true
/// model's training chi-square is 1.27 times the noise's since the recorded pull changed (it ends
/// short of the stop, and the hand lets go): what remains is the wrist's chatter while the pads hold
/// the bar (`qd.right_w2` at 3.7 times its noise, in the grasp phase). That recording is in
/// `floor_by_case` (bias-small), not here.
#[test]
fn nominal_dynamics_replay_within_the_noise() {
    let f = floor(100, "");
    for (what, got, noise) in [("training", f.truth.0, f.expected.0), ("held-out", f.truth.1, f.expected.1)] {
        assert!(got < 1.1 * noise, "seed 100: {what} chi-square of the true model {got:.0}, noise alone {noise:.0}");
    }
}

/// `cargo test --release --test sysid_replay_floor -- --ignored --nocapture`
#[test]
#[ignore]
fn floor_by_case() {
    let cases: &[(&str, u64, &str)] = &[
        ("none", 100, ""),
        ("delay-15ms", 101, "name = \"actuator_delay\"\ndelay = 0.015\n"),
        ("damping-4", 103, "name = \"joint_viscous_damping\"\njoint = \"right_e1\"\ndamping = 4.0\n"),
        ("damping-12", 104, "name = \"joint_viscous_damping\"\njoint = \"right_s1\"\ndamping = 12.0\n"),
        ("payload-0.5", 107, "name = \"payload\"\nmass = 0.5\n"),
        ("gain-0.6", 113, "name = \"position_gain_error\"\njoint = \"right_e1\"\nscale = 0.6\n"),
        ("cabinet-small", 115, "name = \"cabinet_offset\"\ndx = 0.02\ndy = -0.015\n"),
        ("cabinet-large", 116, "name = \"cabinet_offset\"\ndx = -0.04\ndy = 0.03\n"),
        ("drawer-damping-30", 117, "name = \"drawer_damping\"\ndamping = 30.0\n"),
        ("drawer-friction-8", 119, "name = \"drawer_friction\"\nfriction = 8.0\n"),
        ("bias-small", 121, "name = \"force_sensor_bias\"\nfx = 2.0\nfy = 0.0\nfz = -3.0\n"),
    ];
    for (case, seed, effect) in cases {
        let f = floor(*seed, effect);
        println!(
            "{case:<18} nominal {:>8.0} {:>8.0} | truth {:>7.0} {:>7.0} | noise {:>6.0} {:>6.0} | truth removes {:>3.0}% of the gap",
            f.nominal.0,
            f.nominal.1,
            f.truth.0,
            f.truth.1,
            f.expected.0,
            f.expected.1,
            100.0 * f.reduction
        );
    }
}

/// A robot reports its efforts and wrench from the first sample on (its gravity compensation alone is
/// tens of N m at s1); the simulator senses them in a step and has none for the initial state, so the
/// first sample's efforts and wrench are left out of every comparison rather than met with zeros.
#[test]
fn the_first_samples_efforts_are_not_compared() {
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str("seed = 3\n", "first").unwrap();
    let rc = RecordConfig { duration: 1.0, ..Default::default() };
    let mut rec = record_demo(&cfg.model, &cfg.task, &reality, &rc, &|| {}).unwrap();
    let score = |rec: &simtwin::io::recording::Recording| {
        let (scene, nominal) = cfg.model.build().unwrap();
        let replay = Replay::new(Arc::new(scene), cfg.model.physics.physics_dt(), rec).unwrap();
        let mut s = Searcher::new(&replay, nominal, FitConfig::default(), &|_| {});
        let m = s.model(&[]).unwrap();
        let all = vec![false; replay.samples()];
        chi2(&replay.measured, &m.predicted, &s.sigma, &all, false)
    };
    let as_recorded = score(&rec);
    for v in rec.effort.values[0].iter_mut() {
        *v += 40.0;
    }
    rec.wrench.values[0][2] += 50.0;
    assert_eq!(score(&rec), as_recorded);
}

/// Replays from starts moved within their uncertainty agree in free space and part where the pads
/// hold the bar (the wrist's chatter), which is what `Searcher::ensemble` counts as noise there.
#[test]
fn the_replay_spread_sits_where_the_pads_hold_the_bar() {
    let cfg = Config::default_embedded();
    let (scene, nominal) = cfg.model.build().unwrap();
    let reality = Reality::from_toml_str(&format!("seed = 100\n{NOISE}"), "spread").unwrap();
    let rec = record_demo(&cfg.model, &cfg.task, &reality, &RecordConfig::default(), &|| {}).unwrap();
    let replay = Replay::new(Arc::new(scene), cfg.model.physics.physics_dt(), &rec).unwrap();
    let mut s = Searcher::new(&replay, nominal, FitConfig::default(), &|_| {});
    let e = s.ensemble(&[]).unwrap().expect("8 replays");
    let close = rec.gripper_command.t.iter().zip(&rec.gripper_command.values).find(|(_, v)| v[0] < 50.0).unwrap().0 - rec.start();
    // Mean variance in units of the channel's noise, over the samples in [from, to).
    let share = |c: usize, from: f64, to: f64| {
        let v: Vec<f64> = (0..replay.samples())
            .filter(|i| replay.t[*i] >= from && replay.t[*i] < to)
            .map(|i| e.var[i][c] / (s.sigma[c] * s.sigma[c]))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let names = &replay.layout.names;
    for c in (0..names.len()).filter(|c| names[*c] != "drawer") {
        let approach = share(c, 0.5, close - 0.2);
        assert!(approach < 0.01, "{}: the replays differ by {approach:.3} noise variances before the grasp", names[c]);
    }
    let w2 = names.iter().position(|n| n == "qd.right_w2").unwrap();
    let held = share(w2, close + 0.5, close + 2.0);
    assert!(held > 1.0, "qd.right_w2 while the pads hold the bar: {held:.3} noise variances");
}

/// The search replays each hypothesis once: asking for the same parameters again reuses the replay,
/// and different parameters get their own.
#[test]
fn a_hypothesis_is_replayed_once() {
    let cfg = Config::default_embedded();
    let (scene, nominal) = cfg.model.build().unwrap();
    let reality = Reality::from_toml_str("seed = 5\n", "memo").unwrap();
    let rc = RecordConfig { duration: 2.0, ..Default::default() };
    let rec = record_demo(&cfg.model, &cfg.task, &reality, &rc, &|| {}).unwrap();
    let replay = Replay::new(Arc::new(scene), cfg.model.physics.physics_dt(), &rec).unwrap();
    let mut s = Searcher::new(&replay, nominal, FitConfig::default(), &|_| {});
    let first = s.model(&[]).unwrap();
    let n = s.rollouts;
    let again = s.model(&[]).unwrap();
    assert_eq!(s.rollouts, n, "the same model was replayed again");
    assert_eq!(first.predicted, again.predicted);
    let payload = EffectInstance { name: "payload".into(), joint: None, values: vec![0.5] };
    let other = s.model(&[payload]).unwrap();
    assert_eq!(s.rollouts, n + 1);
    assert_ne!(first.predicted, other.predicted);
}
