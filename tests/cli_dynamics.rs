//! `simtwin dynamics` as a user runs it: the built binary, JSON lines on stdin, JSON lines on stdout.
//! The rigid-body terms are checked against each other (M qdd = tau - bias, bias = gravity at rest,
//! M symmetric), the link poses against the URDF (every link present, fixed links where the file puts
//! them), and bad input lines against the error they must produce without stopping the command.

// Matrices are indexed by row and column, as the equations read.
#![allow(clippy::needless_range_loop)]

use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BAXTER_JOINTS: [&str; 9] = [
    "right_s0",
    "right_s1",
    "right_e0",
    "right_e1",
    "right_w0",
    "right_w1",
    "right_w2",
    "right_gripper_l_finger_joint",
    "right_gripper_r_finger_joint",
];

/// A Baxter state inside the joint limits, away from singular poses.
const Q1: [f64; 9] = [0.3, -0.5, 0.7, 1.2, -0.4, 0.9, 0.2, 0.01, -0.01];
const QD1: [f64; 9] = [0.5, -0.3, 0.2, 0.8, -1.0, 0.4, 0.6, 0.05, -0.05];
const TAU1: [f64; 9] = [1.0, -2.0, 0.5, 3.0, -0.25, 0.4, -0.1, 0.2, -0.3];
const Q2: [f64; 9] = [-0.8, 0.4, -1.1, 0.3, 1.5, -0.7, -2.0, 0.015, -0.005];

fn asset(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(relative)
}

/// Runs `simtwin dynamics <args>` with `stdin` as its standard input.
fn dynamics(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .arg("dynamics")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("simtwin starts");
    let mut pipe = child.stdin.take().unwrap();
    let input = stdin.to_string();
    // Written from a thread, so that a full stdout pipe cannot deadlock the two processes.
    let writer = std::thread::spawn(move || pipe.write_all(input.as_bytes()));
    let out = child.wait_with_output().expect("simtwin runs");
    writer.join().unwrap().expect("stdin written");
    out
}

fn stdout_of(out: &Output) -> String {
    String::from_utf8(out.stdout.clone()).unwrap()
}

fn stderr_of(out: &Output) -> String {
    String::from_utf8(out.stderr.clone()).unwrap()
}

/// The JSON objects of a successful run, one per output line.
fn results(out: &Output) -> Vec<Value> {
    assert!(out.status.success(), "simtwin failed: {}", stderr_of(out));
    json_lines(out)
}

/// The JSON objects on stdout, one per line, whatever the exit status.
fn json_lines(out: &Output) -> Vec<Value> {
    stdout_of(out).lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}"))).collect()
}

fn line(q: &[f64], qd: Option<&[f64]>, tau: Option<&[f64]>) -> String {
    let mut o = serde_json::Map::new();
    o.insert("q".into(), serde_json::json!(q));
    if let Some(qd) = qd {
        o.insert("qd".into(), serde_json::json!(qd));
    }
    if let Some(tau) = tau {
        o.insert("tau".into(), serde_json::json!(tau));
    }
    Value::Object(o).to_string()
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("not a number: {x}")))
        .collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(numbers).collect()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Every `<link name="...">` of a URDF, read with a plain string scan.
fn urdf_links(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let key = "<link name=\"";
    text.match_indices(key)
        .map(|(at, _)| {
            let rest = &text[at + key.len()..];
            rest[..rest.find('"').unwrap()].to_string()
        })
        .collect()
}

/// The position and unit quaternion (w, x, y, z) of a link in the JSON.
fn link_pose(result: &Value, link: &str) -> ([f64; 3], [f64; 4]) {
    let pose = &result["link_poses"][link];
    assert!(pose.is_object(), "no pose for {link}");
    let p = numbers(&pose["p"]);
    let q = numbers(&pose["quat_wxyz"]);
    (p.try_into().unwrap(), q.try_into().unwrap())
}

/// `v` rotated by the unit quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (w, u) = (q[0], [q[1], q[2], q[3]]);
    let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let t = cross(u, v).map(|x| 2.0 * x);
    let ut = cross(u, t);
    [0, 1, 2].map(|i| v[i] + w * t[i] + ut[i])
}

#[test]
fn joints_lists_the_baxter_joints_in_order() {
    let out = dynamics(&["--joints"], "");
    assert!(out.status.success(), "{}", stderr_of(&out));
    assert_eq!(stdout_of(&out).lines().collect::<Vec<_>>(), BAXTER_JOINTS);
}

