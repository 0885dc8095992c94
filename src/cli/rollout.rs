//! `simtwin rollout`: step N environments under given actions and write what happened, per step and
//! environment, as CSV: the user's way to look at a simulation and the interface for comparing backends.

use crate::backend::random::{Draws, Stream};
use crate::backend::{create, EngineSpec};
use crate::cli::common::grasped_state;
use crate::cli::config::Config;
use crate::physics::tree::MAX_DOFS;
use crate::physics::State;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::mem::offset_of;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub device: crate::cli::common::DeviceArgs,
    #[arg(long, default_value_t = 4)]
    pub envs: usize,
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// `random` (uniform in [-1, 1]), `zero`, or a CSV file with a header `step,a0,..,a7` or
    /// `step,env,a0,..,a7`: seven arm joint-velocity actions (target += dt * a * 0.5 rad/s) and the
    /// gripper (-1 closed, +1 open), as in the paper's released code.
    #[arg(long, default_value = "random")]
    pub actions: String,
    /// `demo`: the task's scripted demonstration under full randomisation (replaces --actions and --start).
    #[arg(long)]
    pub policy: Option<String>,
    /// Start from the paper's reset pose or with the gripper closed on the handle.
    #[arg(long, value_enum, default_value = "reset")]
    pub start: Start,
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, required_unless_present = "bag")]
    pub out: Option<PathBuf>,
    /// Record the scripted demonstration on one robot as a ROS 1 bag with Baxter's topics at 100 Hz
    /// (joint states, position commands, endpoint state, gripper commands, the drawer on
    /// /cabinet/joint_states) instead of the CSV (replaces --envs, --steps, --actions and --policy).
    /// Always on the CPU reference solver, the one `diagnose` replays on: `--backend gpu` is refused.
    #[arg(long)]
    pub bag: Option<PathBuf>,
    /// With --bag: a TOML of effects the recorded robot has and the model does not, sensor noise and a
    /// seed (format: `simtwin diagnose --help`).
    #[arg(long, requires = "bag")]
    pub reality: Option<PathBuf>,
    /// With --bag: seconds recorded.
    #[arg(long, default_value_t = 10.0, requires = "bag")]
    pub duration: f64,
    /// With --bag: chunk compression.
    #[arg(long, value_enum, default_value = "lz4", requires = "bag")]
    pub compression: BagCompression,
    #[command(flatten)]
    pub view: crate::view::ViewArgs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BagCompression {
    None,
    Bz2,
    Lz4,
}

