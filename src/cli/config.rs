//! The configuration file, composed of each layer's own section: the model (`[scene]`, `[physics]`,
//! `[corrections]`: `physics::ModelConfig`), the task's (`[task]`), the learner's (`[sac]`) and the Twin
//! module's (`[twin]`). Only the command line holds the whole; every layer takes the sections it uses.
//! `configs/cabinet.toml` is embedded in the binary as the default, and `--config` replaces it. Unknown
//! or mistyped keys are errors that name the key and the file.

use crate::model::SceneSpec;
use crate::physics::{Corrections, ModelConfig, SolverConfig};
use crate::rl::{SacConfig, TrainConfig};
use crate::task::TaskConfig;
use crate::twin::config::TwinConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const DEFAULT_TOML: &str = include_str!("../../configs/cabinet.toml");
pub const DEFAULT_NAME: &str = "configs/cabinet.toml (embedded)";

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(from = "File", into = "File")]
pub struct Config {
    pub model: ModelConfig,
    pub task: TaskConfig,
    pub sac: SacConfig,
    /// The Twin-Net's dataset and training, and the Twin module (`[twin]`); left out: the defaults.
    pub twin: TwinConfig,
}

/// The file's tables as they are written: the model's three side by side with the others', so that
/// every file written before the model had a type of its own loads, and is written, unchanged.
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct File {
    scene: SceneSpec,
    physics: SolverConfig,
    task: TaskConfig,
    sac: SacConfig,
    #[serde(default)]
    twin: TwinConfig,
    #[serde(default, skip_serializing_if = "Corrections::is_empty")]
    corrections: Corrections,
}

impl From<File> for Config {
    fn from(f: File) -> Config {
        Config {
            model: ModelConfig { scene: f.scene, physics: f.physics, corrections: f.corrections },
            task: f.task,
            sac: f.sac,
            twin: f.twin,
        }
    }
}

impl From<Config> for File {
    fn from(c: Config) -> File {
        let ModelConfig { scene, physics, corrections } = c.model;
        File { scene, physics, task: c.task, sac: c.sac, twin: c.twin, corrections }
    }
}

impl Config {
    /// The file's text, as `parse` reads it back.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        Ok(toml::to_string(self)?)
    }

    /// The sections training takes.
    pub fn training(&self) -> TrainConfig {
        TrainConfig { model: self.model.clone(), task: self.task.clone(), sac: self.sac.clone() }
    }

    /// A training run's own configuration (the resolved one it wrote at the start).
    pub fn of_run(run: &Path) -> anyhow::Result<Config> {
        use crate::rl::train::{CHECKPOINT, CONFIG};
        Config::load(Some(&run.join(CONFIG)))
            .map_err(|e| anyhow::anyhow!("{e}\n(is {} a training run folder? it holds {CONFIG} and {CHECKPOINT})", run.display()))
    }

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
        self.model.validate()?;
        self.sac.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The model's sections stay top-level tables of the file, as before the model had a type of its
    /// own: a `[model]` table would break every file written since.
    #[test]
    fn the_file_keeps_its_tables_and_reads_back_what_it_wrote() {
        let cfg = Config::default_embedded();
        let text = cfg.to_toml().unwrap();
        let doc: toml::Table = toml::from_str(&text).unwrap();
        let mut tables: Vec<&str> = doc.keys().map(|k| k.as_str()).collect();
        tables.sort();
        assert_eq!(tables, ["physics", "sac", "scene", "task", "twin"], "{text}");
        assert_eq!(Config::parse(&text, "written").unwrap(), cfg);

        let mut corrected = cfg.clone();
        corrected.model.corrections.payload_mass = 0.5;
        let text = corrected.to_toml().unwrap();
        assert!(toml::from_str::<toml::Table>(&text).unwrap()["corrections"].is_table(), "{text}");
        assert_eq!(Config::parse(&text, "written").unwrap(), corrected);
    }

    #[test]
    fn a_wrong_key_or_value_is_named_with_the_file() {
        let unknown = DEFAULT_TOML.replacen("[physics]\n", "[physics]\nsubstep = 2\n", 1);
        let e = Config::parse(&unknown, "mine.toml").unwrap_err().to_string();
        assert!(e.starts_with("mine.toml: ") && e.contains("substep"), "{e}");
        let unknown = format!("{DEFAULT_TOML}\n[model]\nscene = 1\n");
        let e = Config::parse(&unknown, "mine.toml").unwrap_err().to_string();
        assert!(e.starts_with("mine.toml: ") && e.contains("model"), "{e}");
        let mut cfg = Config::default_embedded();
        cfg.model.physics.substeps = 0;
        let e = Config::parse(&cfg.to_toml().unwrap(), "mine.toml").unwrap_err().to_string();
        assert_eq!(e, "mine.toml: physics.substeps must be at least 1");
    }
}
