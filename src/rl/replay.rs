//! Replay with a permanent demonstration part: the scripted demonstration's transitions are written
//! once, before training, and never evicted; the agent's own transitions go into a ring buffer beside
//! them. Both live as tensors on the learner's device (on a GPU backend: on the GPU), so a batch is
//! two `select`s, not an upload.
//!
//! A transition carries its own discount (gamma^m for an m-step return), so one-step and n-step
//! targets share the same update: y = return + discount * V(next_obs).

use crate::backend::random::{Draws, Stream};
use burn::tensor::{Device, Int, Tensor, TensorData};
use std::collections::VecDeque;

/// A host-side transition (already n-step folded).
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    /// Sum of gamma^k r_{t+k} over the m steps folded in.
    pub ret: f32,
    pub next_obs: Vec<f32>,
    /// gamma^m.
    pub discount: f32,
}

/// Floats per stored row: obs | action | ret | next_obs | discount (the replay's and the checkpoint's).
pub fn row_width(obs_dim: usize, action_dim: usize) -> usize {
    2 * obs_dim + action_dim + 2
}

/// Transitions as rows of [`row_width`] floats.
pub fn pack(ts: &[Transition], obs_dim: usize, action_dim: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(ts.len() * row_width(obs_dim, action_dim));
    for t in ts {
        assert!(t.obs.len() == obs_dim && t.next_obs.len() == obs_dim && t.action.len() == action_dim);
        v.extend_from_slice(&t.obs);
        v.extend_from_slice(&t.action);
        v.push(t.ret);
        v.extend_from_slice(&t.next_obs);
        v.push(t.discount);
    }
    v
}

/// The inverse of [`pack`].
pub fn unpack(v: &[f32], obs_dim: usize, action_dim: usize) -> Vec<Transition> {
    let (o, a, w) = (obs_dim, action_dim, row_width(obs_dim, action_dim));
    v.chunks(w)
        .map(|r| Transition {
            obs: r[..o].to_vec(),
            action: r[o..o + a].to_vec(),
            ret: r[o + a],
            next_obs: r[o + a + 1..2 * o + a + 1].to_vec(),
            discount: r[w - 1],
        })
        .collect()
}

/// A batch on the device; `demo` marks rows drawn from the demonstration part.
pub struct Batch {
    pub obs: Tensor<2>,
    pub action: Tensor<2>,
    pub ret: Tensor<2>,
    pub next_obs: Tensor<2>,
    pub discount: Tensor<2>,
    pub demo: Tensor<2>,
}

/// One part of the replay: rows `[capacity, width]` of obs | action | ret | next_obs | discount.
struct Part {
    rows: Option<Tensor<2>>,
    capacity: usize,
    len: usize,
    head: usize,
}

impl Part {
    fn new(capacity: usize) -> Part {
        Part { rows: None, capacity, len: 0, head: 0 }
    }
}

pub struct Replay {
    device: Device,
    obs_dim: usize,
    action_dim: usize,
    demo: Part,
    agent: Part,
    /// Share of each batch from the demonstration part; `None`: uniform over all stored transitions.
    demo_fraction: Option<f64>,
    seed: u64,
}

impl Replay {
    pub fn new(
        device: &Device,
        obs_dim: usize,
        action_dim: usize,
        capacity: usize,
        demo_fraction: Option<f64>,
        seed: u64,
    ) -> Replay {
        Replay {
            device: device.clone(),
            obs_dim,
            action_dim,
            demo: Part::new(0),
            agent: Part::new(capacity),
            demo_fraction,
            seed,
        }
    }

    fn width(&self) -> usize {
        row_width(self.obs_dim, self.action_dim)
    }

    fn pack(&self, ts: &[Transition]) -> Vec<f32> {
        pack(ts, self.obs_dim, self.action_dim)
    }

    fn unpack(&self, v: &[f32]) -> Vec<Transition> {
        unpack(v, self.obs_dim, self.action_dim)
    }

    /// The demonstration part, written once; replaces any earlier one.
    pub fn set_demonstrations(&mut self, ts: &[Transition]) {
        let w = self.width();
        self.demo = Part::new(ts.len());
        if !ts.is_empty() {
            self.demo.rows = Some(Tensor::from_data(TensorData::new(self.pack(ts), [ts.len(), w]), &self.device));
            self.demo.len = ts.len();
        }
    }

