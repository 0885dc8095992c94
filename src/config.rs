//! The configuration: `configs/cabinet.toml` is embedded in the binary as the default, and `--config`
//! replaces it. Unknown or mistyped keys are errors that name the key and the file.

use crate::model::{self, Articulation, SceneSpec};
use crate::physics::{Params, Scene, SolverConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const DEFAULT_TOML: &str = include_str!("../configs/cabinet.toml");
pub const DEFAULT_NAME: &str = "configs/cabinet.toml (embedded)";

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub scene: SceneSpec,
    pub physics: SolverConfig,
    pub task: crate::task::TaskConfig,
    pub sac: crate::rl::SacConfig,
    /// The Twin-Net's dataset and training, and the Twin module (`[twin]`); left out: the defaults.
    #[serde(default)]
    pub twin: crate::twin::config::TwinConfig,
    /// Model corrections that the config's other tables cannot express, found by `simtwin diagnose`.
    #[serde(default, skip_serializing_if = "Corrections::is_empty")]
    pub corrections: Corrections,
}

/// Effects added to the nominal model (`[corrections]`): what `simtwin diagnose` writes when it finds
/// that the measured robot differs from the model in ways the URDF and `[physics]` do not describe.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Corrections {
    /// Actuation delay (s), rounded to physics steps.
    #[serde(default)]
    pub actuator_delay: f64,
    /// A mass at the end effector that the robot's gravity compensation does not know of (kg).
    #[serde(default)]
    pub payload_mass: f64,
    /// Bias of the measured end-effector force (N, robot base frame): a sensor property, removed from
    /// measured wrenches by the commands that compare them with the simulation.
    #[serde(default)]
    pub wrench_bias: [f64; 3],
    /// Per joint (arm joints and the drawer), added to the URDF's values.
    #[serde(default)]
    pub joints: Vec<JointCorrection>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointCorrection {
    pub joint: String,
    /// Viscous damping (N m s/rad or N s/m) and Coulomb friction (N m or N) added to the URDF's.
    #[serde(default)]
    pub damping: f64,
    #[serde(default)]
    pub friction: f64,
    /// Offset between where the drive thinks the joint is and where it is (rad).
    #[serde(default)]
    pub position_offset: f64,
}

impl Corrections {
    pub fn is_empty(&self) -> bool {
        *self == Corrections::default()
    }

    /// Adds the corrections to nominal parameters.
    pub fn apply(&self, scene: &Scene<f32>, physics_dt: f64, p: &mut Params<f32>) -> anyhow::Result<()> {
        p.delay = (self.actuator_delay / physics_dt).round().clamp(0.0, (crate::physics::state::MAX_DELAY - 1) as f64) as f32;
        p.payload_mass += self.payload_mass as f32;
        for j in &self.joints {
            let d = scene.tree.dof_index(&j.joint).ok_or_else(|| {
                anyhow::anyhow!(
                    "corrections.joints: '{}' is not a joint of the scene (try one of {})",
                    j.joint,
                    scene.spec.arm_joints.join(", ")
                )
            })?;
            p.damping[d] += j.damping as f32;
            p.friction[d] += j.friction as f32;
            p.q_offset[d] += j.position_offset as f32;
        }
        Ok(())
    }
}

impl Config {
    pub fn default_embedded() -> Config {
        Config::parse(DEFAULT_TOML, DEFAULT_NAME).expect("the embedded configuration parses")
    }

    pub fn parse(text: &str, name: &str) -> anyhow::Result<Config> {
        let cfg: Config = toml::from_str(text).map_err(|e| anyhow::anyhow!("{name}: {}", e.to_string().trim_end()))?;
        cfg.validate().map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        Ok(cfg)
    }