/// `--bag`: the demonstration on a robot with a hidden reality, as the robot would record it.
fn record_bag(args: &Args, bag: &Path) -> anyhow::Result<()> {
    use crate::backend::{AdapterKind, BackendKind};
    use crate::io::bag::Compression;
    anyhow::ensure!(!args.view.wanted(), "--rerun and --rerun-connect view a batch rollout; with --bag leave them out");
    // One robot on the reference solver: a GPU would not be used, and saying nothing would let a user
    // believe the shaders made the recording.
    anyhow::ensure!(
        args.device.backend != BackendKind::Gpu && args.device.adapter == AdapterKind::Hardware,
        "--bag records one robot on the CPU reference solver (the one `diagnose` replays on); --backend gpu and \
         --adapter software do not apply: leave them out"
    );
    let cfg = Config::load(args.config.as_deref())?;
    let reality = match &args.reality {
        Some(p) => crate::sysid::Reality::from_file(p)?,
        None => crate::sysid::Reality::default(),
    };
    anyhow::ensure!(
        args.duration > 0.0 && args.duration.is_finite(),
        "--duration {} must be a positive number of seconds",
        args.duration
    );
    let rc = crate::sysid::record::RecordConfig { duration: args.duration, ..Default::default() };
    let bar = ProgressBar::new((rc.duration * rc.rate) as u64 + 1);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} samples {elapsed}").unwrap());
    let rec = crate::sysid::record::record_demo(&cfg.model, &cfg.task, &reality, &rc, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let compression = match args.compression {
        BagCompression::None => Compression::None,
        BagCompression::Bz2 => Compression::Bz2,
        BagCompression::Lz4 => Compression::Lz4,
    };
    rec.write_bag(bag, compression, &cfg.model.scene.drawer_joint)?;
    let opening = rec.drawer.values.last().map(|v| v[0]).unwrap_or(0.0);
    eprintln!(
        "wrote {} (CPU reference solver, {:.1} s at {} Hz, {} effects hidden, final opening {opening:.3} m)",
        bag.display(),
        rec.duration(),
        rc.rate,
        reality.effects.len()
    );
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Start {
    Reset,
    Grasp,
}

/// Action dimension: seven arm joints and the gripper.
pub const ACTION_DIM: usize = 8;

enum Actions {
    Random(u64),
    Zero,
    /// Per step: either one action for every environment or one per environment.
    File(Vec<(usize, Option<usize>, [f32; ACTION_DIM])>),
}

fn read_actions(path: &Path) -> anyhow::Result<Vec<(usize, Option<usize>, [f32; ACTION_DIM])>> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("--actions {}: cannot read: {e}", path.display()))?;
    let table = crate::io::table::parse(&bytes).map_err(|e| anyhow::anyhow!("--actions {}: {e}", path.display()))?;
    let cols = &table.header;
    let with_env = cols.get(1).is_some_and(|c| c == "env");
    let first_action = if with_env { 2 } else { 1 };
    let expected: Vec<String> = (0..ACTION_DIM).map(|i| format!("a{i}")).collect();
    anyhow::ensure!(
        cols.first().is_some_and(|c| c == "step") && cols.get(first_action..) == Some(&expected[..]),
        "--actions {}: the header must be `step,a0,..,a7` or `step,env,a0,..,a7`, not `{}`",
        path.display(),
        table.header_line()
    );
    let mut out = Vec::new();
    for row in &table.rows {
        let f = &row.cells;
        let bad = |what: String| anyhow::anyhow!("--actions {} line {}: {what}", path.display(), row.line);
        let step = f[0].parse::<usize>().map_err(|e| bad(format!("step `{}`: {e}", f[0])))?;
        let env = if with_env { Some(f[1].parse::<usize>().map_err(|e| bad(format!("env `{}`: {e}", f[1])))?) } else { None };
        let mut a = [0.0f32; ACTION_DIM];
        for (k, v) in f[first_action..].iter().enumerate() {
            a[k] = v.parse::<f32>().map_err(|e| bad(format!("a{k} `{v}`: {e}")))?;
            anyhow::ensure!(a[k].is_finite(), bad(format!("a{k} is {v}; actions must be finite numbers in [-1, 1]")));
        }
        out.push((step, env, a));
    }
    Ok(out)
}

/// Per step: joint positions, velocities (`[dof][env]`, MAX_DOFS rows) and contact force (3 rows).
struct Trace {
    envs: usize,
    opening: Vec<Vec<f32>>,
    force: Vec<Vec<f32>>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(bag) = &args.bag {
        return record_bag(&args, bag);
    }
    let out_path = args.out.clone().ok_or_else(|| anyhow::anyhow!("--out FILE.csv is required without --bag"))?;
    anyhow::ensure!(args.envs > 0 && args.steps > 0, "--envs and --steps must be at least 1");
    let cfg = Config::load(args.config.as_deref())?;
    let (scene, params) = cfg.model.build()?;
    let scene = Arc::new(scene);
    let envs = args.envs;
    let robot: Vec<usize> = scene.robot_dofs.clone();
    let names: Vec<&str> = robot.iter().map(|&d| scene.tree.dofs[d].name.as_str()).collect();
    let tmp = out_path.with_extension("csv.tmp");
    let header: Vec<String> = ["step".to_string(), "env".to_string()]
        .into_iter()
        .chain(names.iter().map(|n| format!("q.{n}")))
        .chain(names.iter().map(|n| format!("qd.{n}")))
        .chain(["drawer", "fx", "fy", "fz"].iter().map(|s| s.to_string()))
        .collect();

