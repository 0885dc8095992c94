//! `simtwin twin train` as a library call: the dataset on the batched simulator (a training set and a
//! held-out set of other episodes, from another seed), the Twin-Net trained on the simulator's device,
//! its confusion matrix on the held-out episodes, and every file in the run folder.

use super::config::TwinConfig;
use super::dataset::{class_counts, generate, BatchPolicy, Episode};
use super::net::{self, Confusion, EpochRow, TwinNetInfo};
use crate::backend::{AdapterKind, BackendKind};
use crate::physics::ModelConfig;
use crate::task::CabinetEnv;
use crate::task::TaskConfig;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::Path;

pub const NET_FILE: &str = "twin_net.bin";

#[derive(Clone, Debug, Serialize)]
pub struct TwinOutcome {
    pub device: String,
    pub envs: usize,
    pub train_episodes: usize,
    pub heldout_episodes: usize,
    pub train_samples: usize,
    /// Samples per class (not grasping, grasping, pulling back).
    pub train_class_counts: [usize; 3],
    pub heldout: Confusion,
    pub per_class_accuracy: Vec<f64>,
    /// What the net keys on: the held-out accuracy per class with one input group held at its mean.
    pub input_ablation: Vec<Ablation>,
    pub wall_time_s: f64,
    pub seed: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Ablation {
    pub input: String,
    pub per_class_accuracy: Vec<f64>,
}

/// The condensed observation's inputs, by group (indices into it).
pub const INPUT_GROUPS: [(&str, &[usize]); 4] =
    [("force", &[0, 1, 2]), ("end-effector velocity", &[3, 4, 5]), ("gripper opening", &[6]), ("gripper command", &[7])];

/// Held-out accuracy per class with each input group replaced by its mean over the held-out set: an
/// input whose loss costs a class much carries that class.
pub fn ablate(net: &net::TwinNet, heldout: &[Episode]) -> anyhow::Result<Vec<Ablation>> {
    let n = heldout.iter().map(|e| e.observations.len()).sum::<usize>().max(1) as f32;
    let mut mean = [0.0f32; super::condensed::CONDENSED_DIM];
    for o in heldout.iter().flat_map(|e| &e.observations) {
        for (m, v) in mean.iter_mut().zip(o) {
            *m += v / n;
        }
    }
    INPUT_GROUPS
        .iter()
        .map(|(name, idx)| {
            let mut eps = heldout.to_vec();
            for o in eps.iter_mut().flat_map(|e| e.observations.iter_mut()) {
                for &i in idx.iter() {
                    o[i] = mean[i];
                }
            }
            Ok(Ablation { input: name.to_string(), per_class_accuracy: net::confusion(net, &eps)?.per_class_accuracy })
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn dataset(
    model: &ModelConfig,
    task: &TaskConfig,
    twin: &TwinConfig,
    backend: BackendKind,
    adapter: AdapterKind,
    episodes: usize,
    seed: u64,
    policy: Option<&mut BatchPolicy>,
    what: &str,
) -> anyhow::Result<(Vec<Episode>, CabinetEnv)> {
    let c = &twin.dataset;
    let mut env = CabinetEnv::new(model, task, backend, adapter, c.envs, seed)?;
    let bar = ProgressBar::new((episodes * task.episode_steps) as u64);
    bar.set_style(ProgressStyle::with_template(&format!("{what} {{bar:40}} {{pos}}/{{len}} steps ({} envs)", c.envs)).unwrap());
    let eps = generate(&mut env, c, episodes, seed, policy, &|n| bar.set_position(n))?;
    bar.finish_and_clear();
    Ok((eps, env))
}

/// Generates, trains, evaluates and writes `twin_net.bin`, `twin_train.csv`, `twin_confusion.csv`,
/// `twin_confusion.png` and `twin_eval.json` into `out`. `policy` (a trained SAC actor) joins the
/// demonstration in the dataset when given. The episodes are `task`'s on `model`; the dataset and the
/// net are `twin`'s.
#[allow(clippy::too_many_arguments)]
pub fn train_twin(
    model: &ModelConfig,
    task: &TaskConfig,
    twin: &TwinConfig,
    backend: BackendKind,
    adapter: AdapterKind,
    seed: u64,
    mut policy: Option<&mut BatchPolicy>,
    out: &Path,
) -> anyhow::Result<TwinOutcome> {
    let t0 = std::time::Instant::now();
    let c = &twin.dataset;
    let (train_set, env) = dataset(model, task, twin, backend, adapter, c.episodes, seed, policy.as_deref_mut(), "twin dataset")?;
    let heldout_episodes = c.episodes.div_ceil(4);
    let (heldout, _) = dataset(
        model,
        task,
        twin,
        backend,
        adapter,
        heldout_episodes,
        seed.wrapping_add(1_000_003),
        policy,
        "held-out episodes",
    )?;
    let (device, device_name) = crate::rl::device::learner_device(&env)?;
    let bar = ProgressBar::new(twin.net.epochs as u64);
    bar.set_style(ProgressStyle::with_template("twin-net {bar:40} {pos}/{len} epochs, {msg}").unwrap());
    let (trained, rows) = net::train(&twin.net, &train_set, &device, seed, &|r: &EpochRow| {
        bar.set_message(format!("loss {:.4}, train accuracy {:.3}", r.loss, r.train_accuracy));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let confusion = net::confusion(&trained, &heldout)?;
    let input_ablation = ablate(&trained, &heldout)?;
    let train_samples = train_set.iter().map(|e| e.labels.len()).sum();
    let info = TwinNetInfo {
        config: twin.net.clone(),
        history: super::condensed::HISTORY,
        condensed_dim: super::condensed::CONDENSED_DIM,
        seed,
        train_samples,
    };
    net::save(&out.join(NET_FILE), &trained, &info)?;
    let mut csv = String::from("epoch,loss,train_accuracy\n");
    for r in &rows {
        csv += &format!("{},{:.6},{:.5}\n", r.epoch, r.loss, r.train_accuracy);
    }
    crate::io::write_atomic(&out.join("twin_train.csv"), csv.as_bytes())?;
    write_confusion(out, &confusion, "Twin-Net on held-out randomised episodes")?;
    let outcome = TwinOutcome {
        device: device_name,
        envs: c.envs,
        train_episodes: train_set.len(),
        heldout_episodes: heldout.len(),
        train_samples,
        train_class_counts: class_counts(&train_set),
        per_class_accuracy: confusion.per_class_accuracy.clone(),
        input_ablation,
        heldout: confusion,
        wall_time_s: t0.elapsed().as_secs_f64(),
        seed,
    };
    crate::io::write_atomic(&out.join("twin_eval.json"), serde_json::to_string_pretty(&outcome)?.as_bytes())?;
    Ok(outcome)
}

pub fn write_confusion(out: &Path, c: &Confusion, title: &str) -> anyhow::Result<()> {
    crate::io::write_atomic(&out.join("twin_confusion.csv"), c.csv().as_bytes())?;
    c.save_png(&out.join("twin_confusion.png"), title)
}

/// The Twin-Net file of `path`: the file itself, or `twin_net.bin` in a run folder or in its `twin/`.
pub fn find_net(path: &Path) -> anyhow::Result<std::path::PathBuf> {
    for p in [path.to_path_buf(), path.join(NET_FILE), path.join("twin").join(NET_FILE)] {
        if p.is_file() {
            return Ok(p);
        }
    }
    anyhow::bail!(
        "{}: no Twin-Net there (looked for the file, {NET_FILE} and twin/{NET_FILE}); make one with `simtwin twin train --out DIR`",
        path.display()
    )
}
