//! `simtwin._simtwin`: the batched Baxter + cabinet task for Python. One `Batch` owns one
//! [`CabinetEnv`] (CPU or GPU engine) and moves whole batches across the boundary: actions come in as
//! one `(envs, action_dim)` float32 array, observations, rewards and flags go out as one array each
//! (or into arrays the caller owns, `step_into`), never one object per environment. The interpreter's
//! lock is released while the engine steps. `python/simtwin/` builds Gymnasium's and
//! Stable-Baselines3's interfaces on top.

use numpy::ndarray::{Array1, Array2};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use simtwin::backend::random::{Draws, Stream};
use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::physics::tree::{MAX_BODIES, MAX_DOFS};
use simtwin::physics::{ContactParams, Params, State};
use simtwin::task::config::Preset;
use simtwin::task::env::{CabinetEnv, EnvSnapshot, StepOutput};
use simtwin::task::observation::OBS_DIM;
use std::collections::HashMap;
use std::mem::offset_of;
use std::path::PathBuf;
use std::time::Instant;

const STATE_WORDS: usize = std::mem::size_of::<State<f32>>() / 4;
const PARAM_WORDS: usize = std::mem::size_of::<Params<f32>>() / 4;

fn backend_kind(name: &str) -> PyResult<BackendKind> {
    match name {
        "cpu" => Ok(BackendKind::Cpu),
        "gpu" => Ok(BackendKind::Gpu),
        "auto" => Ok(BackendKind::Auto),
        _ => Err(PyValueError::new_err(format!("backend={name:?}: expected 'cpu', 'gpu' or 'auto'"))),
    }
}

fn adapter_kind(name: &str) -> PyResult<AdapterKind> {
    match name {
        "hardware" => Ok(AdapterKind::Hardware),
        "software" => Ok(AdapterKind::Software),
        _ => Err(PyValueError::new_err(format!("adapter={name:?}: expected 'hardware' or 'software' (lavapipe)"))),
    }
}

fn preset(name: &str) -> PyResult<Preset> {
    match name {
        "released" => Ok(Preset::Released),
        "paper" => Ok(Preset::Paper),
        _ => Err(PyValueError::new_err(format!("preset={name:?}: expected 'released' or 'paper'"))),
    }
}

/// The physical parameters by name, as `(name, first word, words)` of [`Params`]: the quantities the
/// randomisation table draws (friction, damping, masses, inertias, the cabinet's place) and the rest
/// of the drives' and contacts' constants.
fn param_fields() -> Vec<(&'static str, usize, usize)> {
    type P = Params<f32>;
    type C = ContactParams<f32>;
    let c = offset_of!(P, contact);
    let w = |bytes: usize| bytes / 4;
    vec![
        ("kp", w(offset_of!(P, kp)), MAX_DOFS),
        ("kd", w(offset_of!(P, kd)), MAX_DOFS),
        ("damping", w(offset_of!(P, damping)), MAX_DOFS),
        ("friction", w(offset_of!(P, friction)), MAX_DOFS),
        ("q_offset", w(offset_of!(P, q_offset)), MAX_DOFS),
        ("mass_scale", w(offset_of!(P, mass_scale)), MAX_BODIES),
        ("inertia_scale", w(offset_of!(P, inertia_scale)), MAX_BODIES),
        ("gravity_comp", w(offset_of!(P, gravity_comp)), 1),
        ("payload_mass", w(offset_of!(P, payload_mass)), 1),
        ("payload_com", w(offset_of!(P, payload_com)), 3),
        ("delay", w(offset_of!(P, delay)), 1),
        ("velocity_filter", w(offset_of!(P, velocity_filter)), 1),
        ("integral_rate", w(offset_of!(P, integral_rate)), 1),
        ("robot_base", w(offset_of!(P, robot_base)), 4),
        ("cabinet_base", w(offset_of!(P, cabinet_base)), 4),
        ("handle_radius", w(offset_of!(P, handle_radius)), 1),
        ("handle_half_length", w(offset_of!(P, handle_half_length)), 1),
        ("contact_stiffness", w(c + offset_of!(C, stiffness)), 1),
        ("contact_damping", w(c + offset_of!(C, damping)), 1),
        ("contact_tangential_stiffness", w(c + offset_of!(C, tangential_stiffness)), 1),
        ("contact_tangential_damping", w(c + offset_of!(C, tangential_damping)), 1),
        ("contact_friction", w(c + offset_of!(C, friction)), 1),
    ]
}

