//! What diagnose does with channels that were not measured and with sensor conventions it is not told:
//! - an empty CSV cell is a value nobody measured, never a zero;
//! - a recording without a wrench is diagnosed from the joints alone, and the report says the wrench
//!   was absent;
//! - `channels` leaves groups out of the fit, and the report says which and why;
//! - a wrist sensor tared with the tool on (only contact, zero in free space) is recognised from the
//!   data: nothing is named on a clean sweep, and a payload is still found from the joints.

use serde_json::Value;
use simtwin::config::Config;
use simtwin::io::bag::Compression;
use simtwin::io::recording::{Recording, Series};
use simtwin::sysid::excite::{excitation, ExciteConfig};
use simtwin::sysid::fit::FitConfig;
use simtwin::sysid::record::{record_commands, RecordConfig};
use simtwin::sysid::replay::{EFFORT, POSITION, VELOCITY};
use simtwin::sysid::Reality;
use std::path::PathBuf;

const NOISE: &str = "[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n";

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("simtwin-channels-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn diagnose(name: &str, cfg: &Config, rec: &Recording, fit: FitConfig) -> Value {
    let d = dir(name);
    let bag = d.join("measured.bag");
    rec.write_bag(&bag, Compression::Lz4, &cfg.model.scene.drawer_joint).unwrap();
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let w = simtwin::sysid::diagnose(&bag, &cfg.model, fit, &out, &|_| {}).unwrap();
    println!("{name}:\n{}", w.table);
    w.json
}

/// An excitation sweep (no contact) played on the reference solver with `effects` hidden.
fn sweep(cfg: &Config, seed: u64, effects: &str) -> Recording {
    let ex = excitation(&cfg.model, &ExciteConfig { seed: 5, ..ExciteConfig::default() }).unwrap();
    let reality = Reality::from_toml_str(&format!("seed = {seed}\n{NOISE}{effects}"), "hidden").unwrap();
    record_commands(&cfg.model, &reality, &ex.commands, &RecordConfig::default(), &|| {}).unwrap()
}

const PAYLOAD: &str = "\n[[effect]]\nname = \"payload\"\nmass = 1.2\n";

fn status(report: &Value, group: &str) -> String {
    report["channels"][group]["status"].as_str().unwrap_or("missing").to_string()
}

fn named(report: &Value) -> Vec<String> {
    report["effects"].as_array().unwrap().iter().map(|e| e["name"].as_str().unwrap().to_string()).collect()
}

fn payload_mass(report: &Value) -> f64 {
    let first = &report["effects"][0];
    assert_eq!(first["name"], "payload", "{:#}", report["effects"]);
    first["params"]["mass"].as_f64().unwrap()
}

/// Every force channel is absent from what the verdict states, above or within the noise.
fn force_unscored(report: &Value) {
    let verdict = &report["verdict"];
    let stated: Vec<&str> = verdict["within_noise"]
        .as_array()
        .unwrap()
        .iter()
        .chain(verdict["remaining_above_noise"].as_array().unwrap().iter().map(|r| &r["channel"]))
        .filter_map(|c| c.as_str())
        .collect();
    assert!(!stated.iter().any(|c| c.starts_with('f')), "a force channel that was not scored is stated: {stated:?}");
}

