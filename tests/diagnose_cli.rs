//! `simtwin rollout --bag --reality` and `simtwin diagnose` from the command line: the files they write,
//! and the errors for bad input.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_simtwin"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("simtwin-diagnose-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn ok(out: std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    String::from_utf8_lossy(&out.stdout).into_owned() + &err
}

fn fails(out: std::process::Output) -> String {
    assert!(!out.status.success(), "succeeded: {}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn rollout_bag_then_diagnose_writes_the_report() {
    let reality = tmp("reality.toml");
    std::fs::write(&reality, "seed = 4\n[noise]\nposition = 0.0005\n\n[[effect]]\nname = \"payload\"\nmass = 0.8\n").unwrap();
    let bag = tmp("measured.bag");
    let text = ok(bin()
        .args(["rollout", "--duration", "4", "--compression", "bz2", "--bag"])
        .arg(&bag)
        .arg("--reality")
        .arg(&reality)
        .output()
        .unwrap());
    assert!(text.contains("1 effects hidden"), "{text}");
    let bag_read = simtwin::io::bag::Bag::read(&bag).unwrap();
    for t in
        ["/robot/joint_states", "/robot/limb/right/joint_command", "/robot/limb/right/endpoint_state", "/cabinet/joint_states"]
    {
        let n = bag_read.on_topic(t).count();
        assert!((400..=402).contains(&n), "{t}: {n} messages in 4 s at 100 Hz");
    }

    // Only the baseline (no search): fast, and the report still has every key.
    let out = tmp("report");
    ok(bin().args(["diagnose", "--max-effects", "0", "--measured"]).arg(&bag).arg("--out").arg(&out).output().unwrap());
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for key in ["effects", "no_effect_supported", "gap_before", "gap_after", "model"] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(report["no_effect_supported"], serde_json::Value::Bool(true), "nothing was searched");
    assert!(report["gap_before"]["q.right_s1"].as_f64().unwrap() > 0.0);
    assert!(out.join("signals.png").exists());
    let model = out.join(report["model"].as_str().unwrap());
    // The corrected model is a config every command loads.
    ok(bin()
        .args(["rollout", "--envs", "1", "--steps", "2", "--actions", "zero", "--config"])
        .arg(&model)
        .arg("--out")
        .arg(tmp("m.csv"))
        .output()
        .unwrap());
}

#[test]
fn bad_inputs_name_the_file_and_the_fix() {
    let e = fails(bin().args(["diagnose", "--measured"]).arg(tmp("nope.bag")).arg("--out").arg(tmp("o1")).output().unwrap());
    assert!(e.contains("nope.bag") && e.contains("cannot read"), "{e}");

    let reality = tmp("bad-reality.toml");
    std::fs::write(&reality, "[[effect]]\nname = \"payload\"\nmass = 1.0\nmass_kg = 2\n").unwrap();
    let e = fails(bin().args(["rollout", "--bag"]).arg(tmp("x.bag")).arg("--reality").arg(&reality).output().unwrap());
    assert!(e.contains("bad-reality.toml") && e.contains("mass_kg"), "{e}");

    // A bag cut short.
    let bag = tmp("cut-source.bag");
    ok(bin().args(["rollout", "--duration", "1", "--compression", "none", "--bag"]).arg(&bag).output().unwrap());
    let bytes = std::fs::read(&bag).unwrap();
    let cut = tmp("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = fails(bin().args(["diagnose", "--measured"]).arg(&cut).arg("--out").arg(tmp("o2")).output().unwrap());
    assert!(e.contains("cut.bag") && e.contains("truncated at byte") && e.contains("t = "), "{e}");
}

/// The loop a lab runs: `excite` writes an identification trajectory and plays it on the emulated
/// robot with a hidden effect, `diagnose` names the effect from its session.bag, and the corrected
/// model loads for every command.
#[test]
fn excite_then_diagnose_names_the_hidden_effect() {
    let reality = tmp("excite-reality.toml");
    std::fs::write(
        &reality,
        "seed = 8\n[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n\n[[effect]]\nname = \"joint_viscous_damping\"\njoint = \"right_e1\"\ndamping = 6.0\n",
    )
    .unwrap();
    let run = tmp("excite");
    let text = ok(bin()
        .args(["excite", "--seed", "3", "--play", "emulated", "--reality"])
        .arg(&reality)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    assert!(text.contains("commands.csv") && text.contains("1 effects hidden"), "{text}");
    assert!(run.join("commands.csv").is_file());
    let out = tmp("excite-diagnose");
    let started = std::time::Instant::now();
    ok(bin().args(["diagnose", "--measured"]).arg(run.join("session.bag")).arg("--out").arg(&out).output().unwrap());
    let seconds = started.elapsed().as_secs_f64();
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let first = &report["effects"][0];
    assert_eq!(
        (first["name"].as_str(), first["joint"].as_str()),
        (Some("joint_viscous_damping"), Some("right_e1")),
        "{report:#}"
    );
    let d = first["params"]["damping"].as_f64().unwrap();
    assert!((d - 6.0).abs() < 0.2 * 6.0, "damping {d} for 6");
    println!("excite + diagnose: damping {d} for 6 in {seconds:.1} s");
}

/// `deploy`'s own session.bag (the demonstration through the twin loop: no drawer channel) is
/// segmented from its signals: the hand closes on the bar, so a contact phase is found.
#[test]
fn a_deploy_session_is_segmented_from_its_signals() {
    let run = tmp("deploy");
    ok(bin().args(["deploy", "--robot", "emulated", "--policy", "demo", "--out"]).arg(&run).output().unwrap());
    let out = tmp("deploy-diagnose");
    ok(bin()
        .args(["diagnose", "--max-effects", "0", "--measured"])
        .arg(run.join("session.bag"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let phases: Vec<&str> = report["segments"].as_array().unwrap().iter().map(|s| s["phase"].as_str().unwrap()).collect();
    assert!(phases.contains(&"contact") && phases.contains(&"motion"), "{phases:?}");
    assert!(report["disagreement_by_phase"].get("contact").is_some(), "{:#}", report["disagreement_by_phase"]);
    assert!(report["verdict"]["outcome"].is_string());
}