    // Either the task's demonstration or open-loop actions on a bare engine; both yield the words.
    enum Source {
        Demo(Box<crate::task::CabinetEnv>),
        Open(Box<dyn crate::backend::Engine>, Actions, Vec<f32>),
    }
    let mut source = match args.policy.as_deref() {
        Some("demo") => Source::Demo(Box::new(crate::task::CabinetEnv::new(
            &cfg.model,
            &cfg.task,
            args.device.backend,
            args.device.adapter,
            envs,
            args.seed,
        )?)),
        Some(other) => anyhow::bail!("--policy {other}: only `demo` exists until training lands"),
        None => {
            let actions = match args.actions.as_str() {
                "random" => Actions::Random(args.seed),
                "zero" => Actions::Zero,
                file => Actions::File(read_actions(Path::new(file))?),
            };
            let start = match args.start {
                Start::Reset => State::at_rest(&scene.reset_configuration()),
                Start::Grasp => grasped_state(&scene, &params, &cfg.model.physics)?,
            };
            let spec = EngineSpec::new(scene.clone(), &params, &start, envs, &cfg.model.physics);
            let engine = create(args.device.backend, args.device.adapter, spec)?;
            let mut targets = vec![0.0f32; MAX_DOFS * envs];
            for d in 0..MAX_DOFS {
                targets[d * envs..(d + 1) * envs].fill(start.q_target[d]);
            }
            Source::Open(engine, actions, targets)
        }
    };
    let device = match &source {
        Source::Demo(env) => env.describe(),
        Source::Open(engine, _, _) => engine.describe(),
    };
    eprintln!("rollout on {device}");

