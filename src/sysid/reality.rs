//! A hidden reality: effects the simulated "robot" has and the nominal model does not, sensor noise, and
//! the seed of that noise. The file format of `simtwin rollout --reality` and of the emulated robot:
//!
//! ```toml
//! seed = 7
//! [noise]             # standard deviations of white noise on what the robot reports
//! position = 0.0005   # rad
//! velocity = 0.005    # rad/s
//! effort = 0.05       # N m
//! wrench = 0.3        # N (force) and N m / 10 (torque)
//! drawer = 0.0005     # m
//!
//! [[effect]]
//! name = "joint_viscous_damping"   # an effect of the library (`simtwin diagnose --help` lists them)
//! joint = "right_e1"               # for per-joint effects
//! damping = 4.0                    # its parameters by name
//!
//! [[effect]]
//! name = "cabinet_offset"
//! dx = 0.03
//! dy = -0.02
//! ```
//!
//! Actuation latency is `actuator_delay` (`delay`, s) and the handle's size `handle_size` (`radius`,
//! `half_length`, m).

use super::effect::{find, library, Ctx, Effect, Sample, Scope};
use crate::physics::{Params, Scene};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// White noise on the reported signals (standard deviations).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoise {
    pub position: f64,
    pub velocity: f64,
    pub effort: f64,
    pub wrench: f64,
    pub drawer: f64,
}

/// One effect with its parameter values.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EffectInstance {
    pub name: String,
    pub joint: Option<String>,
    /// Values in the order of the effect's parameters.
    pub values: Vec<f64>,
}

impl EffectInstance {
    pub fn effect(&self) -> Box<dyn Effect> {
        find(&self.name).expect("instances are made from the library")
    }

    /// `name` or `name(joint)`.
    pub fn label(&self) -> String {
        match &self.joint {
            Some(j) => format!("{}({j})", self.name),
            None => self.name.clone(),
        }
    }

    /// Changes one environment's parameters.
    pub fn apply(&self, scene: &Scene<f32>, physics_dt: f64, p: &mut Params<f32>) -> anyhow::Result<()> {
        let e = self.effect();
        let dof = match &self.joint {
            Some(j) => Some(joint_dof(scene, j).map_err(|m| anyhow::anyhow!("effect {}: {m}", self.name))?),
            None => None,
        };
        e.apply(&Ctx { scene, physics_dt }, dof, &self.values, p);
        Ok(())
    }
}

/// The DOF of an arm joint, by name.
pub fn joint_dof(scene: &Scene<f32>, joint: &str) -> Result<usize, String> {
    scene
        .tree
        .dof_index(joint)
        .filter(|d| scene.arm_dofs.contains(d))
        .ok_or_else(|| format!("joint `{joint}` is not an arm joint; the arm joints are {}", scene.spec.arm_joints.join(", ")))
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Reality {
    pub effects: Vec<EffectInstance>,
    pub noise: SensorNoise,
    pub seed: u64,
}

impl Reality {
    pub fn from_file(path: &Path) -> anyhow::Result<Reality> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
        Reality::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses the format above; `name` names the source in errors.
    pub fn from_toml_str(text: &str, name: &str) -> anyhow::Result<Reality> {
        let file: RealityFile = toml::from_str(text).map_err(|e| anyhow::anyhow!("{name}: {}", e.to_string().trim_end()))?;
        let err = |m: String| anyhow::anyhow!("{name}: {m}");
        let n = file.noise;
        for (k, x) in
            [("position", n.position), ("velocity", n.velocity), ("effort", n.effort), ("wrench", n.wrench), ("drawer", n.drawer)]
        {
            if !(x >= 0.0) || !x.is_finite() {
                return Err(err(format!("noise.{k} = {x} is a standard deviation and must be >= 0 and finite")));
            }
        }
        let effects =
            file.effect.into_iter().enumerate().map(|(i, e)| e.resolve(i).map_err(err)).collect::<anyhow::Result<_>>()?;
        Ok(Reality { effects, noise: n, seed: file.seed })
    }

    pub fn to_toml(&self) -> String {
        let mut s = format!("seed = {}\n\n[noise]\n", self.seed);
        let n = &self.noise;
        for (k, v) in
            [("position", n.position), ("velocity", n.velocity), ("effort", n.effort), ("wrench", n.wrench), ("drawer", n.drawer)]
        {
            s += &format!("{k} = {v:?}\n");
        }
        for e in &self.effects {
            s += &format!("\n[[effect]]\nname = \"{}\"\n", e.name);
            if let Some(j) = &e.joint {
                s += &format!("joint = \"{j}\"\n");
            }
            for (p, v) in e.effect().params().iter().zip(&e.values) {
                s += &format!("{} = {v:?}\n", p.name);
            }
        }
        s
    }

    /// The parameters of the robot this reality describes, from the nominal model's (`physics_dt`: the
    /// solver's physics step, which delays are counted in).
    pub fn apply_to_params(&self, scene: &Scene<f32>, physics_dt: f64, p: &mut Params<f32>) -> anyhow::Result<()> {
        for e in &self.effects {
            e.apply(scene, physics_dt, p)?;
        }
        Ok(())
    }

    /// A sample as the robot's sensors report it: sensor effects, then noise. Sample `index` (and the
    /// seed) fixes the noise, so the same sample always gets the same noise.
    pub fn apply_to_sample(&self, index: u64, s: &mut Sample) {
        for e in &self.effects {
            e.effect().apply_sensor(&e.values, s);
        }
        let n = &self.noise;
        let mut g = Gauss::new(self.seed, index);
        for v in s.position.iter_mut() {
            *v += n.position * g.next();
        }
        for v in s.velocity.iter_mut() {
            *v += n.velocity * g.next();
        }
        for v in s.effort.iter_mut() {
            *v += n.effort * g.next();
        }
        for (k, v) in s.wrench.iter_mut().enumerate() {
            *v += if k < 3 { n.wrench } else { 0.1 * n.wrench } * g.next();
        }
        if let Some(d) = s.drawer.as_mut() {
            *d += n.drawer * g.next();
        }
    }
}

/// The file as written: serde rejects unknown keys (naming the key, its line and the keys allowed).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RealityFile {
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    noise: SensorNoise,
    #[serde(default)]
    effect: Vec<EffectFile>,
}