fn words_of<R: bytemuck::Pod>(r: &R) -> &[f32] {
    bytemuck::cast_slice(std::slice::from_ref(r))
}

fn record_from<R: bytemuck::Pod>(words: &[f32]) -> R {
    let mut r = R::zeroed();
    bytemuck::cast_slice_mut::<R, f32>(std::slice::from_mut(&mut r)).copy_from_slice(words);
    r
}

fn rows<'py>(py: Python<'py>, rows: &[[f32; OBS_DIM]]) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    Array2::from_shape_vec((rows.len(), OBS_DIM), flat).expect("rows of OBS_DIM").into_pyarray(py)
}

fn matrix<'py>(py: Python<'py>, n: usize, k: usize, flat: Vec<f32>) -> Bound<'py, PyArray2<f32>> {
    Array2::from_shape_vec((n, k), flat).expect("n x k values").into_pyarray(py)
}

fn config(path: Option<PathBuf>, json: Option<&str>) -> anyhow::Result<Config> {
    match json {
        None => Config::load(path.as_deref()),
        Some(json) => {
            // Through TOML, so that a dict is checked exactly as a file is (unknown keys, ranges).
            let value: serde_json::Value = serde_json::from_str(json)?;
            let text = toml::to_string(&value).map_err(|e| anyhow::anyhow!("the config dict: {e}"))?;
            Config::parse(&text, "the config dict")
        }
    }
}

/// The configuration `path` names (the embedded one without), as JSON: the Python package's
/// `simtwin.load_config` turns it into a dict.
#[pyfunction]
#[pyo3(signature = (path=None))]
fn config_json(path: Option<PathBuf>) -> PyResult<String> {
    Ok(serde_json::to_string(&Config::load(path.as_deref())?).map_err(anyhow::Error::from)?)
}

/// A batch of Baxter + cabinet environments stepped together, resetting each one on its own when its
/// episode ends (the observation returned for that step is then the next episode's first, and
/// `final_obs` holds the one that ended it).
#[pyclass(unsendable, module = "simtwin._simtwin")]
pub struct Batch {
    cfg: Config,
    backend: BackendKind,
    adapter: AdapterKind,
    envs: usize,
    env: CabinetEnv,
    /// Observations after the last reset or step.
    obs: Vec<[f32; OBS_DIM]>,
    /// Per environment: built and neither reset nor stepped since: its first reset starts the episode
    /// it is in (episode 0) rather than the next.
    fresh: Vec<bool>,
    /// The 3D view `render` draws into, and the steps drawn so far.
    view: Option<(simtwin::view::View, u64)>,
}

impl Batch {
    fn build(cfg: &Config, backend: BackendKind, adapter: AdapterKind, envs: usize, seed: u64) -> anyhow::Result<CabinetEnv> {
        anyhow::ensure!(envs > 0, "num_envs = 0: a batch needs at least one environment");
        CabinetEnv::new(&cfg.model, &cfg.task, backend, adapter, envs, seed)
    }

    fn checked_actions(&self, actions: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<f32>> {
        let shape = actions.shape();
        let k = self.env.action_dim();
        if shape != [self.envs, k] {
            return Err(PyValueError::new_err(format!(
                "actions: shape {shape:?}, expected ({}, {k}) (num_envs, action_dim), float32",
                self.envs
            )));
        }
        // One copy of the whole batch, C order whatever the array's strides.
        Ok(match actions.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => actions.as_array().iter().copied().collect(),
        })
    }

    /// One step of the engine with the interpreter's lock released (other Python threads run
    /// meanwhile; the batch itself is borrowed mutably, so no other call reaches it).
    fn step_engine(&mut self, py: Python<'_>, actions: &PyReadonlyArray2<'_, f32>) -> PyResult<StepOutput> {
        let acts = self.checked_actions(actions)?;
        let env = &mut self.env;
        let out = py.detach(move || env.step(&acts))?;
        self.fresh.iter_mut().for_each(|f| *f = false);
        Ok(out)
    }

