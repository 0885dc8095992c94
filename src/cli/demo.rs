//! `simtwin demo` (and `simtwin` with no arguments, until training lands): a bounded simulation of many
//! environments in which a scripted arm grasps the handle and pulls the drawer open, with the drawer's
//! damping and friction varied per environment. Prints a summary and writes it to a run folder.

use crate::backend::layout::Soa;
use crate::backend::{create, AdapterKind, BackendKind, EngineSpec};
use crate::cli::common::{grasped_state, Rng};
use crate::config::Config;
use crate::physics::kinematics::{forward_kinematics, solve_ik, IkTarget, Kinematics};
use crate::physics::math::Vec3;
use crate::physics::step::base_transform;
use crate::physics::tree::MAX_DOFS;
use crate::physics::State;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendKind,
    /// With the GPU backend: `software` runs the shaders on a software adapter (lavapipe) on purpose.
    #[arg(long, value_enum, default_value = "hardware")]
    pub adapter: AdapterKind,
    #[arg(long, default_value_t = 64)]
    pub envs: usize,
    /// Seconds of simulated time.
    #[arg(long, default_value_t = 4.0)]
    pub seconds: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder (default: runs/demo-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl Default for Args {
    fn default() -> Args {
        Args {
            backend: BackendKind::Auto,
            adapter: AdapterKind::Hardware,
            envs: 64,
            seconds: 4.0,
            seed: 0,
            config: None,
            out: None,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.envs > 0 && args.seconds > 0.0, "--envs and --seconds must be positive");
    let cfg = Config::load(args.config.as_deref())?;
    let (scene, nominal) = cfg.build()?;
    let scene = Arc::new(scene);
    let start = grasped_state(&scene, &nominal, &cfg.physics);
    let envs = args.envs;
    let spec = EngineSpec {
        scene: scene.clone(),
        params: &nominal,
        reset_state: &start,
        envs,
        physics_dt: cfg.physics.physics_dt() as f32,
        substeps: cfg.physics.substeps,
    };
    let mut engine = create(args.backend, args.adapter, spec)?;
    let device = engine.describe();
    let mut rng = Rng::new(args.seed);
    let d = scene.drawer_dof;
    let mut params = Soa::new(envs, &nominal);
    for e in 0..envs {
        let mut p = nominal;
        p.damping[d] *= rng.uniform(0.5, 1.5);
        p.friction[d] *= rng.uniform(0.5, 1.5);
        params.set(e, &p);
    }
    engine.set_params(&params)?;

    let roots = [base_transform(&nominal.robot_base), base_transform(&nominal.cabinet_base)];
    let mut kin = Kinematics::default();
    forward_kinematics(&scene.tree, &roots, &start.q, &mut kin);
    let eb = scene.endpoint_body;
    let (grip_point, grip_rot) = (kin.x[eb].point(scene.endpoint_local), kin.x[eb].rot);
    let mut q_target = start.q_target.to_vec();
    let mut targets = vec![0.0f32; MAX_DOFS * envs];

    let steps = (args.seconds / cfg.physics.control_dt).ceil() as usize;
    let bar = ProgressBar::new(steps as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} control steps {msg}").unwrap());
    let t0 = Instant::now();
    let mut physics_time = 0.0;
    for i in 0..steps {
        // The script: pull the end effector back along the drawer axis at 0.1 m/s, orientation held.
        // Every environment follows the same script (their drawers differ), so one IK solve serves all.
        let t = (i + 1) as f32 * cfg.physics.control_dt as f32;
        let goal = grip_point + Vec3::new((0.1 * t).min(0.34), 0.0, 0.0);
        let target = IkTarget { body: eb, local: scene.endpoint_local, position: goal, rotation: Some(grip_rot) };
        solve_ik(&scene.tree, &roots, &mut q_target, &scene.arm_dofs, &target, 0.05, 10);
        for dof in 0..MAX_DOFS {
            targets[dof * envs..(dof + 1) * envs].fill(q_target[dof]);
        }
        engine.set_targets(&targets)?;
        let ts = Instant::now();
        engine.step()?;
        engine.finish()?;
        physics_time += ts.elapsed().as_secs_f64();
        bar.inc(1);
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let q_words = engine.read_words(std::mem::offset_of!(State<f32>, q) / 4, MAX_DOFS)?;
    let openings: Vec<f32> = (0..envs).map(|e| q_words[d * envs + e]).collect();
    let failed = engine.guard_resets()?.iter().filter(|r| **r > 0).count();
    let mean = openings.iter().sum::<f32>() / envs as f32;
    let min = openings.iter().cloned().fold(f32::MAX, f32::min);
    let success = openings.iter().filter(|&&o| o >= 0.3).count() as f64 / envs as f64;
    let env_steps_per_s = (envs * steps) as f64 / physics_time;

    let out = args.out.unwrap_or_else(|| {
        let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        PathBuf::from("runs").join(format!("demo-{stamp}"))
    });
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("{}: cannot create the run folder: {e}", out.display()))?;
    let summary = serde_json::json!({
        "job": "demo (scripted grasp and pull; training comes with the SAC issue)",
        "device": device,
        "envs": envs,
        "control_steps": steps,
        "wall_time_s": wall,
        "physics_env_steps_per_s": env_steps_per_s,
        "success_rate": success,
        "mean_opening_m": mean,
        "min_opening_m": min,
        "failed_envs": failed,
    });
    crate::io::write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let mut csv = String::from("env,drawer_damping,drawer_friction,opening\n");
    for (e, o) in openings.iter().enumerate() {
        let p = params.get(e);
        csv.push_str(&format!("{e},{},{},{o}\n", p.damping[d], p.friction[d]));
    }
    crate::io::write_atomic(&out.join("openings.csv"), csv.as_bytes())?;

    println!("SimTwin demo: scripted grasp and pull (the trained policy replaces the script once SAC lands)");
    println!("| device | envs | wall time | env-steps/s (physics) | success (>= 0.3 m) | mean opening | min opening |");
    println!("|---|---|---|---|---|---|---|");
    println!("| {device} | {envs} | {wall:.2} s | {env_steps_per_s:.0} | {:.1}% | {mean:.3} m | {min:.3} m |", 100.0 * success);
    println!("run folder: {}", out.display());
    anyhow::ensure!(failed == 0, "{failed} environments failed and were reset by the guard");
    Ok(())
}