#[test]
fn empty_csv_cells_are_absent_and_never_zero() {
    let cfg = Config::default_embedded();
    let ch = simtwin::sysid::channels(&cfg.model);
    let arm = &cfg.model.scene.arm_joints;
    let mut header = vec!["t".to_string()];
    for p in ["cmd", "q", "qd", "tau"] {
        header.extend(arm.iter().map(|j| format!("{p}.{j}")));
    }
    header.extend(["fx", "fy", "fz", "tx", "ty", "tz"].map(String::from));
    let mut text = header.join(",") + "\n";
    for i in 0..50 {
        let t = 0.01 * i as f64;
        let mut row = vec![format!("{t}")];
        row.extend(std::iter::repeat_n("0.1".to_string(), 4 * arm.len()));
        // The wrench measured in the first half only, its cells empty in the second.
        let w = if i < 25 { "1.5" } else { "" };
        row.extend(std::iter::repeat_n(w.to_string(), 6));
        text += &(row.join(",") + "\n");
    }
    let rec = Recording::from_csv(&PathBuf::from("sweep.csv"), text.as_bytes(), &ch).unwrap();
    assert_eq!(rec.wrench.len(), 25, "rows whose wrench cells are empty carry no wrench sample");
    assert!(rec.wrench.values.iter().flatten().all(|x| *x == 1.5), "no measured wrench value is changed");
    // Beyond the last measured sample the wrench is absent, not held and not zero.
    assert!(rec.wrench.at_within(0.4, 0.05).is_none());
    assert_eq!(rec.wrench.at_within(0.2, 0.05), Some(vec![1.5; 6]));
}

#[test]
fn a_recording_without_a_wrench_is_diagnosed_from_the_joints_alone() {
    let cfg = Config::default_embedded();
    let mut rec = sweep(&cfg, 41, PAYLOAD);
    rec.wrench = Series::new(&["fx", "fy", "fz", "tx", "ty", "tz"]);
    let report = diagnose("no-wrench", &cfg, &rec, FitConfig::default());
    assert_eq!(status(&report, "force"), "absent", "{:#}", report["channels"]);
    assert_eq!(status(&report, "position"), "used");
    force_unscored(&report);
    let mass = payload_mass(&report);
    assert!((mass - 1.2).abs() < 0.15 * 1.2, "{mass}");
    assert!(named(&report).iter().all(|n| n != "force_sensor_bias"), "{:?}", named(&report));
}

#[test]
fn channels_left_out_are_not_scored_and_say_why() {
    let cfg = Config::default_embedded();
    let rec = sweep(&cfg, 42, PAYLOAD);
    let fit = FitConfig { channels: Some(vec![POSITION, VELOCITY, EFFORT]), ..FitConfig::default() };
    let report = diagnose("deselected", &cfg, &rec, fit);
    assert_eq!(status(&report, "force"), "deselected", "{:#}", report["channels"]);
    assert!(report["channels"]["force"]["reason"].as_str().unwrap().contains("--channels"));
    force_unscored(&report);
    let mass = payload_mass(&report);
    assert!((mass - 1.2).abs() < 0.15 * 1.2, "{mass}");
}

/// The recording's wrench replaced by what a wrist sensor tared with the tool on reads in free space:
/// nothing but its own noise (0.02 N, Gaussian, from a fixed stream).
fn tared(rec: &mut Recording, seed: u64) {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut uniform = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    for v in rec.wrench.values.iter_mut() {
        for x in v.iter_mut() {
            let (a, b) = (uniform(), uniform());
            *x = 0.02 * (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos();
        }
    }
}

fn convention(report: &Value) -> String {
    report["nuisances"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["nuisance"] == "wrench_convention")
        .and_then(|n| n["chosen"].as_str())
        .unwrap_or("none chosen")
        .to_string()
}

#[test]
fn a_tared_wrist_sensor_is_recognised_from_the_data() {
    let cfg = Config::default_embedded();
    let mut clean = sweep(&cfg, 43, "");
    tared(&mut clean, 1);
    let report = diagnose("tared-clean", &cfg, &clean, FitConfig::default());
    assert_eq!(convention(&report), "external_tared", "{:#}", report["nuisances"]);
    assert!(named(&report).is_empty(), "a clean recording names {:?}", named(&report));
    assert_eq!(report["verdict"]["outcome"], "within_noise", "{}", report["verdict"]["statement"]);

    let mut payload = sweep(&cfg, 44, PAYLOAD);
    tared(&mut payload, 2);
    let report = diagnose("tared-payload", &cfg, &payload, FitConfig::default());
    assert_eq!(convention(&report), "external_tared", "{:#}", report["nuisances"]);
    let mass = payload_mass(&report);
    assert!((mass - 1.2).abs() < 0.15 * 1.2, "{mass}");
}
