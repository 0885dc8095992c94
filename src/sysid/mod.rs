//! Finding what the model is missing: the library of candidate effects ([`effect`], one file per effect
//! in [`effects`]), the hidden-reality format ([`reality`]), measured-like data from the scripted
//! demonstration ([`record`]), replay of measured commands on the batched simulator ([`replay`]),
//! where a recording's samples stand ([`segments`]: rest, motion, contact), fitting and model
//! selection ([`fit`]), what may honestly be said of what remains ([`verdict`]) and the report
//! ([`report`]).

pub mod conventions;
pub mod effect;
pub mod effects;
pub mod excite;
pub mod fit;
pub mod reality;
pub mod record;
pub mod replay;
pub mod report;
pub mod segments;
pub mod verdict;
pub mod view;

pub use effect::{library, Effect, ParamSpec, Sample, Scope};
pub use reality::{EffectInstance, Reality, SensorNoise};

use crate::io::recording::{Channels, Recording};
use crate::physics::ModelConfig;
use std::path::Path;
use std::sync::Arc;

/// The channels a recording is read by: the model's arm, gripper and drawer joints, by name.
pub fn channels(cfg: &ModelConfig) -> Channels {
    Channels {
        arm_joints: cfg.scene.arm_joints.clone(),
        gripper_joint: cfg.scene.gripper_joint.clone(),
        drawer_joint: cfg.scene.drawer_joint.clone(),
    }
}

/// The whole workflow on one recording: read it, replay it on the model, search for effects, write the
/// report into `out`. `progress` hears what is being done.
pub fn diagnose(
    measured: &Path,
    cfg: &ModelConfig,
    fit: fit::FitConfig,
    out: &Path,
    progress: &dyn Fn(&str),
) -> anyhow::Result<report::Written> {
    diagnose_viewed(measured, cfg, fit, out, progress, None)
}

/// [`diagnose`], and the replays beside the measured arm drawn in `view` ([`view::draw`]).
pub fn diagnose_viewed(
    measured: &Path,
    cfg: &ModelConfig,
    fit: fit::FitConfig,
    out: &Path,
    progress: &dyn Fn(&str),
    view: Option<&mut crate::view::View>,
) -> anyhow::Result<report::Written> {
    let started = std::time::Instant::now();
    let (scene, nominal) = cfg.build()?;
    let rec = Recording::read(measured, &channels(cfg))?;
    for w in &rec.warnings {
        eprintln!("warning: {w}");
    }
    let mut replay = replay::Replay::new(Arc::new(scene), cfg.physics.physics_dt(), &rec)?;
    if let Some(keep) = &fit.channels {
        replay.select(keep);
    }
    anyhow::ensure!(
        replay.uses(replay::POSITION) || replay.uses(replay::VELOCITY),
        "{}: no joint positions or velocities to score (channels: {}); diagnose needs the arm's joints",
        measured.display(),
        replay.groups.iter().map(|u| format!("{} {}", replay::GROUPS[u.group], u.status.name())).collect::<Vec<_>>().join(", ")
    );
    // A sensor bias already in the model is a sensor effect of the starting model.
    let mut start = Vec::new();
    if cfg.corrections.wrench_bias != [0.0; 3] {
        start.push(EffectInstance {
            name: "force_sensor_bias".into(),
            joint: None,
            values: cfg.corrections.wrench_bias.to_vec(),
        });
    }
    let mut fit = fit;
    let mut choices: Vec<conventions::Choice> =
        conventions::choose_wrench(&mut replay, nominal, &mut fit, &start, progress)?.into_iter().collect();
    let phases = segments::label(&rec, &replay);
    let mut shaping = conventions::choose_shaping(&mut replay, nominal, &fit, &start, &phases, progress)?;
    let search = fit::Searcher::new(&replay, nominal, fit.clone(), progress).run(&start)?;
    let mut search = conventions::confirm_extras(&mut replay, nominal, &fit, &start, search, &mut shaping, progress)?;
    choices.extend(shaping);
    // A sensor group that no hypothesis explains stops driving the ranking: the search runs again
    // without it, and the report says why.
    if let Some((index, why)) = conventions::unexplained(&replay, &search, &phases, &fit) {
        progress(&why);
        replay.leave_out(index, replay::Status::Unexplained, why);
        search = fit::Searcher::new(&replay, nominal, fit.clone(), progress).run(&start)?;
    }
    let written = report::write(out, &rec, &replay, &search, &choices, cfg, started.elapsed().as_secs_f64())?;
    if let Some(view) = view {
        progress("drawing the 3D view");
        view::draw(view, &replay, &search, &nominal)?;
    }
    Ok(written)
}