    pub fn load(path: Option<&Path>) -> anyhow::Result<Config> {
        match path {
            None => Ok(Config::default_embedded()),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", p.display()))?;
                Config::parse(&text, &p.display().to_string())
            }
        }
    }

    /// As [`Config::load`], with `KEY=VALUE` overrides applied first (`task.episode_steps=100`,
    /// `sac.hidden=[64, 64]`): each key names a field the configuration already has, each value is
    /// TOML (a bare word is taken as a string).
    pub fn load_with(path: Option<&Path>, overrides: &[String]) -> anyhow::Result<Config> {
        if overrides.is_empty() {
            return Config::load(path);
        }
        let (text, name) = match path {
            None => (DEFAULT_TOML.to_string(), DEFAULT_NAME.to_string()),
            Some(p) => (
                std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", p.display()))?,
                p.display().to_string(),
            ),
        };
        let mut doc: toml::Table = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{name}: {}", e.to_string().trim_end()))?;
        for o in overrides {
            let (key, value) =
                o.split_once('=').ok_or_else(|| anyhow::anyhow!("--set {o}: give KEY=VALUE, as in task.episode_steps=100"))?;
            let value = value.trim();
            let value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => t.remove("v").expect("the key just parsed"),
                Err(_) => toml::Value::String(value.to_string()),
            };
            let path: Vec<&str> = key.trim().split('.').collect();
            let (last, tables) = path.split_last().expect("split yields one part at least");
            let mut table = &mut doc;
            for (i, part) in tables.iter().enumerate() {
                table = match table.get_mut(*part) {
                    Some(toml::Value::Table(t)) => t,
                    _ => anyhow::bail!("--set {o}: {name} has no table [{}]", path[..=i].join(".")),
                };
            }
            anyhow::ensure!(
                table.contains_key(*last),
                "--set {o}: {name} has no field {key}; the fields there: {}",
                table.keys().cloned().collect::<Vec<_>>().join(", ")
            );
            table.insert(last.to_string(), value);
        }
        let text = toml::to_string(&doc).map_err(|e| anyhow::anyhow!("{name} with --set: {e}"))?;
        Config::parse(&text, &format!("{name} with --set {}", overrides.join(" ")))
    }

    fn validate(&self) -> Result<(), String> {
        let p = &self.physics;
        if !(p.control_dt > 0.0 && p.control_dt.is_finite()) {
            return Err(format!("physics.control_dt = {} must be a positive number of seconds", p.control_dt));
        }
        if p.substeps == 0 {
            return Err("physics.substeps must be at least 1".into());
        }
        self.sac.validate()?;
        let c = &p.contact;
        for (k, v) in [
            ("stiffness", c.stiffness),
            ("damping", c.damping),
            ("tangential_stiffness", c.tangential_stiffness),
            ("tangential_damping", c.tangential_damping),
            ("friction", c.friction),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("physics.contact.{k} = {v} must be a finite number >= 0"));
            }
        }
        if !(c.tangential_stiffness > 0.0) {
            return Err("physics.contact.tangential_stiffness must be > 0 (the friction spring)".into());
        }
        for g in &p.drives {
            if !(g.kp >= 0.0 && g.kd >= 0.0) {
                return Err(format!("physics.drives: joint '{}' has kp = {}, kd = {}; gains must be >= 0", g.joint, g.kp, g.kd));
            }
        }
        Ok(())
    }

    fn urdf_path(rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            model::asset_path(rel)
        }
    }

    pub fn articulations(&self) -> anyhow::Result<(Articulation, Articulation)> {
        let robot = model::load_file(&Self::urdf_path(&self.scene.robot_urdf))?;
        let cabinet = model::load_file(&Self::urdf_path(&self.scene.cabinet_urdf))?;
        Ok((robot, cabinet))
    }

    /// The compiled scene and its nominal per-environment parameters.
    pub fn build(&self) -> anyhow::Result<(Scene<f32>, Params<f32>)> {
        let (robot, cabinet) = self.articulations()?;
        let scene = Scene::build(&self.scene, &robot, &cabinet)?;
        let mut params = Params::nominal(&scene, &self.physics).map_err(|e| anyhow::anyhow!("{e}"))?;
        self.corrections.apply(&scene, self.physics.physics_dt(), &mut params)?;
        Ok((scene, params))
    }
}