#[test]
fn two_lines_give_two_results() {
    let input = format!("{}\n{}\n", line(&Q1, Some(&QD1), Some(&TAU1)), line(&Q2, None, None));
    let res = results(&dynamics(&[], &input));
    assert_eq!(res.len(), 2);
    let links = urdf_links(&asset("baxter/baxter.urdf"));
    assert_eq!(links.len(), 14);
    for r in &res {
        let names: Vec<&str> = r["joints"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
        assert_eq!(names, BAXTER_JOINTS);
        let m = matrix(&r["mass_matrix"]);
        assert_eq!(m.len(), 9);
        let scale = m.iter().flatten().fold(0.0f64, |a, x| a.max(x.abs()));
        for i in 0..9 {
            assert_eq!(m[i].len(), 9, "row {i}");
            assert!(m[i][i] > 0.0, "M[{i}][{i}] = {}", m[i][i]);
            for j in 0..9 {
                assert!((m[i][j] - m[j][i]).abs() <= 1e-12 * scale, "M[{i}][{j}] = {} but M[{j}][{i}] = {}", m[i][j], m[j][i]);
            }
        }
        for key in ["bias", "gravity", "qdd"] {
            let v = numbers(&r[key]);
            assert_eq!(v.len(), 9, "{key}");
            assert!(v.iter().all(|x| x.is_finite()), "{key}: {v:?}");
        }
        // Every URDF link, merged fixed links included, and nothing else.
        let poses = r["link_poses"].as_object().unwrap();
        let mut got: Vec<&String> = poses.keys().collect();
        let mut want: Vec<&String> = links.iter().collect();
        got.sort();
        want.sort();
        assert_eq!(got, want);
        for link in &links {
            let (p, q) = link_pose(r, link);
            assert!(p.iter().all(|x| x.is_finite()), "{link}: {p:?}");
            assert!((norm(&q) - 1.0).abs() < 1e-12, "{link}: |q| = {}", norm(&q));
        }
        let (p, q) = link_pose(r, "base");
        assert_eq!(p, [0.0, 0.0, 0.0]);
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
        // The merged fixed links sit where the URDF puts them in the wrist frame (zero rpy).
        let (pw, qw) = link_pose(r, "right_wrist");
        for (link, z) in [("right_hand", 0.11355), ("right_gripper", 0.27125)] {
            let (p, q) = link_pose(r, link);
            let d = rotate(qw, [0.0, 0.0, z]);
            for i in 0..3 {
                assert!((p[i] - (pw[i] + d[i])).abs() < 1e-12, "{link}: {p:?} vs wrist {pw:?} + {d:?}");
                assert!((q[i] - qw[i]).abs() < 1e-12, "{link}: {q:?} vs {qw:?}");
            }
        }
    }
    // The two states are different poses: the results must differ.
    assert_ne!(res[0]["mass_matrix"], res[1]["mass_matrix"]);
    assert_ne!(res[0]["link_poses"], res[1]["link_poses"]);
}

/// Lines 1 and 3 are good, line 2 is `bad`: stderr names line 2 and every one of `problem`, and
/// stdout holds exactly the results of lines 1 and 3.
fn check_bad_middle_line(bad: &str, problem: &[&str]) {
    let good1 = line(&Q1, Some(&QD1), None);
    let good3 = line(&Q2, None, Some(&TAU1));
    let out = dynamics(&[], &format!("{good1}\n{bad}\n{good3}\n"));
    let err = stderr_of(&out);
    assert!(err.contains("line 2"), "stderr: {err}");
    for p in problem {
        assert!(err.contains(p), "stderr lacks {p:?}: {err}");
    }
    assert!(!err.contains("line 1:") && !err.contains("line 3"), "stderr: {err}");
    // The exit status is left open: skipping a line may or may not fail the run.
    let res = json_lines(&out);
    let clean = results(&dynamics(&[], &format!("{good1}\n{good3}\n")));
    assert_eq!(res.len(), 2, "stdout: {}", stdout_of(&out));
    assert_eq!(res, clean);
}

#[test]
fn wrong_length_line_is_reported_and_skipped() {
    check_bad_middle_line(&line(&Q1[..8], None, None), &["\"q\" has 8 values", "9 movable joints"]);
}

#[test]
fn wrong_length_tau_is_reported_and_skipped() {
    let tau = [0.0; 10];
    check_bad_middle_line(&line(&Q1, None, Some(&tau)), &["\"tau\" has 10 values", "9 movable joints"]);
}

#[test]
fn non_json_line_is_reported_and_skipped() {
    check_bad_middle_line("q = [0, 0, 0]", &["cannot read it as"]);
}

#[test]
fn unknown_field_is_reported_and_skipped() {
    let mut bad: Value = serde_json::from_str(&line(&Q1, None, None)).unwrap();
    bad["qdd"] = serde_json::json!(QD1);
    check_bad_middle_line(&bad.to_string(), &["unknown field `qdd`"]);
}

#[test]
fn qdd_solves_the_equations_of_motion() {
    let input = format!("{}\n{}\n", line(&Q1, Some(&QD1), Some(&TAU1)), line(&Q2, Some(&QD1), None));
    for (k, r) in results(&dynamics(&[], &input)).iter().enumerate() {
        let m = matrix(&r["mass_matrix"]);
        let bias = numbers(&r["bias"]);
        let qdd = numbers(&r["qdd"]);
        let tau = if k == 0 { TAU1.to_vec() } else { vec![0.0; 9] };
        let rhs: Vec<f64> = (0..9).map(|i| tau[i] - bias[i]).collect();
        let residual: Vec<f64> = (0..9).map(|i| (0..9).map(|j| m[i][j] * qdd[j]).sum::<f64>() - rhs[i]).collect();
        assert!(norm(&rhs) > 1e-3, "trivial right-hand side {rhs:?}");
        assert!(
            norm(&residual) <= 1e-8 * norm(&rhs),
            "state {k}: |M qdd - (tau - bias)| = {} for |tau - bias| = {}",
            norm(&residual),
            norm(&rhs)
        );
    }
}

#[test]
fn bias_equals_gravity_at_rest() {
    let zeros = [0.0; 9];
    let input = format!("{}\n{}\n{}\n", line(&Q1, None, None), line(&Q2, Some(&zeros), Some(&TAU1)), line(&Q1, Some(&QD1), None));
    let res = results(&dynamics(&[], &input));
    assert_eq!(res.len(), 3);
    for r in &res[..2] {
        let bias = numbers(&r["bias"]);
        let gravity = numbers(&r["gravity"]);
        // The shoulder carries the arm: its gravity torque is far from zero.
        assert!(gravity[1].abs() > 1.0, "gravity {gravity:?}");
        for i in 0..9 {
            assert!(
                (bias[i] - gravity[i]).abs() <= 1e-9 * (1.0 + gravity[i].abs()),
                "dof {i}: bias {} vs gravity {}",
                bias[i],
                gravity[i]
            );
        }
    }
    // Moving, the velocity terms show: same q as the first line, different bias, same gravity.
    let (b0, b2) = (numbers(&res[0]["bias"]), numbers(&res[2]["bias"]));
    let diff: Vec<f64> = (0..9).map(|i| b2[i] - b0[i]).collect();
    assert!(norm(&diff) > 1e-3, "bias ignores qd: {b0:?} vs {b2:?}");
    assert_eq!(res[0]["gravity"], res[2]["gravity"]);
}

#[test]
fn missing_urdf_fails_naming_the_path() {
    let path = std::env::temp_dir().join("simtwin-cli-test-no-such-dir/robot.urdf");
    assert!(!path.exists());
    let out = dynamics(&["--urdf", path.to_str().unwrap()], "");
    assert!(!out.status.success(), "exit status {:?}", out.status);
    let err = stderr_of(&out);
    assert!(err.contains(path.to_str().unwrap()), "stderr: {err}");
    assert!(err.contains("cannot read"), "stderr: {err}");
    assert!(stdout_of(&out).is_empty());
}

#[test]
fn cabinet_drawer_dynamics() {
    let urdf = asset("cabinet/cabinet.urdf");
    let urdf = urdf.to_str().unwrap();
    let out = dynamics(&["--urdf", urdf, "--joints"], "");
    assert!(out.status.success(), "{}", stderr_of(&out));
    assert_eq!(stdout_of(&out), "drawer_top_joint\n");

    let input = format!("{}\n{}\n", line(&[0.1], Some(&[0.3]), None), line(&[0.25], None, Some(&[4.2])));
    let res = results(&dynamics(&["--urdf", urdf], &input));
    assert_eq!(res.len(), 2);
    for (r, x) in res.iter().zip([0.1, 0.25]) {
        assert_eq!(r["joints"], serde_json::json!(["drawer_top_joint"]));
        let m = matrix(&r["mass_matrix"]);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].len(), 1);
        // The drawer (2.0 kg) and its handle (0.1 kg) slide together.
        assert!((m[0][0] - 2.1).abs() < 1e-12, "M = {m:?}");
        // The drawer slides along x: gravity does no work on it.
        let gravity = numbers(&r["gravity"]);
        assert_eq!(gravity.len(), 1);
        assert!(gravity[0].abs() < 1e-12, "gravity {gravity:?}");
        let (p, q) = link_pose(r, "drawer_handle_top");
        let want = [0.0515 + x + 0.3005, 0.0, 0.3172 + 0.01055];
        for i in 0..3 {
            assert!((p[i] - want[i]).abs() < 1e-12, "handle at {p:?}, want {want:?}");
        }
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
    }
    // 4.2 N on 2.1 kg.
    let qdd = numbers(&res[1]["qdd"]);
    assert!((qdd[0] - 2.0).abs() < 1e-12, "qdd {qdd:?}");
}

#[test]
fn a_model_beyond_the_solver_capacity_is_an_error_not_a_crash() {
    // 13 revolute joints in a chain: the loader accepts it, the solver holds 12 DOFs.
    let mut urdf = String::from("<robot name=\"long\"><link name=\"l0\"/>");
    for i in 1..=13 {
        urdf += &format!(
            "<link name=\"l{i}\"><inertial><mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>\
             <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>",
            i - 1
        );
    }
    urdf += "</robot>";
    let path = std::env::temp_dir().join(format!("simtwin-long-{}.urdf", std::process::id()));
    std::fs::write(&path, urdf).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .args(["dynamics", "--joints", "--urdf"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("13 degrees of freedom") && err.contains("MAX_DOFS"), "{err}");
}
