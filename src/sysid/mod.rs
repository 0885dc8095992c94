//! Finding what the model is missing: the library of candidate effects ([`effect`], one file per effect
//! in [`effects`]), the hidden-reality format ([`reality`]), measured-like data from the scripted
//! demonstration ([`record`]), replay of measured commands on the batched simulator ([`replay`]),
//! where a recording's samples stand ([`segments`]: rest, motion, contact), fitting and model
//! selection ([`fit`]), what may honestly be said of what remains ([`verdict`]) and the report
//! ([`report`]).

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

use crate::config::Config;
use crate::io::recording::{Channels, Recording};
use std::path::Path;
use std::sync::Arc;

/// The channels a recording is read by: the model's arm, gripper and drawer joints, by name.
pub fn channels(cfg: &Config) -> Channels {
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
    cfg: &Config,
    fit: fit::FitConfig,
    out: &Path,
    progress: &dyn Fn(&str),
) -> anyhow::Result<report::Written> {
    diagnose_viewed(measured, cfg, fit, out, progress, None)
}

/// [`diagnose`], and the replays beside the measured arm drawn in `view` ([`view::draw`]).
pub fn diagnose_viewed(
    measured: &Path,
    cfg: &Config,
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
    let replay = replay::Replay::new(Arc::new(scene), cfg.physics.physics_dt(), &rec)?;
    // A sensor bias already in the model is a sensor effect of the starting model.
    let mut start = Vec::new();
    if cfg.corrections.wrench_bias != [0.0; 3] {
        start.push(EffectInstance {
            name: "force_sensor_bias".into(),
            joint: None,
            values: cfg.corrections.wrench_bias.to_vec(),
        });
    }
    let mut searcher = fit::Searcher::new(&replay, nominal, fit, progress);
    let search = searcher.run(&start)?;
    let written = report::write(out, &rec, &replay, &search, cfg, started.elapsed().as_secs_f64())?;
    if let Some(view) = view {
        progress("drawing the 3D view");
        view::draw(view, &replay, &search, &nominal)?;
    }
    Ok(written)
}