    /// Appends agent transitions, overwriting the oldest agent transitions once full. The
    /// demonstration part is never touched.
    pub fn push(&mut self, ts: &[Transition]) {
        // Only the newest `cap` rows can survive a push larger than the ring.
        let ts = &ts[ts.len().saturating_sub(self.agent.capacity)..];
        if ts.is_empty() {
            return;
        }
        let rows = Tensor::from_data(TensorData::new(self.pack(ts), [ts.len(), self.width()]), &self.device);
        self.push_rows(rows);
    }

    /// As [`Replay::push`], with transitions already packed into rows ([`row_width`]) on the device (the
    /// device-resident loop's n-step folding): nothing crosses to the host.
    pub fn push_rows(&mut self, rows: Tensor<2>) {
        let [count, w] = rows.dims();
        assert_eq!(w, self.width(), "replay rows of {w} floats; the replay stores {}", self.width());
        let cap = self.agent.capacity;
        let rows = match count > cap {
            true => rows.slice([count - cap..count, 0..w]),
            false => rows,
        }
        .autodiff();
        let count = count.min(cap);
        if count == 0 {
            return;
        }
        let ring = self.agent.rows.take().unwrap_or_else(|| Tensor::zeros([cap, w], &self.device));
        let first = (cap - self.agent.head).min(count);
        let mut ring = ring.slice_assign([self.agent.head..self.agent.head + first, 0..w], rows.clone().slice([0..first, 0..w]));
        if first < count {
            ring = ring.slice_assign([0..count - first, 0..w], rows.slice([first..count, 0..w]));
        }
        self.agent.rows = Some(ring);
        self.agent.head = (self.agent.head + count) % cap;
        self.agent.len = (self.agent.len + count).min(cap);
    }

    pub fn demo_len(&self) -> usize {
        self.demo.len
    }

    pub fn agent_len(&self) -> usize {
        self.agent.len
    }

