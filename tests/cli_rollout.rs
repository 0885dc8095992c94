//! `simtwin rollout`: the CSV it writes (header from the model's joints), the same trajectories from the
//! CPU and the GPU backend for the same seed and actions, and clear errors for a bad actions file.

#[path = "common/ci.rs"]
mod ci;

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_simtwin"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("simtwin-rollout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn rollout(backend: &[&str], out: &PathBuf, actions: &str) -> std::process::Output {
    bin()
        .args(["rollout", "--envs", "3", "--steps", "60", "--seed", "5", "--start", "grasp", "--actions", actions, "--out"])
        .arg(out)
        .args(backend)
        .output()
        .unwrap()
}

fn table(path: &PathBuf) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    (header, rows)
}

/// Smooth arm actions with the gripper kept closed on the handle, one row per step.
fn held_grasp_actions() -> PathBuf {
    let path = tmp("held.csv");
    let mut text = String::from("step,a0,a1,a2,a3,a4,a5,a6,a7\n");
    for step in 0..60 {
        let a: Vec<String> = (0..7).map(|i| format!("{:.4}", 0.4 * (0.1 * step as f64 + i as f64).sin())).collect();
        text += &format!("{step},{},-1\n", a.join(","));
    }
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn csv_has_the_documented_columns() {
    let out = tmp("cpu.csv");
    let r = rollout(&["--backend", "cpu"], &out, held_grasp_actions().to_str().unwrap());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (header, rows) = table(&out);
    let joints =
        ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2", "right_gripper_l_finger_joint"];
    let mut expected = vec!["step".to_string(), "env".to_string()];
    expected.extend(joints.iter().map(|j| format!("q.{j}")));
    expected.extend(joints.iter().map(|j| format!("qd.{j}")));
    expected.extend(["drawer", "fx", "fy", "fz"].map(String::from));
    assert_eq!(header, expected);
    assert_eq!(rows.len(), 60 * 3);
    assert!(rows.iter().all(|r| r.len() == expected.len() && r.iter().all(|v| v.is_finite())));
    // The gripper starts closed on the handle: the contact force is felt.
    assert!(rows[0][19..22].iter().map(|f| f * f).sum::<f64>().sqrt() > 1.0, "no contact force in the first row: {:?}", &rows[0]);
    assert!(!out.with_extension("csv.tmp").exists());
}

#[test]
fn cpu_and_gpu_rollouts_agree() {
    // Contacts held throughout (a contact that opens on one backend a step before the other would
    // make the two diverge by more than rounding; see the parity test in gpu_parity.rs).
    let actions = held_grasp_actions();
    let (a, b) = (tmp("a.csv"), tmp("b.csv"));
    let r = rollout(&["--backend", "cpu"], &a, actions.to_str().unwrap());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = rollout(&["--backend", "gpu", "--adapter", "software"], &b, actions.to_str().unwrap());
    if !r.status.success() {
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains("no software wgpu adapter"), "{err}");
        ci::missing("cpu_and_gpu_rollouts_agree", &err, "apt-get install mesa-vulkan-drivers");
        return;
    }
    let ((ha, ra), (hb, rb)) = (table(&a), table(&b));
    assert_eq!(ha, hb);
    let mut worst = 0.0f64;
    for (x, y) in ra.iter().zip(&rb) {
        // Joint positions and the drawer; forces to a newton.
        for k in (2..10).chain([18]) {
            worst = worst.max((x[k] - y[k]).abs());
        }
        for k in 19..22 {
            assert!((x[k] - y[k]).abs() < 1.0, "force column {k}: {} vs {}", x[k], y[k]);
        }
    }
    assert!(worst < 1e-3, "CPU and GPU rollouts differ by {worst}");
}

#[test]
fn a_bad_actions_file_is_named_with_its_line() {
    let actions = tmp("actions.csv");
    std::fs::write(&actions, "step,a0,a1,a2,a3,a4,a5,a6,a7\n0,0,0,0,0,0,0,0,1\n1,0,0,NaN,0,0,0,0,1\n").unwrap();
    let out = tmp("bad.csv");
    let r = rollout(&["--backend", "cpu"], &out, actions.to_str().unwrap());
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("actions.csv line 3") && err.contains("a2"), "{err}");
    assert!(!out.exists(), "nothing is written for a bad input");
    std::fs::write(&actions, "step,x\n").unwrap();
    let r = rollout(&["--backend", "cpu"], &out, actions.to_str().unwrap());
    assert!(String::from_utf8_lossy(&r.stderr).contains("header"), "{}", String::from_utf8_lossy(&r.stderr));
}

#[test]
fn an_actions_file_as_a_spreadsheet_exports_it() {
    // A byte-order mark, quoted cells, CRLF line ends: the same actions as the plain file.
    let plain = tmp("plain-actions.csv");
    let mut text = String::from("step,a0,a1,a2,a3,a4,a5,a6,a7\n");
    for step in 0..60 {
        text += &format!("{step},{:.3},0,0,{:.3},0,0,0,-1\n", 0.3 * (0.1 * step as f64).sin(), -0.2 * (0.1 * step as f64).cos());
    }
    std::fs::write(&plain, &text).unwrap();
    let exported: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let cells: Vec<String> = l.split(',').map(|c| format!("\"{c}\"")).collect();
            format!("{}{}\r\n", if i == 0 { "\u{feff}" } else { "" }, cells.join(","))
        })
        .collect();
    let path = tmp("exported-actions.csv");
    std::fs::write(&path, exported).unwrap();
    let (a, b) = (tmp("plain-out.csv"), tmp("exported-out.csv"));
    let r = rollout(&["--backend", "cpu"], &a, plain.to_str().unwrap());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = rollout(&["--backend", "cpu"], &b, path.to_str().unwrap());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn a_bag_is_not_recorded_on_the_gpu_without_saying_so() {
    let bag = tmp("refused.bag");
    let r = bin().args(["rollout", "--bag"]).arg(&bag).args(["--duration", "0.1", "--backend", "gpu"]).output().unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("CPU reference solver") && err.contains("--backend gpu"), "{err}");
    assert!(!bag.exists());
}
