//! The Twin-Net (the paper's Sec. III-C): an MLP from the last T condensed observations to the abstract
//! state, trained on the simulator's labels by the negative log-likelihood of Eq. 8,
//! L(theta) = -sum_t sum_n I(As(t), As_n) log p_theta(As_n | o(t-T+1 : t)).

use super::condensed::{window, CONDENSED_DIM, HISTORY};
use super::config::TwinNetConfig;
use super::dataset::Episode;
use crate::backend::random::{Draws, Stream};
use crate::rl::networks::Mlp;
use crate::task::abstract_state::AbstractState;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::store::ModuleRecord;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const INPUT: usize = HISTORY * CONDENSED_DIM;
pub const CLASSES: usize = 3;
const MAGIC: &[u8] = b"SIMTWIN-TWINNET-1\n";

#[derive(Module, Debug)]
pub struct TwinNet {
    pub body: Mlp,
}

impl TwinNet {
    pub fn new(cfg: &TwinNetConfig, device: &Device, seed: u64) -> TwinNet {
        TwinNet { body: Mlp::new(INPUT, &cfg.hidden, CLASSES, device, seed, 20) }
    }

    /// Log-probabilities of the classes for rows of `INPUT`.
    pub fn log_probs(&self, x: Tensor<2>) -> Tensor<2> {
        log_softmax(self.body.forward(x), 1)
    }

    /// Class probabilities for each window (rows of `INPUT`).
    pub fn probabilities(&self, windows: &[f32]) -> anyhow::Result<Vec<[f32; CLASSES]>> {
        let n = windows.len() / INPUT;
        let net = self.valid();
        let device = net.body.layers[0].weight.val().device();
        let x = Tensor::from_data(TensorData::new(windows.to_vec(), [n, INPUT]), &device);
        let p: Vec<f32> = softmax(net.body.forward(x), 1)
            .into_data()
            .try_into_vec()
            .map_err(|e| anyhow::anyhow!("reading the Twin-Net: {e:?}"))?;
        Ok(p.chunks(CLASSES).map(|c| [c[0], c[1], c[2]]).collect())
    }

    /// The most likely abstract state for one history (oldest first).
    pub fn classify(&self, history: &[[f32; CONDENSED_DIM]]) -> anyhow::Result<(AbstractState, [f32; CLASSES])> {
        let p = self.probabilities(&window(history))?[0];
        Ok((argmax(&p), p))
    }
}

fn argmax(p: &[f32; CLASSES]) -> AbstractState {
    let mut best = 0;
    for i in 1..CLASSES {
        if p[i] > p[best] {
            best = i;
        }
    }
    AbstractState::from_index(best)
}

/// Every (window, label) of the episodes: one per control step, the window ending at that step.
pub fn windows(episodes: &[Episode]) -> (Vec<f32>, Vec<AbstractState>) {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for e in episodes {
        for t in 0..e.observations.len() {
            x.extend(window(&e.observations[..=t]));
            y.push(e.labels[t]);
        }
    }
    (x, y)
}

/// One epoch's figures.
#[derive(Clone, Debug, Serialize)]
pub struct EpochRow {
    pub epoch: usize,
    pub loss: f64,
    pub train_accuracy: f64,
}

/// Trains a Twin-Net on `train` with Adam on `device` (an autodiff device); `progress` is told each
/// epoch.
pub fn train(
    cfg: &TwinNetConfig,
    train: &[Episode],
    device: &Device,
    seed: u64,
    progress: &dyn Fn(&EpochRow),
) -> anyhow::Result<(TwinNet, Vec<EpochRow>)> {
    let (x, y) = windows(train);
    let n = y.len();
    anyhow::ensure!(n > 0, "the Twin-Net's training set is empty");
    let mut counts = [0usize; CLASSES];
    y.iter().for_each(|l| counts[l.index()] += 1);
    // Inverse-frequency weights, normalised so that the mean weight over samples is one.
    let weights: [f32; CLASSES] = std::array::from_fn(|c| {
        if !cfg.balance_classes {
            1.0
        } else if counts[c] == 0 {
            0.0
        } else {
            n as f32 / (CLASSES as f32 * counts[c] as f32)
        }
    });
    let mut net = TwinNet::new(cfg, device, seed);
    let mut opt = AdamConfig::new().init();
    let mut rows = Vec::new();
    let b = cfg.batch_size.max(1);
    for epoch in 0..cfg.epochs {
        // A Fisher-Yates shuffle from Philox keyed by the epoch: the same seed gives the same batches.
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = Draws::new(seed, 1, epoch as u32, Stream::Twin);
        for i in (1..n).rev() {
            let j = (rng.next_u32() as usize) % (i + 1);
            order.swap(i, j);
        }
        let (mut loss_sum, mut correct) = (0.0f64, 0usize);
        for chunk in order.chunks(b) {
            let m = chunk.len();
            let mut xb = Vec::with_capacity(m * INPUT);
            let mut target = vec![0.0f32; m * CLASSES];
            for (r, &i) in chunk.iter().enumerate() {
                xb.extend_from_slice(&x[i * INPUT..(i + 1) * INPUT]);
                let c = y[i].index();
                target[r * CLASSES + c] = weights[c];
            }
            let xb = Tensor::from_data(TensorData::new(xb, [m, INPUT]), device);
            let tb = Tensor::from_data(TensorData::new(target, [m, CLASSES]), device);
            let logp = net.log_probs(xb);
            let loss = (logp.clone() * tb).sum().neg() / m as f32;
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = opt.step(cfg.learning_rate, net.clone(), grads);
            let lv: Vec<f32> = loss.into_data().try_into_vec().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            loss_sum += lv[0] as f64 * m as f64;
            let lp: Vec<f32> = logp.detach().into_data().try_into_vec().map_err(|e| anyhow::anyhow!("{e:?}"))?;
            for (r, &i) in chunk.iter().enumerate() {
                let row = [lp[r * CLASSES], lp[r * CLASSES + 1], lp[r * CLASSES + 2]];
                correct += (argmax(&row) == y[i]) as usize;
            }
        }
        let row = EpochRow { epoch, loss: loss_sum / n as f64, train_accuracy: correct as f64 / n as f64 };
        progress(&row);
        rows.push(row);
    }
    Ok((net, rows))
}