    fn checked_indices(&self, env_idx: &[usize]) -> PyResult<()> {
        if let Some(e) = env_idx.iter().find(|&&e| e >= self.envs) {
            return Err(PyValueError::new_err(format!("env_idx: environment {e} of {}", self.envs)));
        }
        Ok(())
    }
}

fn out_slice<'a, T: numpy::Element>(a: &'a mut PyReadwriteArray1<'_, T>, n: usize, what: &str) -> PyResult<&'a mut [T]> {
    let shape = a.shape().to_vec();
    a.as_slice_mut()
        .ok()
        .filter(|s| s.len() == n)
        .ok_or_else(|| PyValueError::new_err(format!("{what}: shape {shape:?}, expected a C-contiguous ({n},) array")))
}

fn out_rows<'a>(a: &'a mut PyReadwriteArray2<'_, f32>, n: usize, k: usize, what: &str) -> PyResult<&'a mut [f32]> {
    let shape = a.shape().to_vec();
    if shape != [n, k] {
        return Err(PyValueError::new_err(format!("{what}: shape {shape:?}, expected ({n}, {k}) float32")));
    }
    a.as_slice_mut().map_err(|_| PyValueError::new_err(format!("{what}: the array must be C-contiguous")))
}

#[pymethods]
impl Batch {
    /// `config`: a TOML file as `simtwin train --config` takes (default: the embedded one);
    /// `config_json`: the whole configuration as JSON instead (what `simtwin.load_config` gives, as a
    /// dict); `preset`: `released` (8 joint-position actions) or `paper` (6), overriding the config's.
    #[new]
    #[pyo3(signature = (num_envs=1, backend="cpu", adapter="hardware", config=None, preset=None, seed=0, config_json=None))]
    fn new(
        num_envs: usize,
        backend: &str,
        adapter: &str,
        config: Option<PathBuf>,
        preset: Option<&str>,
        seed: u64,
        config_json: Option<&str>,
    ) -> PyResult<Self> {
        let mut cfg = self::config(config, config_json)?;
        if let Some(p) = preset {
            cfg.task.preset = self::preset(p)?;
        }
        let (backend, adapter) = (backend_kind(backend)?, adapter_kind(adapter)?);
        let mut env = Batch::build(&cfg, backend, adapter, num_envs, seed)?;
        let obs = env.reset_all()?;
        Ok(Batch { cfg, backend, adapter, envs: num_envs, env, obs, fresh: vec![true; num_envs], view: None })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }

    /// Seconds of simulated time per step.
    #[getter]
    fn control_dt(&self) -> f64 {
        self.env.control_dt() as f64
    }

    #[getter]
    fn episode_steps(&self) -> usize {
        self.env.task.episode_steps
    }

    /// The engine in words (backend, adapter, threads).
    #[getter]
    fn engine(&self) -> String {
        self.env.describe()
    }

