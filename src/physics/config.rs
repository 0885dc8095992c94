//! The model the simulator steps and `simtwin diagnose` corrects: the scene (`[scene]`), the solver's
//! settings (`[physics]`) and the corrections found on measured data (`[corrections]`). The layers
//! above take this and nothing of the others' sections, so a model correction cannot reach the task or
//! the learner; the configuration file's composition is the command line's (`cli::config`).

use super::corrections::Corrections;
use super::{Params, Scene, SolverConfig};
use crate::model::{self, Articulation, SceneSpec};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq)]
pub struct ModelConfig {
    pub scene: SceneSpec,
    pub physics: SolverConfig,
    /// Model corrections that `[scene]` and `[physics]` cannot express, found by `simtwin diagnose`.
    pub corrections: Corrections,
}

impl ModelConfig {
    /// What is wrong with the model's settings, naming the key (the file's name is the caller's).
    pub fn validate(&self) -> Result<(), String> {
        let p = &self.physics;
        if !(p.control_dt > 0.0 && p.control_dt.is_finite()) {
            return Err(format!("physics.control_dt = {} must be a positive number of seconds", p.control_dt));
        }
        if p.substeps == 0 {
            return Err("physics.substeps must be at least 1".into());
        }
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
