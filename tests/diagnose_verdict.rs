//! What diagnose may say about what remains, on recordings that are not the scripted demonstration and
//! on one whose mismatch no candidate effect can express:
//! - a demonstration whose joint encoders carry a slow ripple (no effect of the library makes one) must
//!   never be called "within noise": the verdict is "unexplained", or effects named with the ripple
//!   stated as what remains;
//! - an excitation sweep (`simtwin excite`'s trajectory, no cabinet contact, no gripper commands) is
//!   segmented into rest and motion from its signals, a payload hidden in it is named and fitted, and
//!   the clean sweep is explained to within its noise.

use serde_json::Value;
use simtwin::config::Config;
use simtwin::io::bag::Compression;
use simtwin::io::recording::Recording;
use simtwin::sysid::excite::{excitation, ExciteConfig};
use simtwin::sysid::fit::FitConfig;
use simtwin::sysid::record::{record_commands, record_demo, RecordConfig};
use simtwin::sysid::Reality;
use std::path::PathBuf;

const NOISE: &str = "[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\ndrawer = 0.0005\n";

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("simtwin-verdict-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn diagnose(name: &str, cfg: &Config, rec: &Recording) -> Value {
    let d = dir(name);
    let bag = d.join("measured.bag");
    rec.write_bag(&bag, Compression::Lz4, &cfg.model.scene.drawer_joint).unwrap();
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let w = simtwin::sysid::diagnose(&bag, &cfg.model, FitConfig::default(), &out, &|_| {}).unwrap();
    println!("{name}:\n{}", w.table);
    w.json
}

fn remaining(report: &Value) -> Vec<String> {
    report["verdict"]["remaining_above_noise"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["channel"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_mismatch_no_candidate_expresses_is_never_within_noise() {
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str(&format!("seed = 21\n{NOISE}"), "nominal").unwrap();
    let mut rec = record_demo(&cfg.model, &cfg.task, &reality, &RecordConfig::default(), &|| {}).unwrap();
    // An encoder ripple: each arm joint reads 4 mrad (8 times the noise) off, slowly and smoothly,
    // with its own phase. The drives close on the true angle, so only the readings change.
    let t0 = rec.start();
    for (t, v) in rec.position.t.iter().zip(rec.position.values.iter_mut()) {
        for (k, x) in v.iter_mut().take(7).enumerate() {
            *x += 0.004 * (std::f64::consts::TAU * 0.37 * (t - t0) + k as f64).sin();
        }
    }
    let report = diagnose("ripple", &cfg, &rec);
    let outcome = report["verdict"]["outcome"].as_str().unwrap();
    let statement = report["verdict"]["statement"].as_str().unwrap();
    assert_ne!(outcome, "within_noise", "{statement}");
    let expected = if report["effects"].as_array().unwrap().is_empty() { "unexplained" } else { "effects_named" };
    assert_eq!(outcome, expected, "{statement}");
    let left = remaining(&report);
    let positions = left.iter().filter(|c| c.starts_with("q.")).count();
    assert!(positions >= 5, "the ripple is in every joint's reading, and at least 5 must be stated: {left:?}");
    assert!(statement.contains("above the noise"), "{statement}");
}

fn sweep(cfg: &Config, seed: u64) -> Vec<Vec<f64>> {
    let ex = excitation(&cfg.model, &ExciteConfig { seed, ..ExciteConfig::default() }).unwrap();
    assert!(ex.clearance >= 0.1, "{}", ex.clearance);
    ex.commands
}

#[test]
fn an_excitation_sweep_is_segmented_and_diagnosed() {
    let cfg = Config::default_embedded();
    let commands = sweep(&cfg, 5);
    let (scene, _) = cfg.model.build().unwrap();
    for c in &commands {
        for (x, &d) in c.iter().zip(&scene.arm_dofs) {
            let dof = &scene.tree.dofs[d];
            assert!(*x >= dof.lower as f64 && *x <= dof.upper as f64);
        }
    }
    let speed = commands.windows(2).flat_map(|w| w[0].iter().zip(&w[1]).map(|(a, b)| (b - a).abs() * 100.0)).fold(0.0, f64::max);
    assert!(speed <= 0.6 + 1e-9, "{speed} rad/s");

    let reality =
        Reality::from_toml_str(&format!("seed = 31\n{NOISE}\n[[effect]]\nname = \"payload\"\nmass = 1.2\n"), "payload").unwrap();
    let rec = record_commands(&cfg.model, &reality, &commands, &RecordConfig::default(), &|| {}).unwrap();
    let report = diagnose("sweep-payload", &cfg, &rec);
    let segments: Vec<&str> = report["segments"].as_array().unwrap().iter().map(|s| s["phase"].as_str().unwrap()).collect();
    assert_eq!(segments.first(), Some(&"rest"), "{segments:?}");
    assert_eq!(segments.last(), Some(&"rest"), "{segments:?}");
    assert!(segments.contains(&"motion") && !segments.contains(&"contact"), "{segments:?}");
    let first = &report["effects"][0];
    assert_eq!(first["name"], "payload", "{:#}", report["effects"]);
    let mass = first["params"]["mass"].as_f64().unwrap();
    assert!((mass - 1.2).abs() < 0.15 * 1.2, "{mass}");

    let clean = Reality::from_toml_str(&format!("seed = 32\n{NOISE}"), "clean").unwrap();
    let rec = record_commands(&cfg.model, &clean, &commands, &RecordConfig::default(), &|| {}).unwrap();
    let report = diagnose("sweep-clean", &cfg, &rec);
    assert_eq!(report["verdict"]["outcome"], "within_noise", "{}", report["verdict"]["statement"]);
}