    /// Every environment's observation after the last reset or step (where an episode ended: the
    /// next episode's first).
    #[getter]
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        rows(py, &self.obs)
    }

    /// The configuration the batch was built from, as JSON.
    #[getter]
    fn config_json(&self) -> PyResult<String> {
        Ok(serde_json::to_string(&self.cfg).map_err(anyhow::Error::from)?)
    }

    /// Each environment's episode number (0 for the first after a seed).
    #[getter]
    fn episode<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        self.env.sync_bookkeeping()?;
        Ok(self.env.episode.clone().into_pyarray(py))
    }

    /// The scene's degrees of freedom and bodies, by index: the columns of the per-DOF and per-body
    /// parameters (`kp`, `friction`, `mass_scale`, ...).
    #[getter]
    fn dof_names(&self) -> Vec<String> {
        self.env.scene.tree.dofs.iter().map(|d| d.name.clone()).collect()
    }

    #[getter]
    fn body_names(&self) -> Vec<String> {
        self.env.scene.tree.bodies.iter().map(|b| b.name.clone()).collect()
    }

    /// Starts a new episode in every environment. With a seed the batch is built anew on it and
    /// starts at episode 0 (the same seed gives the same episodes); without, each environment starts
    /// its next episode of the current seed (the first reset of a new batch: episode 0).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if let Some(seed) = seed {
            self.env = Batch::build(&self.cfg, self.backend, self.adapter, self.envs, seed)?;
            self.fresh = vec![true; self.envs];
        }
        self.env.sync_bookkeeping()?;
        let next: Vec<u32> = (0..self.envs).map(|e| self.env.episode[e] + u32::from(!self.fresh[e])).collect();
        self.obs = self.env.restart(&next)?;
        self.fresh = vec![false; self.envs];
        Ok(rows(py, &self.obs))
    }

    /// Starts the next episode in the environments `env_idx` only (as the automatic reset would), the
    /// others going on where they are; with `again`, starts their current episode over instead (its
    /// draws are keyed on the episode's index, so it begins as it began). Returns every environment's
    /// observation, `(envs, obs_dim)`.
    #[pyo3(signature = (env_idx, again=false))]
    fn reset_some<'py>(&mut self, py: Python<'py>, env_idx: Vec<usize>, again: bool) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.checked_indices(&env_idx)?;
        self.env.sync_bookkeeping()?;
        let next = |e: usize| self.env.episode[e] + u32::from(!again && !self.fresh[e]);
        let which: Vec<(usize, u32)> = env_idx.iter().map(|&e| (e, next(e))).collect();
        let first = self.env.restart_some(&which)?;
        for (&e, o) in env_idx.iter().zip(first) {
            self.obs[e] = o;
            self.fresh[e] = false;
        }
        Ok(rows(py, &self.obs))
    }

    /// One control step of every environment. Returns `(obs, reward, done, final_obs, info)`: arrays
    /// with one row per environment, and `info` a dict of arrays (`opening`, `abstract_state`,
    /// `wrench`, `estimated_wrench`, and, meaningful where `done` (zero or false elsewhere):
    /// `episode_return`, `success`, `solver_failure`).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyDict>,
    )> {
        let out = self.step_engine(py, &actions)?;
        let info = info_dict(py, &out)?;
        let StepOutput { obs, final_obs, reward, done, .. } = out;
        let result = (rows(py, &obs), reward.into_pyarray(py), done.into_pyarray(py), rows(py, &final_obs), info);
        self.obs = obs;
        Ok(result)
    }

    /// As `step`, writing into arrays the caller owns (C-contiguous, float32 unless said): `obs` and
    /// `final_obs` `(envs, obs_dim)`, `reward` `(envs,)`, `done` `(envs,)` bool, and, if given, `info`,
    /// a dict of arrays shaped as `step`'s info (any subset of its keys). Nothing is allocated for
    /// Python; a `torch.from_numpy` view of these arrays sees each step without a copy.
    #[pyo3(signature = (actions, obs, reward, done, final_obs, info=None))]
    #[allow(clippy::too_many_arguments)]
    fn step_into<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
        mut obs: PyReadwriteArray2<'py, f32>,
        mut reward: PyReadwriteArray1<'py, f32>,
        mut done: PyReadwriteArray1<'py, bool>,
        mut final_obs: PyReadwriteArray2<'py, f32>,
        info: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<()> {
        let n = self.envs;
        // Shapes are checked before the step, so that a wrong buffer costs no step.
        out_rows(&mut obs, n, OBS_DIM, "obs")?;
        out_rows(&mut final_obs, n, OBS_DIM, "final_obs")?;
        out_slice(&mut reward, n, "reward")?;
        out_slice(&mut done, n, "done")?;
        let out = self.step_engine(py, &actions)?;
        out_rows(&mut obs, n, OBS_DIM, "obs")?.copy_from_slice(out.obs.as_flattened());
        out_rows(&mut final_obs, n, OBS_DIM, "final_obs")?.copy_from_slice(out.final_obs.as_flattened());
        out_slice(&mut reward, n, "reward")?.copy_from_slice(&out.reward);
        out_slice(&mut done, n, "done")?.copy_from_slice(&out.done);
        if let Some(info) = info {
            fill_info(info, &out)?;
        }
        self.obs = out.obs;
        Ok(())
    }

    /// Every environment's present, for `set_state` (the CPU engine): `physics` the solver's state
    /// words `(envs, words)`, `params` the physical parameters' words, `targets` the drives' targets
    /// per DOF, `episode`, `step`, `episode_return`, `gripped`, `handle_start`, and `obs`.
    fn get_state<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let snaps = self.env.save_envs()?;
        let n = snaps.len();
        let d = PyDict::new(py);
        d.set_item("physics", matrix(py, n, STATE_WORDS, snaps.iter().flat_map(|s| words_of(&s.state).to_vec()).collect()))?;
        d.set_item("params", matrix(py, n, PARAM_WORDS, snaps.iter().flat_map(|s| words_of(&s.params).to_vec()).collect()))?;
        d.set_item("targets", matrix(py, n, MAX_DOFS, snaps.iter().flat_map(|s| s.targets).collect()))?;
        d.set_item("handle_start", matrix(py, n, 3, snaps.iter().flat_map(|s| s.handle_start).collect()))?;
        d.set_item("episode", Array1::from_iter(snaps.iter().map(|s| s.episode)).into_pyarray(py))?;
        d.set_item("step", Array1::from_iter(snaps.iter().map(|s| s.step_in_episode)).into_pyarray(py))?;
        d.set_item("episode_return", Array1::from_iter(snaps.iter().map(|s| s.episode_return)).into_pyarray(py))?;
        d.set_item("gripped", Array1::from_iter(snaps.iter().map(|s| s.gripped)).into_pyarray(py))?;
        d.set_item("obs", rows(py, &self.obs))?;
        Ok(d)
    }

    /// Puts the environments `env_idx` back where rows of `get_state` found them: row `i` of each
    /// array goes to environment `env_idx[i]`. Returns every environment's observation.
    fn set_state<'py>(
        &mut self,
        py: Python<'py>,
        env_idx: Vec<usize>,
        state: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.checked_indices(&env_idx)?;
        let m = env_idx.len();
        let get = |key: &str| -> PyResult<Bound<'py, PyAny>> {
            state.get_item(key)?.ok_or_else(|| PyKeyError::new_err(format!("set_state: the state has no {key:?}")))
        };
        let mat = |key: &str, k: usize| -> PyResult<Vec<f32>> {
            let a: PyReadonlyArray2<f32> = get(key)?.extract()?;
            if a.shape() != [m, k] {
                return Err(PyValueError::new_err(format!("set_state: {key} has shape {:?}, expected ({m}, {k})", a.shape())));
            }
            Ok(a.as_array().iter().copied().collect())
        };
        fn vector<'py, T: numpy::Element + Copy>(a: Bound<'py, PyAny>, key: &str, m: usize) -> PyResult<Vec<T>> {
            let a: PyReadonlyArray1<T> = a.extract()?;
            if a.len() != m {
                return Err(PyValueError::new_err(format!("set_state: {key} has {} rows, expected {m}", a.len())));
            }
            Ok(a.as_array().iter().copied().collect())
        }
        let (physics, params) = (mat("physics", STATE_WORDS)?, mat("params", PARAM_WORDS)?);
        let (targets, handle) = (mat("targets", MAX_DOFS)?, mat("handle_start", 3)?);
        let episode: Vec<u32> = vector(get("episode")?, "episode", m)?;
        let step: Vec<u32> = vector(get("step")?, "step", m)?;
        let ret: Vec<f32> = vector(get("episode_return")?, "episode_return", m)?;
        let gripped: Vec<bool> = vector(get("gripped")?, "gripped", m)?;
        let which: Vec<(usize, EnvSnapshot)> = (0..m)
            .map(|i| {
                (
                    env_idx[i],
                    EnvSnapshot {
                        state: record_from(&physics[i * STATE_WORDS..(i + 1) * STATE_WORDS]),
                        params: record_from(&params[i * PARAM_WORDS..(i + 1) * PARAM_WORDS]),
                        episode: episode[i],
                        step_in_episode: step[i],
                        episode_return: ret[i],
                        gripped: gripped[i],
                        targets: std::array::from_fn(|d| targets[i * MAX_DOFS + d]),
                        handle_start: std::array::from_fn(|a| handle[i * 3 + a]),
                    },
                )
            })
            .collect();
        let obs = self.env.load_envs(&which)?;
        for (&e, o) in env_idx.iter().zip(obs) {
            self.obs[e] = o;
            self.fresh[e] = false;
        }
        Ok(rows(py, &self.obs))
    }

    /// The physical parameters every environment steps with now, by name (`param_fields`): arrays
    /// `(envs, k)`, per DOF (`dof_names`) or body (`body_names`) where `k` is their count.
    fn get_params<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.envs;
        let params = self.env.env_params()?;
        let all: Vec<Params<f32>> = (0..n).map(|e| params.get(e)).collect();
        let d = PyDict::new(py);
        for (name, first, k) in param_fields() {
            let flat: Vec<f32> = all.iter().flat_map(|p| words_of(p)[first..first + k].to_vec()).collect();
            d.set_item(name, matrix(py, n, k, flat))?;
        }
        Ok(d)
    }

    /// Sets parameters of the environments `env_idx`: `params` maps names of `param_fields` to arrays
    /// `(len(env_idx), k)`; what it leaves out stays. They hold until each environment's episode ends
    /// (the next one draws its own from the randomisation table).
    fn set_params<'py>(&mut self, env_idx: Vec<usize>, params: HashMap<String, PyReadonlyArray2<'py, f32>>) -> PyResult<()> {
        self.checked_indices(&env_idx)?;
        let fields = param_fields();
        let current = self.env.env_params()?;
        let mut which: Vec<(usize, Params<f32>)> = env_idx.iter().map(|&e| (e, current.get(e))).collect();
        for (name, values) in &params {
            let Some(&(_, first, k)) = fields.iter().find(|f| f.0 == name) else {
                let names: Vec<&str> = fields.iter().map(|f| f.0).collect();
                return Err(PyKeyError::new_err(format!(
                    "set_params: no parameter {name:?} (the parameters: {})",
                    names.join(", ")
                )));
            };
            if values.shape() != [env_idx.len(), k] {
                return Err(PyValueError::new_err(format!(
                    "set_params: {name} has shape {:?}, expected ({}, {k})",
                    values.shape(),
                    env_idx.len()
                )));
            }
            let v = values.as_array();
            for (i, (_, p)) in which.iter_mut().enumerate() {
                let mut words = words_of(p).to_vec();
                for j in 0..k {
                    let x = v[[i, j]];
                    if !x.is_finite() {
                        return Err(PyValueError::new_err(format!(
                            "set_params: {name}[{i}, {j}] = {x}: parameters must be finite"
                        )));
                    }
                    words[first + j] = x;
                }
                *p = record_from(&words);
            }
        }
        self.env.set_env_params(&which)?;
        Ok(())
    }

    /// The scripted demonstration's actions for every environment at its current step, `(envs,
    /// action_dim)`: a policy to compare against, or to fill a replay buffer with.
    fn demo_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let k = self.env.action_dim();
        let a = self.env.demo_actions()?;
        Ok(matrix(py, self.envs, k, a))
    }

    /// Opens the 3D view `render` draws into: a Rerun `.rrd` file at `path`, or a running viewer at
    /// `connect` (`rerun+http://HOST:PORT/proxy`); `envs`: how many environments it shows. Needs the
    /// extension built with the `rerun` feature, and says so otherwise.
    #[pyo3(signature = (path=None, connect=None, envs=4))]
    fn open_view(&mut self, path: Option<PathBuf>, connect: Option<String>, envs: usize) -> PyResult<()> {
        let args = simtwin::view::ViewArgs { rerun: path, rerun_connect: connect, rerun_envs: envs };
        if !args.wanted() {
            return Err(PyValueError::new_err("open_view: give path (an .rrd file) or connect (a viewer's URL)"));
        }
        self.view = simtwin::view::View::open(&args, self.env.scene.clone(), self.envs)?.map(|v| (v, 0));
        Ok(())
    }

    /// Draws the batch as it is now (the first environments of the view) as the view's next step.
    fn render(&mut self) -> PyResult<()> {
        let Some((view, step)) = self.view.as_mut() else {
            return Err(PyValueError::new_err("render: no view is open (VecEnv(render_mode=\"rerun\", rerun_path=...))"));
        };
        view.at(*step, *step as f64 * self.env.control_dt() as f64);
        let (states, params) = self.env.snapshot()?;
        view.batch(&states, params)?;
        *step += 1;
        Ok(())
    }

    /// Env-steps per second of `steps` steps with uniform random actions in [-1, 1], looped in Rust:
    /// the figure the Python loop is compared with (the same batch, the same work, no interpreter).
    #[pyo3(signature = (steps, seed=0))]
    fn bench_rust(&mut self, steps: usize, seed: u64) -> PyResult<f64> {
        let k = self.env.action_dim();
        let mut acts = vec![0.0f32; self.envs * k];
        let t = Instant::now();
        for step in 0..steps {
            // The engine's own counter-based stream, as `simtwin bench` draws its actions.
            for (e, row) in acts.chunks_mut(k).enumerate() {
                let mut d = Draws::new(seed, e as u32, step as u32, Stream::Action);
                row.iter_mut().for_each(|a| *a = 2.0 * d.uniform() - 1.0);
            }
            self.obs = self.env.step(&acts)?.obs;
        }
        self.fresh.iter_mut().for_each(|f| *f = false);
        Ok((steps * self.envs) as f64 / t.elapsed().as_secs_f64())
    }
}

