//! The hidden reality of an emulated robot, read from the `--reality` file format of the system-id
//! workflow: `seed`, a `[noise]` table (`position` rad, `velocity` rad/s, `effort` N m, `wrench` N) and
//! `[[effect]]` entries by name. This reader knows the effects the emulator needs first:
//! `cabinet_offset` (`dx`, `dy`, `dz`, m), `handle_size` (`radius`, `half_length`, m) and
//! `actuator_delay` (`delay`, s); any other effect is refused with its name.

use crate::physics::state::MAX_DELAY;
use crate::physics::{Params, Scene};
use std::path::Path;

#[derive(Clone, Copy, Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    pub position: f64,
    pub velocity: f64,
    pub effort: f64,
    pub wrench: f64,
    pub drawer: f64,
}

#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    noise: Noise,
    #[serde(default)]
    effect: Vec<toml::Table>,
}

pub struct Reality {
    pub seed: u64,
    pub noise: Noise,
    effects: Vec<(String, toml::Table)>,
    name: String,
}

impl Reality {
    pub fn from_file(path: &Path) -> anyhow::Result<Reality> {
        let text =
            std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("--reality {}: cannot read: {e}", path.display()))?;
        Reality::from_toml_str(&text, &path.display().to_string())
    }

    pub fn from_toml_str(text: &str, name: &str) -> anyhow::Result<Reality> {
        let f: File = toml::from_str(text).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        let mut effects = Vec::new();
        for (i, mut t) in f.effect.into_iter().enumerate() {
            let n = match t.remove("name") {
                Some(toml::Value::String(s)) => s,
                _ => anyhow::bail!("{name}: effect {} has no `name = \"...\"`", i + 1),
            };
            effects.push((n, t));
        }
        Ok(Reality { seed: f.seed, noise: f.noise, effects, name: name.into() })
    }

    pub fn apply_to_params(&self, scene: &Scene<f32>, physics_dt: f64, p: &mut Params<f32>) -> anyhow::Result<()> {
        let _ = scene;
        for (n, t) in &self.effects {
            let get = |k: &str| -> anyhow::Result<f64> {
                match t.get(k) {
                    None => Ok(0.0),
                    Some(toml::Value::Float(v)) => Ok(*v),
                    Some(toml::Value::Integer(v)) => Ok(*v as f64),
                    Some(v) => anyhow::bail!("{}: effect {n}: `{k}` is {v}, not a number", self.name),
                }
            };
            let allowed: &[&str] = match n.as_str() {
                "cabinet_offset" => &["dx", "dy", "dz"],
                "handle_size" => &["radius", "half_length"],
                "actuator_delay" => &["delay"],
                other => anyhow::bail!(
                    "{}: effect `{other}` is not known here; known: cabinet_offset, handle_size, actuator_delay",
                    self.name
                ),
            };
            if let Some(k) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
                anyhow::bail!("{}: effect {n}: unknown parameter `{k}`; it takes {}", self.name, allowed.join(", "));
            }
            match n.as_str() {
                "cabinet_offset" => {
                    for (i, k) in ["dx", "dy", "dz"].iter().enumerate() {
                        p.cabinet_base[i] += get(k)? as f32;
                    }
                }
                "handle_size" => {
                    if t.contains_key("radius") {
                        p.handle_radius = get("radius")? as f32;
                    }
                    if t.contains_key("half_length") {
                        p.handle_half_length = get("half_length")? as f32;
                    }
                }
                _ => {
                    let steps = (get("delay")? / physics_dt).round();
                    anyhow::ensure!(
                        (0.0..MAX_DELAY as f64).contains(&steps),
                        "{}: actuator_delay {} s is outside 0..{:.3} s",
                        self.name,
                        get("delay")?,
                        (MAX_DELAY - 1) as f64 * physics_dt
                    );
                    p.delay = steps as f32;
                }
            }
        }
        Ok(())
    }
}
