//! Data with an effect hidden in it (made by the recorded demonstration on a robot with a hidden
//! reality, with sensor noise, written as a bag and read back); diagnose is not told about it. It must
//! name the effect first, fit its parameters within 15% and remove at least 70% of the held-out gap
//! above the noise; data without an effect gives "no effect supported"; data with two effects names both.
//! No case may name an effect that was not hidden. A servo's velocity filter, a nuisance, must be fitted
//! as one (within 15%, named as no effect) where it was hidden, and nowhere else.
//!
//! One parameter is not observable in this task, and the tests say so instead of asking for it: the
//! cabinet's offset along the handle bar (`cabinet_offset.dy`). The demonstration grasps the bar where
//! the arm's commands put the gripper, and a bar shifted along its own axis is grasped the same way a
//! little off its centre: no recorded signal changes. Diagnose must report it as not identified (and
//! leave it at zero in the corrected model) rather than invent a value.
//!
//! CI runs the whole matrix, every effect of the library at two magnitudes (about 5 minutes on two
//! cores): `cargo test --release --test diagnose_hidden -- --nocapture` prints one line per case.
//!
//! The replay is chaotic while the pads hold the bar (the wrist rolls bang-bang at the physics rate,
//! because a pad's force acts at the bar's closest point, which jumps from one edge of the pad to the
//! other), so at some seeds even the true model leaves much of the gap: the recording's chatter and
//! the replay's fall differently. Each case's ceiling, the share of the gap the hidden effects
//! themselves remove when replayed, is measured beside it, and where it lies below 70% the fit must
//! reach 90% of it instead (drawer-damping-30 and bias-small, whose true models remove 56% and 54%).

use serde_json::Value;
use simtwin::config::Config;
use simtwin::io::bag::Compression;
use simtwin::io::recording::Recording;
use simtwin::sysid::fit::{FitConfig, Searcher};
use simtwin::sysid::record::{record_demo, RecordConfig};
use simtwin::sysid::replay::Replay;
use simtwin::sysid::report::robust_gap_reduction;
use simtwin::sysid::Reality;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const NOISE: &str = "[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\ndrawer = 0.0005\n";