    let mut view = crate::view::View::open(&args.view, scene.clone(), envs)?;
    // Open-loop actions run every environment on the configuration's parameters.
    let open_params = crate::backend::layout::Soa::new(if view.is_some() { envs } else { 0 }, &params);
    let file = std::fs::File::create(&tmp).map_err(|e| anyhow::anyhow!("--out {}: {e}", tmp.display()))?;
    let mut out = std::io::BufWriter::new(file);
    writeln!(out, "{}", header.join(","))?;
    let dt = cfg.model.physics.control_dt as f32;
    let (q_word, qd_word, w_word) =
        (offset_of!(State<f32>, q) / 4, offset_of!(State<f32>, qd) / 4, offset_of!(State<f32>, contact_wrench) / 4);
    let mut trace = Trace { envs: envs.min(4), opening: vec![Vec::new(); envs.min(4)], force: vec![Vec::new(); envs.min(4)] };
    let bar = ProgressBar::new(args.steps as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} steps {elapsed}").unwrap());
    for step in 0..args.steps {
        match &mut source {
            Source::Demo(env) => {
                let a = env.demo_actions()?;
                env.step(&a)?;
            }
            Source::Open(engine, actions, targets) => {
                for e in 0..envs {
                    let a = match &*actions {
                        Actions::Random(seed) => {
                            let mut d = Draws::new(*seed, e as u32, step as u32, Stream::Action);
                            let mut a = [0.0f32; ACTION_DIM];
                            for v in a.iter_mut() {
                                *v = 2.0 * d.uniform() - 1.0;
                            }
                            a
                        }
                        Actions::Zero => [0.0; ACTION_DIM],
                        Actions::File(rows) => rows
                            .iter()
                            .rev()
                            .find(|(s, env, _)| *s <= step && env.is_none_or(|x| x == e))
                            .map(|r| r.2)
                            .unwrap_or([0.0; ACTION_DIM]),
                    };
                    apply_action(&scene, &a, dt, targets, envs, e);
                }
                engine.set_targets(targets)?;
                engine.step()?;
            }
        }
        if let Some(view) = view.as_mut() {
            view.at(step as u64, (step + 1) as f64 * dt as f64);
            match &mut source {
                Source::Demo(env) => {
                    let (states, params) = env.snapshot()?;
                    view.batch(&states, params)?;
                }
                Source::Open(engine, _, _) => view.batch(&engine.read_state()?, &open_params)?,
            }
        }
        let engine: &mut dyn crate::backend::Engine = match &mut source {
            Source::Demo(env) => env.engine.as_mut(),
            Source::Open(engine, _, _) => engine.as_mut(),
        };
        let q = engine.read_words(q_word, MAX_DOFS)?;
        let qd = engine.read_words(qd_word, MAX_DOFS)?;
        let w = engine.read_words(w_word, 3)?;
        for e in 0..envs {
            let mut row = format!("{step},{e}");
            for &d in &robot {
                row += &format!(",{}", q[d * envs + e]);
            }
            for &d in &robot {
                row += &format!(",{}", qd[d * envs + e]);
            }
            row += &format!(",{}", q[scene.drawer_dof * envs + e]);
            for k in 0..3 {
                row += &format!(",{}", w[k * envs + e]);
            }
            writeln!(out, "{row}")?;
            if e < trace.envs {
                trace.opening[e].push(q[scene.drawer_dof * envs + e]);
                let f = (0..3).map(|k| w[k * envs + e].powi(2)).sum::<f32>().sqrt();
                trace.force[e].push(f);
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    out.flush()?;
    drop(out);
    std::fs::rename(&tmp, &out_path).map_err(|e| anyhow::anyhow!("--out {}: {e}", out_path.display()))?;
    let resets: u32 = match &mut source {
        Source::Demo(env) => env.engine.guard_resets()?.iter().sum(),
        Source::Open(engine, _, _) => engine.guard_resets()?.iter().sum(),
    };
    let pngs = plot_trace(&trace, dt, &out_path)?;
    if let Some(view) = &view {
        view.close(&args.view, &format!("the first {} environments", view.shown()))?;
    }
    eprintln!(
        "wrote {} ({} steps x {} envs) and {}; guard resets: {resets}",
        out_path.display(),
        args.steps,
        envs,
        pngs.join(", ")
    );
    Ok(())
}

/// The drawer opening and the contact force on the gripper over time, for the first environments.
fn plot_trace(trace: &Trace, dt: f32, out: &Path) -> anyhow::Result<Vec<String>> {
    use crate::io::plot::{palette, LinePlot, Series};
    let stem = out.with_extension("");
    let mut written = Vec::new();
    for (name, title, unit, data) in [
        ("opening", "Drawer opening", "opening (m)", &trace.opening),
        ("force", "Contact force on the gripper", "|F| (N)", &trace.force),
    ] {
        let mut plot = LinePlot::new(title, "time (s)", unit);
        for (e, values) in data.iter().enumerate() {
            let points = values.iter().enumerate().map(|(i, v)| ((i + 1) as f64 * dt as f64, *v as f64)).collect();
            plot.series.push(Series { label: format!("env {e}"), points, color: palette(e), markers: false });
        }
        let path = PathBuf::from(format!("{}.{name}.png", stem.display()));
        plot.save_png(&path)?;
        written.push(path.display().to_string());
    }
    Ok(written)
}

/// The released code's action convention: arm targets move by `dt * a * 0.5` rad, clamped to the joint
/// limits; the gripper target is absolute, -1 closed and +1 open.
pub fn apply_action(
    scene: &crate::physics::Scene<f32>,
    a: &[f32; ACTION_DIM],
    dt: f32,
    targets: &mut [f32],
    envs: usize,
    e: usize,
) {
    for (i, &d) in scene.arm_dofs.iter().enumerate() {
        let dof = &scene.tree.dofs[d];
        let t = &mut targets[d * envs + e];
        *t = (*t + dt * 0.5 * a[i].clamp(-1.0, 1.0)).clamp(dof.lower, dof.upper);
    }
    let g = &scene.tree.dofs[scene.gripper_dof];
    targets[scene.gripper_dof * envs + e] = g.lower + 0.5 * (a[7].clamp(-1.0, 1.0) + 1.0) * (g.upper - g.lower);
}
