//! The 3D view (`--features rerun`): `rollout --policy demo --rerun FILE.rrd` writes a recording that
//! Rerun's own decoder reads back with every body, the contacts and the drawer of each environment
//! shown, one frame per control step, and the same drawer opening as the rollout's CSV: the arm grasps
//! the handle (contact forces while the drawer moves) and the drawer opens past the success threshold.
#![cfg(feature = "rerun")]

#[path = "common/ci.rs"]
mod ci;

use re_log_encoding::DecoderApp;
use rerun::external::re_chunk_store::external::re_chunk::Chunk;
use rerun::external::re_log_types::LogMsg;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

const STEPS: usize = 480;
const ENVS: usize = 2;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("simtwin-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `rollout --policy demo` of `envs` environments for `steps` steps (seed 3), the first `shown` in the
/// view: the recording and the CSV.
fn demo_rollout(name: &str, envs: usize, steps: usize, shown: usize) -> (PathBuf, PathBuf) {
    let (rrd, csv) = (tmp(&format!("{name}.rrd")), tmp(&format!("{name}.csv")));
    let out = Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .args(["rollout", "--policy", "demo", "--seed", "3"])
        .args(["--envs", &envs.to_string(), "--steps", &steps.to_string(), "--rerun-envs", &shown.to_string()])
        .arg("--out")
        .arg(&csv)
        .arg("--rerun")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    (rrd, csv)
}

/// Per entity: the `step` values its temporal rows were logged at, and its chunks.
struct Recording {
    steps: BTreeMap<String, BTreeSet<i64>>,
    chunks: Vec<Chunk>,
}

fn read(path: &PathBuf) -> Recording {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut rec = Recording { steps: BTreeMap::new(), chunks: Vec::new() };
    for msg in DecoderApp::decode_eager(file).expect("an .rrd stream") {
        let LogMsg::ArrowMsg(_, arrow) = msg.expect("a message Rerun can decode") else { continue };
        let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
        let entry = rec.steps.entry(chunk.entity_path().to_string()).or_default();
        if let Some(col) = chunk.timelines().get(&"step".into()) {
            entry.extend(col.times_raw().iter().copied());
        }
        rec.chunks.push(chunk);
    }
    rec
}

impl Recording {
    /// Line `line` of one plot, in step order.
    fn scalars(&self, entity: &str, line: usize) -> Vec<(i64, f64)> {
        let component = rerun::Scalars::descriptor_scalars().component;
        let mut out = Vec::new();
        for c in self.chunks.iter().filter(|c| c.entity_path().to_string() == entity) {
            // The line names are static: no step, no values.
            let Some(steps) = c.timelines().get(&"step".into()) else { continue };
            let steps = steps.times_raw().to_vec();
            for (s, v) in steps.iter().zip(c.iter_slices::<f64>(component)) {
                out.push((*s, v[line]));
            }
        }
        out.sort_by_key(|p| p.0);
        out
    }

    /// How many force arrows each step of an entity shows.
    fn arrows(&self, entity: &str) -> Vec<(i64, usize)> {
        let component = rerun::Arrows3D::descriptor_vectors().component;
        let mut out = Vec::new();
        for c in self.chunks.iter().filter(|c| c.entity_path().to_string() == entity) {
            let steps = c.timelines().get(&"step".into()).expect("temporal arrows").times_raw().to_vec();
            for (s, v) in steps.iter().zip(c.iter_slices::<[f32; 3]>(component)) {
                out.push((*s, v.len()));
            }
        }
        out.sort_by_key(|p| p.0);
        out
    }
}

#[test]
fn a_demonstration_rollout_writes_a_view_with_every_body_and_one_frame_per_step() {
    let (rrd, csv) = demo_rollout("demo", ENVS, STEPS, ENVS);
    let rec = read(&rrd);

    // Each environment: the arm's and the cabinet's links, the gripper's fingers and the handle among
    // them, each posed at every step; its shapes below them.
    for e in 0..ENVS {
        for link in ["robot/right_upper_shoulder", "robot/right_wrist", "robot/right_gripper_l_finger", "cabinet/drawer_top"] {
            let path = format!("/world/env_{e}/{link}");
            let steps = rec.steps.get(&path).unwrap_or_else(|| panic!("{path} missing; entities: {:?}", rec.steps.keys()));
            assert_eq!(steps.len(), STEPS, "{path}: one pose per control step");
            assert_eq!((*steps.first().unwrap(), *steps.last().unwrap()), (0, STEPS as i64 - 1));
        }
        let shapes = rec.steps.keys().filter(|p| p.starts_with(&format!("/world/env_{e}/robot/")) && p.matches('/').count() == 5);
        assert!(shapes.count() >= 5, "env {e}: the arm's collision shapes");
        assert!(rec.steps.keys().any(|p| p.starts_with(&format!("/world/env_{e}/cabinet/drawer_top/"))), "the drawer's shapes");
    }

    // The drawer: the same opening as the CSV at every step, past the success threshold at the end.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let drawer = header.iter().position(|c| *c == "drawer").unwrap();
    let from_csv: Vec<f64> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[1] == "0")
        .map(|f| f[drawer].parse::<f32>().unwrap() as f64)
        .collect();
    let opening = rec.scalars("/plots/opening", 0);
    assert_eq!(opening.len(), STEPS);
    let other = rec.scalars("/plots/opening", ENVS - 1);
    assert!(other.last().unwrap().1 > 0.3, "the last environment shown opens its drawer too");
    for ((step, v), c) in opening.iter().zip(&from_csv) {
        assert!((v - c).abs() < 1e-6, "step {step}: view {v} against CSV {c}");
    }
    let last = opening.last().unwrap().1;
    assert!(last > 0.3, "the demonstration opens the drawer past 0.3 m: {last:.3} m");

    // The grasp: contact arrows while the drawer moves out (the fingers hold the handle through the pull).
    let arrows = rec.arrows("/world/env_0/contacts");
    assert_eq!(arrows.len(), STEPS);
    let start = opening.iter().find(|(_, v)| *v > 0.02).expect("the drawer starts to move").0;
    let end = opening.iter().find(|(_, v)| *v > 0.25).expect("the drawer passes 0.25 m").0;
    let held = arrows.iter().filter(|(s, n)| (start..end).contains(s) && *n > 0).count();
    assert!(held as f64 >= 0.9 * (end - start) as f64, "contacts on {held} of {} pull steps", end - start);
    assert!(arrows.iter().take(20).all(|(_, n)| *n == 0), "no contact at the start, before the reach");
}

#[test]
fn a_view_that_cannot_be_written_is_named_and_the_rollout_writes_nothing() {
    let csv = tmp("none.csv");
    let out = Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .args(["rollout", "--envs", "1", "--steps", "3", "--out"])
        .arg(&csv)
        .args(["--rerun", "/nonexistent-folder/view.rrd"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--rerun /nonexistent-folder/view.rrd"), "{err}");
    assert!(!csv.exists());
}

/// Rerun's own loader (`rerun rrd verify`, from the `rerun-sdk` wheel of the same version as the crate)
/// reads the recording and interprets every component: the file opens in the viewer.
#[test]
fn rerun_s_own_loader_verifies_the_recording() {
    let rerun = std::env::var("SIMTWIN_RERUN").unwrap_or_else(|_| "rerun".into());
    if Command::new(&rerun).arg("--version").output().is_err() {
        return ci::missing("rerun_s_own_loader_verifies_the_recording", "the `rerun` command", "pip install rerun-sdk==0.36.3");
    }
    let (rrd, _) = demo_rollout("verify", 3, 40, 3);
    let verify = Command::new(&rerun).args(["rrd", "verify"]).arg(&rrd).output().unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
}