fn end_stats(out: &StepOutput, e: usize) -> (f32, bool, bool) {
    out.info[e].episode_end.map_or((0.0, false, false), |s| (s.episode_return, s.success, s.solver_failure))
}

fn info_dict<'py>(py: Python<'py>, out: &StepOutput) -> PyResult<Bound<'py, PyDict>> {
    let n = out.info.len();
    let d = PyDict::new(py);
    let column = |f: &dyn Fn(usize) -> f32| Array1::from_iter((0..n).map(f)).into_pyarray(py);
    let flags = |f: &dyn Fn(usize) -> bool| Array1::from_iter((0..n).map(f)).into_pyarray(py);
    d.set_item("opening", column(&|e| out.info[e].opening))?;
    d.set_item("abstract_state", Array1::from_iter(out.info.iter().map(|i| i.abstract_state.index() as u8)).into_pyarray(py))?;
    d.set_item("wrench", matrix(py, n, 3, out.info.iter().flat_map(|i| i.wrench).collect()))?;
    d.set_item("estimated_wrench", matrix(py, n, 3, out.info.iter().flat_map(|i| i.estimated_wrench).collect()))?;
    d.set_item("episode_return", column(&|e| end_stats(out, e).0))?;
    d.set_item("success", flags(&|e| end_stats(out, e).1))?;
    d.set_item("solver_failure", flags(&|e| end_stats(out, e).2))?;
    Ok(d)
}

