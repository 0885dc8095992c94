//! `simtwin dynamics`: rigid-body terms of a URDF at given states, one JSON line in, one JSON line out.

use crate::model;
use crate::physics::dynamics::{bias_forces, gravity_torques, mass_matrix, world_inertias, WorldInertia, STRIDE};
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::math::{cholesky_in_place, cholesky_solve, Transform, Vec3};
use crate::physics::tree::{BodyInertia, Mimics, Tree, MAX_BODIES, MAX_DOFS};
use std::io::{BufRead, Write};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// URDF to load (default: the shipped Baxter).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Print the movable joints in the order the JSON arrays use, then exit.
    #[arg(long)]
    pub joints: bool,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    q: Vec<f64>,
    #[serde(default)]
    qd: Option<Vec<f64>>,
    #[serde(default)]
    tau: Option<Vec<f64>>,
}

/// Standard gravity along world -z of the URDF root.
const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

pub fn run(args: Args) -> anyhow::Result<()> {
    let path = args.urdf.unwrap_or_else(|| model::asset_path("baxter/baxter.urdf"));
    let art = model::load_file(&path)?;
    let tree: Tree<f64> = Tree::build(&[&art], Mimics::Independent).map_err(|e| anyhow::anyhow!(e))?;
    let names: Vec<&str> = tree.dofs.iter().map(|d| d.name.as_str()).collect();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    if args.joints {
        for n in &names {
            writeln!(out, "{n}")?;
        }
        return Ok(());
    }
    let inertias: Vec<BodyInertia<f64>> = tree.bodies.iter().map(|b| b.inertia).collect();
    let n = tree.n_dofs();
    let mut failures = 0usize;
    for (lineno, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        match evaluate(&tree, &inertias, &art, &names, &line, n) {
            Ok(json) => writeln!(out, "{json}")?,
            Err(e) => {
                failures += 1;
                eprintln!("stdin line {}: {e}", lineno + 1);
            }
        }
        out.flush()?;
    }
    anyhow::ensure!(failures == 0, "{failures} input line(s) were skipped (see the messages above); the others were answered");
    Ok(())
}

fn evaluate(
    tree: &Tree<f64>,
    inertias: &[BodyInertia<f64>],
    art: &model::Articulation,
    names: &[&str],
    line: &str,
    n: usize,
) -> anyhow::Result<serde_json::Value> {
    let input: Input = serde_json::from_str(line)
        .map_err(|e| anyhow::anyhow!("cannot read it as {{\"q\": [...], \"qd\": [...], \"tau\": [...]}}: {e}"))?;
    let zeros = vec![0.0; n];
    let qd = input.qd.unwrap_or_else(|| zeros.clone());
    let tau = input.tau.unwrap_or_else(|| zeros.clone());
    for (field, v) in [("q", &input.q), ("qd", &qd), ("tau", &tau)] {
        anyhow::ensure!(
            v.len() == n,
            "\"{field}\" has {} values; the model has {n} movable joints ({})",
            v.len(),
            names.join(", ")
        );
        anyhow::ensure!(v.iter().all(|x| x.is_finite()), "\"{field}\" holds a value that is not a finite number");
    }
    let mut kin = Kinematics::default();
    forward_kinematics(tree, &[Transform::identity()], &input.q, &mut kin);
    let mut world = [WorldInertia::default(); MAX_BODIES];
    world_inertias(tree, &kin, inertias, &mut world);
    let g = Vec3::from_array(GRAVITY);
    let mut m = [0.0; MAX_DOFS * MAX_DOFS];
    mass_matrix(tree, &kin, &world, &mut m);
    let mut bias = [0.0; MAX_DOFS];
    bias_forces(tree, &kin, &world, &qd, g, &mut bias);
    let mut grav = [0.0; MAX_DOFS];
    gravity_torques(tree, &kin, &world, g, &mut grav);
    let mass_rows: Vec<Vec<f64>> = (0..n).map(|r| m[r * STRIDE..r * STRIDE + n].to_vec()).collect();
    let mut qdd: Vec<f64> = (0..n).map(|d| tau[d] - bias[d]).collect();
    anyhow::ensure!(cholesky_in_place(&mut m, n, STRIDE), "the mass matrix is not positive definite at this q");
    cholesky_solve(&m, n, STRIDE, &mut qdd);
    let mut poses = serde_json::Map::new();
    for l in &art.links {
        let x = kin.x[l.body].compose(&Transform::from_pose(&l.pose));
        poses.insert(l.name.clone(), serde_json::json!({ "p": x.pos.to_array(), "quat_wxyz": x.quat_wxyz() }));
    }
    Ok(serde_json::json!({
        "joints": names,
        "mass_matrix": mass_rows,
        "bias": &bias[..n],
        "gravity": &grav[..n],
        "qdd": qdd,
        "link_poses": poses,
    }))
}