/// One `[[effect]]`: its name, its joint for per-joint effects, and its parameters by name (which
/// keys are allowed depends on the effect, so they are checked against it once the name is known;
/// a flattened map loses the line of a bad value, so values are read as TOML and checked by name).
#[derive(Deserialize)]
struct EffectFile {
    name: Option<String>,
    joint: Option<String>,
    #[serde(flatten)]
    params: BTreeMap<String, toml::Value>,
}

impl EffectFile {
    fn resolve(self, i: usize) -> Result<EffectInstance, String> {
        let names = || library().iter().map(|e| e.name()).collect::<Vec<_>>().join(", ");
        let name = self.name.ok_or_else(|| format!("effect {i} has no `name` (one of {})", names()))?;
        let e = find(&name).ok_or_else(|| format!("effect {i}: unknown effect `{name}`; the library has {}", names()))?;
        let joint = match (e.scope(), self.joint) {
            (Scope::ArmJoint, Some(j)) => Some(j),
            (Scope::ArmJoint, None) => {
                return Err(format!("effect {name} is per joint: give `joint = \"right_e1\"` (an arm joint)"))
            }
            (Scope::Global, Some(_)) => {
                return Err(format!("effect {name} acts on the whole robot or scene and takes no `joint`"))
            }
            (Scope::Global, None) => None,
        };
        let specs = e.params();
        if let Some(k) = self.params.keys().find(|k| !specs.iter().any(|p| p.name == k.as_str())) {
            return Err(format!(
                "effect {name}: unknown key `{k}`; its parameters are {}",
                specs.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
            ));
        }
        let mut values = Vec::new();
        for p in specs {
            let v = self
                .params
                .get(p.name)
                .ok_or_else(|| format!("effect {name}: parameter `{}` ({}) is missing", p.name, p.unit))?;
            let x = match v {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                other => return Err(format!("effect {name}: {} = {other} must be a number ({})", p.name, p.unit)),
            };
            if !x.is_finite() {
                return Err(format!("effect {name}: {} = {x} must be finite", p.name));
            }
            values.push(x);
        }
        Ok(EffectInstance { name, joint, values })
    }
}

/// Counter-based normal draws (SplitMix64 and Box-Muller): the noise of sample `index` depends only on
/// the seed and the index.
struct Gauss {
    state: u64,
    spare: Option<f64>,
}

impl Gauss {
    fn new(seed: u64, index: u64) -> Gauss {
        Gauss { state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03), spare: None }
    }
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * v).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// An effect's parameters by name, for reports.
pub fn named_values(e: &EffectInstance) -> BTreeMap<String, f64> {
    e.effect().params().iter().zip(&e.values).map(|(p, v)| (p.name.to_string(), *v)).collect()
}