    pub fn len(&self) -> usize {
        self.demo.len + self.agent.len
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The row indices of batch `draw` (counter-based: the same draw number gives the same batch, so a
    /// resumed run samples what the uninterrupted one would): `(demo rows, agent rows)`.
    pub fn indices(&self, batch: usize, draw: u64) -> (Vec<i64>, Vec<i64>) {
        let mut rng = Draws::new(self.seed, (draw >> 32) as u32, draw as u32, Stream::Replay);
        let pick = |rng: &mut Draws, n: usize| ((rng.uniform() as f64 * n as f64) as usize).min(n - 1) as i64;
        let (d, a) = (self.demo.len, self.agent.len);
        let (mut demo, mut agent) = (Vec::new(), Vec::new());
        match self.demo_fraction {
            Some(f) if d > 0 && a > 0 => {
                let from_demo = (f * batch as f64).round() as usize;
                demo.extend((0..from_demo).map(|_| pick(&mut rng, d)));
                agent.extend((from_demo..batch).map(|_| pick(&mut rng, a)));
            }
            _ => {
                for _ in 0..batch {
                    let i = pick(&mut rng, d + a);
                    if (i as usize) < d {
                        demo.push(i);
                    } else {
                        agent.push(i - d as i64);
                    }
                }
            }
        }
        (demo, agent)
    }

    /// Batch number `draw` of `batch` transitions, demonstration rows first.
    pub fn sample(&self, batch: usize, draw: u64) -> Batch {
        assert!(!self.is_empty(), "sampling from an empty replay");
        let (demo_idx, agent_idx) = self.indices(batch, draw);
        let select = |part: &Part, idx: &[i64]| -> Option<Tensor<2>> {
            if idx.is_empty() {
                return None;
            }
            let idx = Tensor::<1, Int>::from_data(TensorData::new(idx.to_vec(), [idx.len()]), &self.device);
            Some(part.rows.clone().expect("a part with rows").select(0, idx))
        };
        let parts: Vec<Tensor<2>> =
            [select(&self.demo, &demo_idx), select(&self.agent, &agent_idx)].into_iter().flatten().collect();
        let rows = if parts.len() == 1 { parts.into_iter().next().unwrap() } else { Tensor::cat(parts, 0) };
        let mut mask = vec![0.0f32; batch];
        mask[..demo_idx.len()].fill(1.0);
        self.batch_of(rows, Tensor::from_data(TensorData::new(mask, [batch, 1]), &self.device))
    }

    /// A batch of `batch` transitions drawn on the device (burn's generator on the learner's device, not
    /// the counter-based draws of [`Replay::sample`]: a resumed run does not repeat them), demonstration
    /// rows first. The split between the parts is the configured share, or where there is none the
    /// parts' shares of what is stored (stratified rather than uniform over all rows: the same
    /// expectation, and no gather across two tensors).
    pub fn sample_on_device(&self, batch: usize) -> Batch {
        use burn::tensor::Distribution;
        assert!(!self.is_empty(), "sampling from an empty replay");
        let (d, a) = (self.demo.len, self.agent.len);
        let from_demo = match (d, a) {
            (_, 0) => batch,
            (0, _) => 0,
            _ => match self.demo_fraction {
                Some(f) => (f * batch as f64).round() as usize,
                None => (batch as f64 * d as f64 / (d + a) as f64).round() as usize,
            },
        };
        let pick = |part: &Part, count: usize| -> Option<Tensor<2>> {
            (count > 0).then(|| {
                let idx = Tensor::<1, Int>::random([count], Distribution::Uniform(0.0, part.len as f64), &self.device)
                    .clamp(0, part.len as i64 - 1);
                part.rows.clone().expect("a part with rows").slice([0..part.len, 0..self.width()]).select(0, idx)
            })
        };
        let parts: Vec<Tensor<2>> =
            [pick(&self.demo, from_demo), pick(&self.agent, batch - from_demo)].into_iter().flatten().collect();
        let rows = if parts.len() == 1 { parts.into_iter().next().unwrap() } else { Tensor::cat(parts, 0) };
        let marks: Vec<Tensor<2>> = [(from_demo, 1.0), (batch - from_demo, 0.0)]
            .into_iter()
            .filter(|(count, _)| *count > 0)
            .map(|(count, value)| Tensor::<2>::full([count, 1], value, &self.device))
            .collect();
        self.batch_of(rows, Tensor::cat(marks, 0))
    }

    /// The columns of sampled rows as a [`Batch`].
    fn batch_of(&self, rows: Tensor<2>, demo: Tensor<2>) -> Batch {
        let [batch, _] = rows.dims();
        let (o, a, w) = (self.obs_dim, self.action_dim, self.width());
        let col = |from: usize, to: usize| rows.clone().slice([0..batch, from..to]);
        Batch {
            obs: col(0, o),
            action: col(o, o + a),
            ret: col(o + a, o + a + 1),
            next_obs: col(o + a + 1, 2 * o + a + 1),
            discount: col(w - 1, w),
            demo,
        }
    }

    /// Everything stored, for a checkpoint: (demonstration part, agent part in ring order, ring head).
    pub fn snapshot(&self) -> anyhow::Result<(Vec<Transition>, Vec<Transition>, usize)> {
        let read = |part: &Part| -> anyhow::Result<Vec<Transition>> {
            match &part.rows {
                None => Ok(Vec::new()),
                Some(rows) => {
                    let v: Vec<f32> = rows
                        .clone()
                        .slice([0..part.len, 0..self.width()])
                        .into_data()
                        .try_into_vec()
                        .map_err(|e| anyhow::anyhow!("reading the replay from the device: {e:?}"))?;
                    Ok(self.unpack(&v))
                }
            }
        };
        Ok((read(&self.demo)?, read(&self.agent)?, self.agent.head))
    }

    /// Restores a snapshot taken with [`Replay::snapshot`] (same capacity).
    pub fn restore(&mut self, demo: &[Transition], agent: &[Transition], head: usize) -> anyhow::Result<()> {
        anyhow::ensure!(
            agent.len() <= self.agent.capacity && head < self.agent.capacity.max(1),
            "the checkpoint's replay ({} transitions, head {head}) does not fit a capacity of {}",
            agent.len(),
            self.agent.capacity
        );
        self.set_demonstrations(demo);
        self.agent = Part::new(self.agent.capacity);
        self.push(agent);
        self.agent.head = head;
        Ok(())
    }
}

/// Folds one-step transitions into n-step ones per environment. An episode boundary (an automatic
/// reset) has no next observation for its last step, so that step is dropped and the steps still
/// waiting bootstrap from the last observation of the episode with a shorter horizon.
pub struct NStep {
    n: usize,
    gamma: f32,
    windows: Vec<VecDeque<(Vec<f32>, Vec<f32>, f32)>>,
}

impl NStep {
    pub fn new(envs: usize, n: usize, gamma: f64) -> NStep {
        NStep { n, gamma: gamma as f32, windows: vec![VecDeque::new(); envs] }
    }

    fn fold(&self, window: &VecDeque<(Vec<f32>, Vec<f32>, f32)>, from: usize, next_obs: &[f32]) -> Transition {
        let (mut ret, mut discount) = (0.0f32, 1.0f32);
        for (_, _, r) in window.iter().skip(from) {
            ret += discount * r;
            discount *= self.gamma;
        }
        let (obs, action, _) = &window[from];
        Transition { obs: obs.clone(), action: action.clone(), ret, next_obs: next_obs.to_vec(), discount }
    }

    /// One step of environment `env`: `obs` acted on with `action`, `reward` received, then `next_obs`
    /// (the next episode's first observation when `episode_ended`). Returns the transitions completed.
    pub fn step(
        &mut self,
        env: usize,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        episode_ended: bool,
    ) -> Vec<Transition> {
        let mut out = Vec::new();
        if episode_ended {
            // The last step's successor is not observed; flush the rest from `obs`, the episode's last.
            let window = std::mem::take(&mut self.windows[env]);
            for from in 0..window.len() {
                out.push(self.fold(&window, from, obs));
            }
            return out;
        }
        self.windows[env].push_back((obs.to_vec(), action.to_vec(), reward));
        if self.windows[env].len() == self.n {
            out.push(self.fold(&self.windows[env], 0, next_obs));
            self.windows[env].pop_front();
        }
        out
    }

    /// Forgets partial windows (a run resumed from a checkpoint restarts its episodes).
    pub fn clear(&mut self) {
        self.windows.iter_mut().for_each(|w| w.clear());
    }
}

/// One control step of every environment, as tensors on the learner's device (`[envs, _]`).
#[derive(Clone)]
pub struct StepTensors {
    /// The observation acted on.
    pub obs: Tensor<2>,
    pub action: Tensor<2>,
    /// The reward received, already scaled.
    pub reward: Tensor<2>,
    /// 1 where the step ended the episode, else 0.
    pub done: Tensor<2>,
    /// The observation after the step: where it ended the episode, the one that ended it.
    pub successor: Tensor<2>,
}

/// The n-step fold as tensor operations over all environments at once (the device-resident loop's;
/// [`NStep`] is the host's). Once n steps are held, every step completes exactly one transition per
/// environment, that of the oldest step held: its return sums the rewards up to the first episode end
/// in the window (inclusive) or n rewards, and it bootstraps from the observation after the last step
/// summed. At an episode end that is the observation that ended the episode, which the host's fold is
/// not given; it drops the episode's last step instead.
pub struct TensorNStep {
    n: usize,
    gamma: f32,
    window: VecDeque<StepTensors>,
}

impl TensorNStep {
    pub fn new(n: usize, gamma: f64) -> TensorNStep {
        assert!(n >= 1, "an n-step return needs n >= 1");
        TensorNStep { n, gamma: gamma as f32, window: VecDeque::new() }
    }

    /// Adds one step; returns the completed transitions as replay rows ([`row_width`]), one per
    /// environment, once the window is full.
    pub fn step(&mut self, s: StepTensors) -> Option<Tensor<2>> {
        self.window.push_back(s);
        if self.window.len() < self.n {
            return None;
        }
        let first = self.window.pop_front().expect("a full window");
        let later = self.window.iter();
        let mut alive = first.done.ones_like();
        let (mut ret, mut next, mut discount) =
            (first.reward.zeros_like(), first.successor.zeros_like(), first.done.zeros_like());
        let mut g = 1.0f32;
        for (j, s) in std::iter::once(&first).chain(later).enumerate() {
            ret = ret + alive.clone() * s.reward.clone() * g;
            g *= self.gamma;
            // The transition ends here where the episode did, or at the window's last step.
            let ends = match j + 1 == self.n {
                true => alive.clone(),
                false => alive.clone() * s.done.clone(),
            };
            next = next + s.successor.clone() * ends.clone();
            discount = discount + ends * g;
            alive = alive * (s.done.clone().neg() + 1.0);
        }
        Some(Tensor::cat(vec![first.obs, first.action, ret, next, discount], 1))
    }

    /// Forgets the steps held.
    pub fn clear(&mut self) {
        self.window.clear();
    }
}