/// The confusion matrix on held-out episodes: `counts[true][predicted]`, and the accuracy per class
/// (the diagonal over each row's sum).
#[derive(Clone, Debug, Serialize)]
pub struct Confusion {
    pub classes: Vec<String>,
    pub counts: Vec<Vec<usize>>,
    pub per_class_accuracy: Vec<f64>,
    pub accuracy: f64,
    pub samples: usize,
}

pub fn confusion(net: &TwinNet, episodes: &[Episode]) -> anyhow::Result<Confusion> {
    let (x, y) = windows(episodes);
    let mut counts = vec![vec![0usize; CLASSES]; CLASSES];
    // In slices, so that a large held-out set never builds one huge tensor.
    let rows = 8192;
    for (k, chunk) in x.chunks(rows * INPUT).enumerate() {
        for (r, p) in net.probabilities(chunk)?.iter().enumerate() {
            counts[y[k * rows + r].index()][argmax(p).index()] += 1;
        }
    }
    let per_class_accuracy = counts
        .iter()
        .enumerate()
        .map(|(c, row)| {
            let total: usize = row.iter().sum();
            if total == 0 {
                f64::NAN
            } else {
                row[c] as f64 / total as f64
            }
        })
        .collect();
    let diagonal: usize = (0..CLASSES).map(|c| counts[c][c]).sum();
    Ok(Confusion {
        classes: AbstractState::ALL.iter().map(|s| s.name().to_string()).collect(),
        counts,
        per_class_accuracy,
        accuracy: diagonal as f64 / y.len().max(1) as f64,
        samples: y.len(),
    })
}

impl Confusion {
    pub fn csv(&self) -> String {
        let mut s = format!("true\\predicted,{},accuracy\n", self.classes.join(","));
        for (c, row) in self.counts.iter().enumerate() {
            let cells: Vec<String> = row.iter().map(|v| v.to_string()).collect();
            s += &format!("{},{},{:.4}\n", self.classes[c], cells.join(","), self.per_class_accuracy[c]);
        }
        s
    }

    /// Rows normalised to fractions, as a heatmap.
    pub fn save_png(&self, path: &Path, title: &str) -> anyhow::Result<()> {
        let values: Vec<Vec<f64>> = self
            .counts
            .iter()
            .map(|row| {
                let total = row.iter().sum::<usize>().max(1) as f64;
                row.iter().map(|&v| v as f64 / total).collect()
            })
            .collect();
        let mut h = crate::io::plot::Heatmap::new(title, "predicted", "true (simulator)", values);
        h.col_labels = self.classes.clone();
        h.row_labels = self.classes.clone();
        h.save_png(path)
    }
}

/// What is stored beside the weights, so that a file says how it was made.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TwinNetInfo {
    pub config: TwinNetConfig,
    pub history: usize,
    pub condensed_dim: usize,
    pub seed: u64,
    pub train_samples: usize,
}

/// Writes `twin_net.bin` atomically: a magic line, the JSON info, the burn record.
pub fn save(path: &Path, net: &TwinNet, info: &TwinNetInfo) -> anyhow::Result<()> {
    let record = net.clone().into_record().into_bytes().map_err(|e| anyhow::anyhow!("{e}"))?.to_vec();
    let header = serde_json::to_vec(info)?;
    let mut out = MAGIC.to_vec();
    out.extend((header.len() as u64).to_le_bytes());
    out.extend(header);
    out.extend(record);
    crate::io::write_atomic(path, &out)
}

/// Loads a Twin-Net for inference on `device`. Errors name the file and what to do.
pub fn load(path: &Path, device: &Device) -> anyhow::Result<(TwinNet, TwinNetInfo)> {
    let data = std::fs::read(path).map_err(|e| {
        anyhow::anyhow!("{}: cannot read the Twin-Net ({e}); train one with `simtwin twin train`", path.display())
    })?;
    let bad = |what: &str| {
        anyhow::anyhow!("{}: {what}; not a Twin-Net file of this version (retrain with `simtwin twin train`)", path.display())
    };
    let rest = data.strip_prefix(MAGIC).ok_or_else(|| bad("wrong magic"))?;
    let len = u64::from_le_bytes(rest.get(..8).ok_or_else(|| bad("truncated"))?.try_into().unwrap()) as usize;
    let header = rest.get(8..8 + len).ok_or_else(|| bad("truncated header"))?;
    let info: TwinNetInfo = serde_json::from_slice(header).map_err(|e| bad(&format!("header: {e}")))?;
    anyhow::ensure!(
        info.history == HISTORY && info.condensed_dim == CONDENSED_DIM,
        "{}: made for T = {} x {} inputs, this build uses {HISTORY} x {CONDENSED_DIM}; retrain it",
        path.display(),
        info.history,
        info.condensed_dim
    );
    let record =
        ModuleRecord::from_bytes(Bytes::from_bytes_vec(rest[8 + len..].to_vec())).map_err(|e| bad(&format!("weights: {e}")))?;
    let net = TwinNet::new(&info.config, device, info.seed).load_record(record);
    Ok((net, info))
}
