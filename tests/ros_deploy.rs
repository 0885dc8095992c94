//! End to end over a real ROS master: `simtwin emulate` stands in for Baxter, `simtwin deploy --policy
//! demo` runs the twin loop against it, each in its own process; with a hidden cabinet offset, with the
//! Twin module and without it.

mod ros_support;

use ros_support::{master, read_json, temp_dir, wait};
use std::process::Stdio;
use std::time::Duration;

/// Runs emulate and deploy against one master; returns (deploy report, emulate summary, deploy stderr,
/// whether deploy exited successfully: it fails when a safety stop ended the session).
fn session(
    name: &str,
    reality: Option<&str>,
    deploy_args: &[&str],
) -> Option<(serde_json::Value, serde_json::Value, String, bool)> {
    session_with(name, reality, &[], deploy_args)
}

fn session_with(
    name: &str,
    reality: Option<&str>,
    emulate_args: &[&str],
    deploy_args: &[&str],
) -> Option<(serde_json::Value, serde_json::Value, String, bool)> {
    let m = master(name)?;
    let dir = temp_dir(name);
    let mut emulate = m.simtwin();
    emulate.args(["emulate", "--exit-after-idle", "1.0", "--duration", "60", "--out"]).arg(dir.join("emulate"));
    emulate.args(emulate_args);
    if let Some(text) = reality {
        let path = dir.join("reality.toml");
        std::fs::write(&path, text).unwrap();
        emulate.arg("--reality").arg(&path);
    }
    let emulate = emulate.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let deploy = m
        .simtwin()
        .args(["deploy", "--policy", "demo"])
        .args(deploy_args)
        .arg("--out")
        .arg(dir.join("deploy"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let d = wait(deploy, Duration::from_secs(90), "simtwin deploy");
    let e = wait(emulate, Duration::from_secs(30), "simtwin emulate");
    let (dlog, elog) = (String::from_utf8_lossy(&d.stderr).to_string(), String::from_utf8_lossy(&e.stderr).to_string());
    assert!(e.status.success(), "emulate failed:\n{elog}");
    let report_path = dir.join("deploy/report.json");
    assert!(report_path.is_file(), "deploy wrote no report:\n{dlog}\nemulate:\n{elog}");
    Some((read_json(&report_path), read_json(&dir.join("emulate/emulate.json")), format!("{dlog}\n{elog}"), d.status.success()))
}

#[test]
fn demo_opens_the_emulated_drawer_over_ros() {
    let Some((report, emu, log, ok)) = session("ros_deploy_nominal", None, &[]) else { return };
    eprintln!("{log}");
    assert!(ok && report["stop"].is_null(), "{log}");
    let opening = emu["final_opening"].as_f64().unwrap();
    assert!(opening >= 0.3, "the emulated drawer opened {opening:.3} m over ROS; the task needs 0.3 m\n{emu:#}");
    assert_eq!(emu["commands_refused"].as_u64(), Some(0), "{emu:#}");
    // Baxter's defaults restored by deploy on exit, the session's values seen while it ran.
    assert_eq!((emu["speed_ratio"].as_f64(), emu["command_timeout"].as_f64()), (Some(0.3), Some(0.2)), "{emu:#}");
    // 100 Hz for the whole session: the approach, then the policy until the drawer is fully open in the
    // twin and the arm has held still (the task's end).
    assert!(!report["task_done_at"].is_null(), "{report:#}");
    let seconds = report["approach_seconds"].as_f64().unwrap() + report["policy_seconds"].as_f64().unwrap();
    let commands = report["timing"]["commands"].as_u64().unwrap() as f64;
    assert!(
        seconds > 4.0 && (commands - 100.0 * seconds).abs() < 0.05 * 100.0 * seconds,
        "{commands} commands in {seconds:.2} s\n{report:#}"
    );
}

/// A Twin-Net trained by the CLI on half the default dataset, once for this file.
fn twin_net() -> std::path::PathBuf {
    static NET: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    NET.get_or_init(|| {
        let dir = temp_dir("ros_deploy_twin_net");
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_simtwin"))
            .args([
                "twin",
                "train",
                "--backend",
                "cpu",
                "--envs",
                "128",
                "--episodes",
                "4",
                "--epochs",
                "20",
                "--seed",
                "3",
                "--out",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "twin train failed:\n{}", String::from_utf8_lossy(&out.stderr));
        dir
    })
    .clone()
}

#[test]
fn hidden_4cm_offset_the_twin_module_opens_the_drawer_and_without_it_is_reported() {
    // The cabinet stands 4 cm nearer the robot than the twin believes (world x toward the robot).
    let reality = "[[effect]]\nname = \"cabinet_offset\"\ndx = 0.04\ndy = 0.0\n";
    let net = twin_net();
    let net = net.to_str().unwrap();
    let Some((report, emu, log, ok)) = session("ros_deploy_offset_twin", Some(reality), &["--twin", net]) else { return };
    eprintln!("{log}");
    let opening = emu["final_opening"].as_f64().unwrap();
    let corrections = report["corrections"].as_array().unwrap();
    eprintln!(
        "hidden 4 cm offset, Twin module on: emulated drawer {opening:.3} m after {} corrections, twin cabinet moved {:+.3} m",
        corrections.len(),
        report["twin_cabinet_offset_m"].as_f64().unwrap()
    );
    assert!(ok && report["stop"].is_null(), "with the Twin module the session must end without a stop\n{log}");
    assert!(opening >= 0.3, "with the Twin module the emulated drawer opened {opening:.3} m\n{report:#}");
    assert!(!corrections.is_empty() && report["twin_module"] == true, "{report:#}");
    assert!((report["twin_cabinet_offset_m"].as_f64().unwrap() - 0.04).abs() < 0.01, "{report:#}");

    // Without the module: reported as it comes out, not required. What is required: the session ends at
    // its end or at a safety stop (the fingers running into the cabinet push the wrench over its
    // limit), and says which.
    let Some((report, emu, log, ok)) = session("ros_deploy_offset_no_twin", Some(reality), &["--no-twin"]) else { return };
    let opening = emu["final_opening"].as_f64().unwrap();
    let stop = &report["stop"];
    eprintln!(
        "hidden 4 cm offset, Twin module off: emulated drawer {opening:.3} m ({}); stop: {}",
        if opening >= 0.3 { "success" } else { "failure" },
        if stop.is_null() { "none".to_string() } else { stop.to_string() }
    );
    assert_eq!(report["twin_module"], false, "{report:#}");
    assert_eq!(ok, stop.is_null(), "deploy's exit status must say whether it stopped early\n{log}");
    assert!(stop.is_null() || stop["kind"] == "wrench", "{log}");
}

/// The same over ROS against a Baxter that is not the twin (`emulate --robot-model other`: its servos
/// lag and are softer, its commands are delayed, its force is biased, drifts and is noisier, its gripper
/// is slower and reads off, its joint states carry no finger joint). At the nominal placement the module
/// must not turn the success into a failure; 4 cm nearer it must open the drawer.
#[test]
fn on_another_robot_the_module_corrects_only_what_the_robot_feels() {
    let net = twin_net();
    let net = net.to_str().unwrap();
    let other = ["--robot-model", "other"];
    let Some((report, emu, log, ok)) = session_with("ros_deploy_other_nominal", None, &other, &["--twin", net]) else { return };
    eprintln!("{log}");
    let opening = emu["final_opening"].as_f64().unwrap();
    let kept: Vec<_> = report["corrections"].as_array().unwrap().iter().filter(|c| c["undone_at"].is_null()).collect();
    assert!(ok && report["stop"].is_null(), "{log}");
    assert!(opening >= 0.3, "nominal placement on the other robot: the drawer opened {opening:.3} m\n{report:#}");
    assert!(kept.is_empty(), "corrections kept at the nominal placement: {kept:#?}");
    assert!(report["twin_calibration"]["samples"].as_u64().unwrap() > 50, "{:#}", report["twin_calibration"]);

    let reality = "[[effect]]\nname = \"cabinet_offset\"\ndx = 0.04\ndy = 0.0\n";
    let Some((report, emu, log, ok)) = session_with("ros_deploy_other_offset", Some(reality), &other, &["--twin", net]) else {
        return;
    };
    eprintln!("{log}");
    let opening = emu["final_opening"].as_f64().unwrap();
    assert!(ok && report["stop"].is_null(), "{log}");
    assert!(opening >= 0.3, "4 cm nearer on the other robot, with the module: the drawer opened {opening:.3} m\n{report:#}");
    assert!((report["twin_cabinet_offset_m"].as_f64().unwrap() - 0.04).abs() < 0.015, "{report:#}");
}
