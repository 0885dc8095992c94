//! `simtwin deploy --robot emulated`: the loop against the in-process emulated Baxter from the command
//! line, and the session bag it writes, read back with the reader `simtwin diagnose` uses.

use simtwin::config::Config;
use simtwin::io::recording::{Channels, Recording};
use std::process::Command;

#[test]
fn deploy_writes_a_session_bag_that_diagnose_reads() {
    let dir = std::env::temp_dir().join(format!("simtwin-twin-deploy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .args(["deploy", "--robot", "emulated", "--policy", "demo", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert!(report["emulated_opening"].as_f64().unwrap() >= 0.3, "{report:#}");
    for f in ["timing.json", "session.csv", "periods.png", "following.png"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let cfg = Config::default_embedded();
    let ch = Channels {
        arm_joints: cfg.model.scene.arm_joints.clone(),
        gripper_joint: cfg.model.scene.gripper_joint.clone(),
        drawer_joint: cfg.model.scene.drawer_joint.clone(),
    };
    let rec = Recording::read(&dir.join("session.bag"), &ch).unwrap();
    let commands = report["commands"].as_u64().unwrap() as usize;
    assert_eq!(rec.command.len(), commands);
    assert_eq!(rec.position.len() as u64, report["joint_states"]["received"].as_u64().unwrap());
    assert_eq!(rec.wrench.len() as u64, report["endpoint_states"]["received"].as_u64().unwrap());
    // The gripper opened, then closed on the handle.
    assert!(rec.gripper_command.len() >= 2, "{} gripper commands", rec.gripper_command.len());
    // The gripper's own state is in the bag too, as received: it reported holding the bar.
    let bag = simtwin::io::bag::Bag::read(&dir.join("session.bag")).unwrap();
    let states: Vec<simtwin::io::rosmsg::baxter_core_msgs::EndEffectorState> = bag
        .on_topic(simtwin::io::recording::topics::GRIPPER_STATE)
        .map(|m| simtwin::io::rosmsg::decode(&m.data).unwrap())
        .collect();
    assert_eq!(states.len() as u64, report["joint_states"]["received"].as_u64().unwrap(), "one gripper state per period");
    assert!(states.iter().any(|g| g.gripping == 1) && states.iter().all(|g| (0.0..=100.0).contains(&g.position)));
    assert!(
        (rec.duration() - report["approach_seconds"].as_f64().unwrap() - report["policy_seconds"].as_f64().unwrap()).abs() < 0.05
    );
    // The bag's commands are the ones sent: the last one matches the session log.
    let csv = std::fs::read_to_string(dir.join("session.csv")).unwrap();
    let last: Vec<f64> = csv.lines().last().unwrap().split(',').skip(3).take(7).map(|v| v.parse().unwrap()).collect();
    let sent = rec.command.values.last().unwrap();
    for (a, b) in last.iter().zip(sent) {
        assert!((a - b).abs() < 1e-5, "{last:?} vs {sent:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn deploy_says_what_is_missing() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_simtwin")).arg("deploy").args(args).output().unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = run(&["--run", "no-such-run", "--robot", "emulated"]);
    assert!(e.contains("no-such-run") && e.contains("training run folder"), "{e}");
    let e = run(&["--policy", "sac", "--robot", "emulated"]);
    assert!(e.contains("--policy sac"), "{e}");
    let e = run(&["--robot", "emulated"]);
    assert!(e.contains("--policy demo or --run RUN"), "{e}");
    let e = run(&["--policy", "demo", "--robot", "emulated", "--emulated-config", "no-such-robot.toml"]);
    assert!(e.contains("no-such-robot.toml"), "{e}");
}