/// Writes the step's info into the caller's arrays, for the keys `info` has.
fn fill_info(info: &Bound<'_, PyDict>, out: &StepOutput) -> PyResult<()> {
    let n = out.info.len();
    for (key, value) in info.iter() {
        let key: String = key.extract()?;
        match key.as_str() {
            "opening" | "episode_return" => {
                let mut a: PyReadwriteArray1<f32> = value.extract()?;
                let s = out_slice(&mut a, n, &key)?;
                for (e, v) in s.iter_mut().enumerate() {
                    *v = if key == "opening" { out.info[e].opening } else { end_stats(out, e).0 };
                }
            }
            "success" | "solver_failure" => {
                let mut a: PyReadwriteArray1<bool> = value.extract()?;
                let s = out_slice(&mut a, n, &key)?;
                for (e, v) in s.iter_mut().enumerate() {
                    let (_, success, failure) = end_stats(out, e);
                    *v = if key == "success" { success } else { failure };
                }
            }
            "abstract_state" => {
                let mut a: PyReadwriteArray1<u8> = value.extract()?;
                let s = out_slice(&mut a, n, &key)?;
                for (e, v) in s.iter_mut().enumerate() {
                    *v = out.info[e].abstract_state.index() as u8;
                }
            }
            "wrench" | "estimated_wrench" => {
                let mut a: PyReadwriteArray2<f32> = value.extract()?;
                let s = out_rows(&mut a, n, 3, &key)?;
                for (e, row) in s.chunks_mut(3).enumerate() {
                    let i = &out.info[e];
                    row.copy_from_slice(if key == "wrench" { &i.wrench } else { &i.estimated_wrench });
                }
            }
            _ => return Err(PyKeyError::new_err(format!("step_into: info has no key {key:?}"))),
        }
    }
    Ok(())
}

#[pymodule]
fn _simtwin(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Batch>()?;
    m.add_function(wrap_pyfunction!(config_json, m)?)?;
    m.add("OBS_DIM", OBS_DIM)?;
    m.add("PARAM_FIELDS", param_fields().into_iter().map(|(n, _, k)| (n, k)).collect::<Vec<_>>())?;
    // Whether `render_mode="rerun"` can draw (the extension built with the `rerun` feature).
    m.add("HAS_RERUN", cfg!(feature = "rerun"))?;
    Ok(())
}
