//! Safety stops over ROS, provoked on real processes: Ctrl-C (SIGINT) stops deploy at once, and a robot
//! that goes silent (the emulator killed) stops it for stale feedback; either way Baxter's defaults are
//! published back and the session is written.

mod ros_support;

use ros_support::{master, read_json, temp_dir, wait};
use std::process::{Command, Stdio};
use std::time::Duration;

fn signal(pid: u32, sig: &str) {
    let st = Command::new("kill").args([sig, &pid.to_string()]).status().unwrap();
    assert!(st.success(), "kill {sig} {pid}");
}

#[test]
fn ctrl_c_stops_deploy_at_once() {
    let Some(m) = master("ros_safety_sigint") else { return };
    let dir = temp_dir("ros_safety_sigint");
    let emulate = m
        .simtwin()
        .args(["emulate", "--exit-after-idle", "1.0", "--duration", "40", "--out"])
        .arg(dir.join("emulate"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deploy =
        m.simtwin().args(["deploy", "--policy", "demo", "--out"]).arg(dir.join("deploy")).stderr(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(4));
    signal(deploy.id(), "-INT");
    let d = wait(deploy, Duration::from_secs(10), "simtwin deploy");
    let e = wait(emulate, Duration::from_secs(20), "simtwin emulate");
    let log = String::from_utf8_lossy(&d.stderr);
    assert!(!d.status.success() && log.contains("interrupted (Ctrl-C)"), "{log}");
    let report = read_json(&dir.join("deploy/report.json"));
    assert_eq!(report["stop"]["kind"], "interrupted", "{report:#}");
    // It ran about 4 s (start, approach, policy) and not one episode.
    let ran = report["approach_seconds"].as_f64().unwrap() + report["policy_seconds"].as_f64().unwrap();
    assert!(ran < 5.0, "ran {ran:.2} s after Ctrl-C at about 4 s");
    let emu = read_json(&dir.join("emulate/emulate.json"));
    assert!(
        emu["command_timeouts"].as_u64().unwrap() >= 1,
        "the arm holds after the last command: {emu:#}\n{}",
        String::from_utf8_lossy(&e.stderr)
    );
    assert_eq!(
        (emu["speed_ratio"].as_f64(), emu["command_timeout"].as_f64()),
        (Some(0.3), Some(0.2)),
        "Baxter's defaults restored"
    );
}

#[test]
fn silent_robot_stops_deploy_for_stale_feedback() {
    let Some(m) = master("ros_safety_stale") else { return };
    let dir = temp_dir("ros_safety_stale");
    let mut emulate = m
        .simtwin()
        .args(["emulate", "--duration", "40", "--out"])
        .arg(dir.join("emulate"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deploy =
        m.simtwin().args(["deploy", "--policy", "demo", "--out"]).arg(dir.join("deploy")).stderr(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(4));
    emulate.kill().unwrap();
    let _ = emulate.wait();
    let d = wait(deploy, Duration::from_secs(10), "simtwin deploy");
    let log = String::from_utf8_lossy(&d.stderr);
    assert!(!d.status.success() && log.contains("stale feedback"), "{log}");
    let report = read_json(&dir.join("deploy/report.json"));
    assert_eq!(report["stop"]["kind"], "stale", "{report:#}");
    let age = report["stop"]["age"].as_f64().unwrap();
    assert!(age > 0.1 && age < 0.2, "stopped {age:.3} s after the last feedback");
    assert!(dir.join("deploy/session.bag").is_file());
}
