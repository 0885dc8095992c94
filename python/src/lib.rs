//! `simtwin._simtwin`: the batched Baxter + cabinet task for Python. One `Batch` owns one
//! [`CabinetEnv`] (CPU or GPU engine) and moves whole batches across the boundary: actions come in as
//! one `(envs, action_dim)` float32 array, observations, rewards and flags go out as one array each,
//! never one object per environment. `python/simtwin/` builds Gymnasium's and Stable-Baselines3's
//! interfaces on top.

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use simtwin::backend::random::{Draws, Stream};
use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::task::config::Preset;
use simtwin::task::env::{CabinetEnv, StepOutput};
use simtwin::task::observation::OBS_DIM;
use std::path::PathBuf;
use std::time::Instant;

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

fn rows<'py>(py: Python<'py>, rows: &[[f32; OBS_DIM]]) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    Array2::from_shape_vec((rows.len(), OBS_DIM), flat).expect("rows of OBS_DIM").into_pyarray(py)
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
    /// Built and not yet reset or stepped: the first reset starts episode 0.
    fresh: bool,
    /// The 3D view `render` draws into, and the steps drawn so far.
    view: Option<(simtwin::view::View, u64)>,
}

impl Batch {
    fn build(cfg: &Config, backend: BackendKind, adapter: AdapterKind, envs: usize, seed: u64) -> anyhow::Result<CabinetEnv> {
        anyhow::ensure!(envs > 0, "num_envs = 0: a batch needs at least one environment");
        CabinetEnv::new(cfg, backend, adapter, envs, seed)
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
}

#[pymethods]
impl Batch {
    /// `config`: a TOML file as `simtwin train --config` takes (default: the embedded one);
    /// `preset`: `released` (8 joint-position actions) or `paper` (6), overriding the file's.
    #[new]
    #[pyo3(signature = (num_envs=1, backend="cpu", adapter="hardware", config=None, preset=None, seed=0))]
    fn new(
        num_envs: usize,
        backend: &str,
        adapter: &str,
        config: Option<PathBuf>,
        preset: Option<&str>,
        seed: u64,
    ) -> PyResult<Self> {
        let mut cfg = Config::load(config.as_deref())?;
        if let Some(p) = preset {
            cfg.task.preset = self::preset(p)?;
        }
        let (backend, adapter) = (backend_kind(backend)?, adapter_kind(adapter)?);
        let mut env = Batch::build(&cfg, backend, adapter, num_envs, seed)?;
        let obs = env.reset_all()?;
        Ok(Batch { cfg, backend, adapter, envs: num_envs, env, obs, fresh: true, view: None })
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

    /// Starts a new episode in every environment. With a seed the batch is built anew on it and
    /// starts at episode 0 (the same seed gives the same episodes); without, each environment starts
    /// its next episode of the current seed (the first reset of a new batch: episode 0).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if let Some(seed) = seed {
            self.env = Batch::build(&self.cfg, self.backend, self.adapter, self.envs, seed)?;
            self.fresh = true;
        }
        self.obs = if self.fresh {
            self.env.reset_all()?
        } else {
            let next: Vec<u32> = self.env.episode.iter().map(|e| e + 1).collect();
            self.env.restart(&next)?
        };
        self.fresh = false;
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
        let acts = self.checked_actions(&actions)?;
        let out = self.env.step(&acts)?;
        self.fresh = false;
        let info = info_dict(py, &out)?;
        let StepOutput { obs, final_obs, reward, done, .. } = out;
        let result = (rows(py, &obs), reward.into_pyarray(py), done.into_pyarray(py), rows(py, &final_obs), info);
        self.obs = obs;
        Ok(result)
    }

    /// The scripted demonstration's actions for every environment at its current step, `(envs,
    /// action_dim)`: a policy to compare against, or to fill a replay buffer with.
    fn demo_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let k = self.env.action_dim();
        let a = self.env.demo_actions()?;
        Ok(Array2::from_shape_vec((self.envs, k), a).expect("envs x action_dim").into_pyarray(py))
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
        self.fresh = false;
        Ok((steps * self.envs) as f64 / t.elapsed().as_secs_f64())
    }
}

fn info_dict<'py>(py: Python<'py>, out: &StepOutput) -> PyResult<Bound<'py, PyDict>> {
    let n = out.info.len();
    let d = PyDict::new(py);
    let column = |f: &dyn Fn(usize) -> f32| Array1::from_iter((0..n).map(f)).into_pyarray(py);
    d.set_item("opening", column(&|e| out.info[e].opening))?;
    d.set_item("abstract_state", Array1::from_iter(out.info.iter().map(|i| i.abstract_state.index() as u8)).into_pyarray(py))?;
    let triple = |f: &dyn Fn(usize) -> [f32; 3]| {
        Array2::from_shape_vec((n, 3), (0..n).flat_map(f).collect()).expect("n x 3").into_pyarray(py)
    };
    d.set_item("wrench", triple(&|e| out.info[e].wrench))?;
    d.set_item("estimated_wrench", triple(&|e| out.info[e].estimated_wrench))?;
    let end = |e: usize| out.info[e].episode_end;
    d.set_item("episode_return", column(&|e| end(e).map_or(0.0, |s| s.episode_return)))?;
    d.set_item("success", Array1::from_iter((0..n).map(|e| end(e).is_some_and(|s| s.success))).into_pyarray(py))?;
    d.set_item("solver_failure", Array1::from_iter((0..n).map(|e| end(e).is_some_and(|s| s.solver_failure))).into_pyarray(py))?;
    Ok(d)
}

#[pymodule]
fn _simtwin(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Batch>()?;
    m.add("OBS_DIM", OBS_DIM)?;
    // Whether `render_mode="rerun"` can draw (the extension built with the `rerun` feature).
    m.add("HAS_RERUN", cfg!(feature = "rerun"))?;
    Ok(())
}