/// An effect hidden in the data: its TOML lines and the values diagnose must find.
struct Hidden {
    name: &'static str,
    joint: Option<&'static str>,
    params: Vec<(&'static str, f64)>,
}

fn hidden(name: &'static str, joint: Option<&'static str>, params: &[(&'static str, f64)]) -> Hidden {
    Hidden { name, joint, params: params.to_vec() }
}

/// Parameters no recorded signal of this task depends on (see the module comment).
const UNOBSERVABLE: [(&str, &str); 1] = [("cabinet_offset", "dy")];

fn reality_toml(seed: u64, effects: &[Hidden]) -> String {
    let mut s = format!("seed = {seed}\n{NOISE}");
    for e in effects {
        s += &format!("\n[[effect]]\nname = \"{}\"\n", e.name);
        if let Some(j) = e.joint {
            s += &format!("joint = \"{j}\"\n");
        }
        for (k, v) in &e.params {
            s += &format!("{k} = {v:?}\n");
        }
    }
    s
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("simtwin-hidden-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The share of the held-out gap above the noise that the hidden effects themselves remove, replayed on
/// the bag as diagnose replays it: what a perfect fit would reach.
fn ceiling(cfg: &Config, bag: &Path, reality: &Reality) -> f64 {
    let (scene, nominal) = cfg.model.build().unwrap();
    let rec = Recording::read(bag, &simtwin::sysid::channels(&cfg.model)).unwrap();
    let replay = Replay::new(Arc::new(scene), cfg.model.physics.physics_dt(), &rec).unwrap();
    let mut s = Searcher::new(&replay, nominal, FitConfig::default(), &|_| {});
    let (nominal, truth) = (s.model(&[]).unwrap(), s.model(&reality.effects).unwrap());
    // Scored as the report scores them (with each one's effort calibration where the fit fits one).
    let (nominal, truth) = (s.as_scored(&nominal.predicted).0, s.as_scored(&truth.predicted).0);
    robust_gap_reduction(&replay, &nominal, &truth, &s.held, &s.sigma)
}

/// Records the demonstration with the hidden effects, writes a bag, diagnoses it; returns report.json
/// and the case's ceiling.
fn diagnose(case: &str, seed: u64, effects: &[Hidden]) -> (Value, f64) {
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str(&reality_toml(seed, effects), case).unwrap();
    let rec = record_demo(&cfg.model, &cfg.task, &reality, &RecordConfig::default(), &|| {}).unwrap();
    let d = dir(case);
    let bag = d.join("measured.bag");
    rec.write_bag(&bag, Compression::Lz4, &cfg.model.scene.drawer_joint).unwrap();
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let written = simtwin::sysid::diagnose(&bag, &cfg.model, FitConfig::default(), &out, &|_| {}).unwrap();
    // The corrected model loads as a config, as `simtwin diagnose` writes it (the checked configuration
    // with the corrected model).
    let corrected = Config { model: written.model.clone(), ..cfg.clone() };
    Config::parse(&corrected.to_toml().unwrap(), written.json["model"].as_str().unwrap()).unwrap().model.build().unwrap();
    assert!(out.join("signals.png").exists());
    (written.json, ceiling(&cfg, &bag, &reality))
}

/// Problems with a report against what was hidden (empty when it passes).
fn check(report: &Value, hidden: &[Hidden], ceiling: f64) -> Vec<String> {
    let mut bad = Vec::new();
    let is_nuisance = |h: &&Hidden| simtwin::sysid::effect::find(h.name).expect("a library effect").nuisance();
    let nuisances: Vec<&Hidden> = hidden.iter().filter(is_nuisance).collect();
    let fitted = report["nuisances"].as_array().unwrap();
    for h in &nuisances {
        let Some(f) = fitted.iter().find(|f| f["name"] == h.name) else {
            bad.push(format!("the nuisance {} was not fitted; nuisances {}", h.name, report["nuisances"]));
            continue;
        };
        for (p, truth) in &h.params {
            let got = f["params"][*p].as_f64().unwrap();
            if (got - truth).abs() > 0.15 * truth.abs() {
                bad.push(format!("{}.{p} = {got}, hidden {truth} (more than 15% off)", h.name));
            }
        }
    }
    if fitted.len() > nuisances.len() {
        bad.push(format!("{} nuisances fitted for {} hidden: {}", fitted.len(), nuisances.len(), report["nuisances"]));
    }
    let effects: Vec<&Hidden> = hidden.iter().filter(|h| !is_nuisance(h)).collect();
    let found = report["effects"].as_array().unwrap();
    if effects.is_empty() {
        if report["no_effect_supported"] != Value::Bool(true) {
            bad.push(format!("no effect was hidden, found {}", report["effects"]));
        }
        if nuisances.is_empty() {
            return bad;
        }
    }
    for (k, h) in effects.iter().enumerate() {
        // One effect: it must come first; two: both must be named (in either order).
        let hit = found
            .iter()
            .enumerate()
            .find(|(i, f)| f["name"] == h.name && f["joint"].as_str() == h.joint && (effects.len() > 1 || *i == 0));
        let Some((_, f)) = hit else {
            bad.push(format!("{} ({:?}) not named (effect {k}); found {}", h.name, h.joint, report["effects"]));
            continue;
        };
        let norm = h.params.iter().map(|(_, v)| v * v).sum::<f64>().sqrt();
        for (p, truth) in &h.params {
            if UNOBSERVABLE.contains(&(h.name, *p)) {
                if f["identified"][*p] != Value::Bool(false) {
                    bad.push(format!(
                        "{}.{p} cannot be observed here but was reported as identified: {}",
                        h.name, f["params"][*p]
                    ));
                }
                continue;
            }
            let got = f["params"][*p].as_f64().unwrap();
            // Within 15% of the value (of the vector's size for a component that is zero).
            let tol = 0.15 * if *truth == 0.0 { norm } else { truth.abs() };
            if (got - truth).abs() > tol {
                bad.push(format!("{}.{p} = {got}, hidden {truth} (more than 15% off)", h.name));
            }
        }
    }
    if found.len() > effects.len() && !effects.is_empty() {
        bad.push(format!("{} effects named for {} hidden: {}", found.len(), effects.len(), report["effects"]));
    }
    let reduction = report["gap_reduction"].as_f64().unwrap();
    let required = if ceiling < 0.7 { 0.9 * ceiling } else { 0.7 };
    if reduction < required {
        bad.push(format!(
            "the held-out gap above the noise shrank by {:.0}% only (the hidden effects themselves: {:.0}%)",
            100.0 * reduction,
            100.0 * ceiling
        ));
    }
    bad
}

/// Every effect at two magnitudes, no effect, and two at once; the seed of each case's noise is 100 plus
/// its place in this list.
fn cases() -> Vec<(&'static str, Vec<Hidden>)> {
    vec![
        ("none", vec![]),
        ("delay-15ms", vec![hidden("actuator_delay", None, &[("delay", 0.015)])]),
        ("delay-30ms", vec![hidden("actuator_delay", None, &[("delay", 0.03)])]),
        ("damping-4", vec![hidden("joint_viscous_damping", Some("right_e1"), &[("damping", 4.0)])]),
        ("damping-12", vec![hidden("joint_viscous_damping", Some("right_s1"), &[("damping", 12.0)])]),
        ("friction-2", vec![hidden("joint_coulomb_friction", Some("right_e1"), &[("friction", 2.0)])]),
        ("friction-5", vec![hidden("joint_coulomb_friction", Some("right_s1"), &[("friction", 5.0)])]),
        ("payload-0.5", vec![hidden("payload", None, &[("mass", 0.5)])]),
        ("payload-1.5", vec![hidden("payload", None, &[("mass", 1.5)])]),
        ("gravity-minus10", vec![hidden("gravity_compensation_error", None, &[("error", -0.1)])]),
        ("gravity-plus20", vec![hidden("gravity_compensation_error", None, &[("error", 0.2)])]),
        ("offset-0.02", vec![hidden("joint_position_offset", Some("right_w1"), &[("offset", 0.02)])]),
        ("offset-minus0.05", vec![hidden("joint_position_offset", Some("right_e1"), &[("offset", -0.05)])]),
        ("gain-0.6", vec![hidden("position_gain_error", Some("right_e1"), &[("scale", 0.6)])]),
        ("gain-1.5", vec![hidden("position_gain_error", Some("right_s1"), &[("scale", 1.5)])]),
        ("cabinet-small", vec![hidden("cabinet_offset", None, &[("dx", 0.02), ("dy", -0.015)])]),
        ("cabinet-large", vec![hidden("cabinet_offset", None, &[("dx", -0.04), ("dy", 0.03)])]),
        ("drawer-damping-30", vec![hidden("drawer_damping", None, &[("damping", 30.0)])]),
        ("drawer-damping-80", vec![hidden("drawer_damping", None, &[("damping", 80.0)])]),
        ("drawer-friction-8", vec![hidden("drawer_friction", None, &[("friction", 8.0)])]),
        ("drawer-friction-25", vec![hidden("drawer_friction", None, &[("friction", 25.0)])]),
        ("bias-small", vec![hidden("force_sensor_bias", None, &[("fx", 2.0), ("fy", 0.0), ("fz", -3.0)])]),
        ("bias-large", vec![hidden("force_sensor_bias", None, &[("fx", -5.0), ("fy", 4.0), ("fz", 1.0)])]),
        (
            "two-delay-drawer",
            vec![hidden("actuator_delay", None, &[("delay", 0.02)]), hidden("drawer_friction", None, &[("friction", 20.0)])],
        ),
        (
            "two-payload-bias",
            vec![
                hidden("payload", None, &[("mass", 1.0)]),
                hidden("force_sensor_bias", None, &[("fx", 3.0), ("fy", -2.0), ("fz", 0.0)]),
            ],
        ),
        ("servo-filter-8ms", vec![hidden("servo_velocity_filter", None, &[("time_constant", 0.008)])]),
        (
            "servo-filter-and-damping",
            vec![
                hidden("servo_velocity_filter", None, &[("time_constant", 0.015)]),
                hidden("joint_viscous_damping", Some("right_s1"), &[("damping", 8.0)]),
            ],
        ),
    ]
}

/// The whole matrix; prints one line per case and fails at the end if any case failed.
#[test]
fn full_matrix() {
    let cases = cases();
    let mut failed = Vec::new();
    for (i, (case, effects)) in cases.iter().enumerate() {
        let (report, ceiling) = diagnose(case, 100 + i as u64, effects);
        let bad = check(&report, effects, ceiling);
        let found: Vec<String> = report["effects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                format!(
                    "{}{} {}",
                    e["name"].as_str().unwrap(),
                    e["joint"].as_str().map(|j| format!("({j})")).unwrap_or_default(),
                    e["params"]
                )
            })
            .collect();
        println!(
            "{case:<20} {:<4} found [{}] gap reduction {:.2} (hidden effects: {ceiling:.2}) in {:.1} s {}",
            if bad.is_empty() { "ok" } else { "FAIL" },
            found.join("; "),
            report["gap_reduction"].as_f64().unwrap(),
            report["seconds"].as_f64().unwrap(),
            if bad.is_empty() { String::new() } else { format!("{bad:?}") }
        );
        if !bad.is_empty() {
            failed.push(case.to_string());
        }
    }
    assert!(failed.is_empty(), "failed: {failed:?}");
}

/// One case of the matrix by name, for working on it, with its candidates: `HIDDEN_CASE=bias-small
/// cargo test --release --test diagnose_hidden one_case -- --ignored --nocapture`.
#[test]
#[ignore]
fn one_case() {
    // Run with `--ignored` and no case named, it has nothing to do.
    let Ok(name) = std::env::var("HIDDEN_CASE") else {
        println!("one_case: set HIDDEN_CASE to a case of the matrix");
        return;
    };
    let (i, (case, effects)) = cases().into_iter().enumerate().find(|(_, (c, _))| *c == name).expect("a case of the matrix");
    let (report, ceiling) = diagnose(case, 100 + i as u64, &effects);
    let bad = check(&report, &effects, ceiling);
    println!("the hidden effects themselves remove {:.0}% of the gap", 100.0 * ceiling);
    println!("{case}: {}\n{:#}", if bad.is_empty() { "ok".to_string() } else { format!("{bad:?}") }, report["effects"]);
    for r in report["candidates"].as_array().into_iter().flatten() {
        println!("{r}");
    }
    assert!(bad.is_empty(), "{case}: {bad:?}");
}

/// The recorded pull opens the drawer nearly fully and ends short of its stop; the hand then lets go
/// and the arm comes to rest in free space (see `sysid::record`).
#[test]
fn the_recorded_pull_ends_short_of_the_stop() {
    let cfg = Config::default_embedded();
    let (scene, _) = cfg.model.build().unwrap();
    let travel = scene.tree.dofs[scene.drawer_dof].upper as f64;
    let reality = Reality::from_toml_str("seed = 1\n", "nominal").unwrap();
    let rec = record_demo(&cfg.model, &cfg.task, &reality, &RecordConfig::default(), &|| {}).unwrap();
    let opening: Vec<f64> = rec.drawer.values.iter().map(|v| v[0]).collect();
    let most = opening.iter().copied().fold(f64::MIN, f64::max);
    let last = *opening.last().unwrap();
    let margin = simtwin::task::DRAWER_DONE_MARGIN;
    assert!(most < travel - 0.5 * margin, "the drawer reached {most:.4} m of its {travel} m travel");
    assert!(last > travel - 3.0 * margin, "the pull opened the drawer {last:.4} m only");
    let n = rec.position.len();
    let moved = (0..rec.position.values[0].len())
        .map(|c| (rec.position.values[n - 1][c] - rec.position.values[n - 101][c]).abs())
        .fold(0.0f64, f64::max);
    assert!(moved < 1e-4, "the arm still moves in the last second: {moved} rad");
    let speed = rec.velocity.values[n - 101..].iter().flat_map(|v| v.iter().map(|x| x.abs())).fold(0.0f64, f64::max);
    assert!(speed < 1e-3, "a joint reports {speed} rad/s in the last second");
    // ... having let go of the bar: no force at the end effector, the fingers open.
    let wrench = rec.wrench.values.last().unwrap();
    assert!(wrench[..3].iter().all(|f| f.abs() < 0.1), "the hand still holds the bar: {wrench:?}");
    assert_eq!(rec.gripper_command.values.last().unwrap(), &vec![100.0], "the gripper's last command opens it");
}
