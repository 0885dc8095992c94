//! The networks of SAC: a tanh-squashed Gaussian actor and twin Q critics, plain ReLU MLPs.

use crate::backend::random::{Draws, Stream};
use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation::{relu, softplus, tanh};
use burn::tensor::{Device, Tensor, TensorData};

/// Linear layers with ReLU between them (none after the last), optionally each hidden layer normalised
/// (zero mean, unit variance over its units, no learned scale) before its ReLU.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub layer_norm: bool,
}

impl Mlp {
    /// Weights and biases uniform in +-1/sqrt(fan_in) (PyTorch's default for linear layers), drawn from
    /// Philox keyed by (seed, network, layer): burn's own initialisers share one generator across
    /// threads, so two networks built at once would not get reproducible weights from them.
    pub fn new(input: usize, hidden: &[usize], output: usize, device: &Device, seed: u64, network: u32) -> Mlp {
        let mut widths = vec![input];
        widths.extend_from_slice(hidden);
        widths.push(output);
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let (fan_in, fan_out) = (w[0], w[1]);
                let bound = 1.0 / (fan_in as f32).sqrt();
                let mut rng = Draws::new(seed, network, i as u32, Stream::Init);
                let mut draw = |n: usize| (0..n).map(|_| bound * (2.0 * rng.uniform() - 1.0)).collect::<Vec<f32>>();
                let weight = Tensor::<2>::from_data(TensorData::new(draw(fan_in * fan_out), [fan_in, fan_out]), device);
                let bias = Tensor::<1>::from_data(TensorData::new(draw(fan_out), [fan_out]), device);
                Linear { weight: Param::from_tensor(weight), bias: Some(Param::from_tensor(bias)) }
            })
            .collect();
        Mlp { layers, layer_norm: false }
    }

    /// The same network with its hidden layers normalised (see [`Mlp`]).
    pub fn with_layer_norm(self, on: bool) -> Mlp {
        Mlp { layer_norm: on, ..self }
    }

    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                if self.layer_norm {
                    let centred = x.clone() - x.mean_dim(1);
                    let var = centred.clone().powi_scalar(2).mean_dim(1);
                    x = centred / (var + 1e-5).sqrt();
                }
                x = relu(x);
            }
        }
        x
    }

    /// Polyak averaging toward `online`: every parameter becomes tau * online + (1 - tau) * self. The
    /// parameters keep their identities (the optimiser and the checkpoints key on them). Computed
    /// outside autodiff (the result needs no gradient), which records nothing.
    pub fn soft_update(self, online: &Mlp, tau: f64) -> Mlp {
        let blend = |target: Param<Tensor<2>>, online: &Param<Tensor<2>>| {
            Param::initialized(target.id, (online.val().inner() * tau + target.val().inner() * (1.0 - tau)).autodiff())
        };
        let blend1 = |target: Param<Tensor<1>>, online: &Param<Tensor<1>>| {
            Param::initialized(target.id, (online.val().inner() * tau + target.val().inner() * (1.0 - tau)).autodiff())
        };
        let layers = self
            .layers
            .into_iter()
            .zip(&online.layers)
            .map(|(t, o)| Linear {
                weight: blend(t.weight, &o.weight),
                bias: match (t.bias, &o.bias) {
                    (Some(tb), Some(ob)) => Some(blend1(tb, ob)),
                    (b, _) => b,
                },
            })
            .collect();
        Mlp { layers, layer_norm: self.layer_norm }
    }
}

/// What the actor gives for a batch of observations.
pub struct ActorSample {
    /// The squashed action in [-1, 1], `[batch, action_dim]`.
    pub action: Tensor<2>,
    /// log pi(action | obs), `[batch, 1]`, with the tanh change of variables.
    pub log_prob: Tensor<2>,
    /// tanh(mean): the deterministic action used in evaluation.
    pub mean_action: Tensor<2>,
}

#[derive(Module, Debug)]
pub struct Actor {
    pub body: Mlp,
    pub action_dim: usize,
    pub log_std_min: f64,
    pub log_std_max: f64,
}

impl Actor {
    pub fn new(obs_dim: usize, action_dim: usize, hidden: &[usize], log_std: (f64, f64), device: &Device, seed: u64) -> Actor {
        Actor {
            body: Mlp::new(obs_dim, hidden, 2 * action_dim, device, seed, 0),
            action_dim,
            log_std_min: log_std.0,
            log_std_max: log_std.1,
        }
    }

    /// The Gaussian's mean and log standard deviation before the squash.
    pub fn distribution(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let out = self.body.forward(obs);
        let [batch, _] = out.dims();
        let mean = out.clone().slice([0..batch, 0..self.action_dim]);
        let raw = out.slice([0..batch, self.action_dim..2 * self.action_dim]);
        // A smooth squash of the raw output into [log_std_min, log_std_max], as CleanRL does: clamping
        // instead would stop the gradient at the bounds.
        let log_std = (tanh(raw) + 1.0) * (0.5 * (self.log_std_max - self.log_std_min)) + self.log_std_min;
        (mean, log_std)
    }

    /// A reparameterised sample: `noise` is standard normal, `[batch, action_dim]`.
    pub fn sample(&self, obs: Tensor<2>, noise: Tensor<2>) -> ActorSample {
        let (mean, log_std) = self.distribution(obs);
        let pre = mean.clone() + log_std.clone().exp() * noise.clone();
        let action = tanh(pre.clone());
        // log N(pre; mean, std) = -noise^2/2 - log_std - log(2 pi)/2, then the tanh Jacobian:
        // log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|.
        let gauss = noise.powi_scalar(2) * (-0.5) - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let jacobian = (pre.clone().neg() - softplus(pre * (-2.0), 1.0) + std::f64::consts::LN_2) * 2.0;
        let log_prob = (gauss - jacobian).sum_dim(1);
        ActorSample { action, log_prob, mean_action: tanh(mean) }
    }

    /// Polyak averaging of the actor's parameters toward `online` (see [`Mlp::soft_update`]).
    pub fn soft_update(self, online: &Actor, tau: f64) -> Actor {
        Actor { body: self.body.soft_update(&online.body, tau), ..self }
    }
}

/// Two independent Q networks on (observation, action); the minimum of the two fights overestimation.
/// With `layer_norm` their hidden layers are normalised, which bounds how far Q can extrapolate to
/// actions the data never showed (Ball et al. 2023, RLPD, for learning beside demonstration data).
#[derive(Module, Debug)]
pub struct TwinCritic {
    pub q1: Mlp,
    pub q2: Mlp,
}

impl TwinCritic {
    /// `network` numbers this pair's first network for the initialisation draws.
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        layer_norm: bool,
        device: &Device,
        seed: u64,
        network: u32,
    ) -> TwinCritic {
        TwinCritic {
            q1: Mlp::new(obs_dim + action_dim, hidden, 1, device, seed, network).with_layer_norm(layer_norm),
            q2: Mlp::new(obs_dim + action_dim, hidden, 1, device, seed, network + 1).with_layer_norm(layer_norm),
        }
    }

    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let x = Tensor::cat(vec![obs, action], 1);
        (self.q1.forward(x.clone()), self.q2.forward(x))
    }

    pub fn soft_update(self, online: &TwinCritic, tau: f64) -> TwinCritic {
        TwinCritic { q1: self.q1.soft_update(&online.q1, tau), q2: self.q2.soft_update(&online.q2, tau) }
    }
}
