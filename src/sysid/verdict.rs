//! What the diagnosis may honestly say about the final model's held-out residuals. Three outcomes: the
//! model explains the data to within their noise; effects were named, and what remains is stated per
//! channel; or no candidate explains a residual that is clearly above the noise. Which one holds is a
//! test against the noise, not a threshold on the search's gains: a channel is "within noise" only
//! where its held-out mean squared residual, in units of the noise (and of the replay's own spread),
//! is no larger than pure white noise of that level would give with probability [`FALSE_ALARM`] over
//! all channels together.

use super::replay::{Replay, Signals};
use super::segments::Phase;

/// The chance, over all channels of one recording, that pure noise is reported as above the noise.
pub const FALSE_ALARM: f64 = 0.01;

/// The held-out residual of one channel.
#[derive(Clone, Debug)]
pub struct ChannelRest {
    pub channel: usize,
    /// Held-out RMS residual, in the channel's units, and the channel's noise.
    pub rms: f64,
    pub noise: f64,
    /// sqrt of the held-out mean squared residual in units of the noise and the replay's spread
    /// together, and the largest value pure noise reaches at [`FALSE_ALARM`].
    pub ratio: f64,
    pub bound: f64,
    pub above: bool,
    /// `ratio` over the held-out samples of each phase that has some.
    pub by_phase: Vec<(Phase, f64)>,
    /// The one-second window (all samples) where the residual is largest, and its ratio there.
    pub worst_window: (f64, f64, f64),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// No effect named, and every channel within the noise.
    WithinNoise,
    /// Effects named; [`Verdict::remaining`] says what is left above the noise (maybe nothing).
    EffectsNamed,
    /// No effect named, and some channel clearly above the noise.
    Unexplained,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::WithinNoise => "within_noise",
            Outcome::EffectsNamed => "effects_named",
            Outcome::Unexplained => "unexplained",
        }
    }
}

#[derive(Clone, Debug)]
pub struct Verdict {
    pub outcome: Outcome,
    /// Every channel, the largest residual first.
    pub channels: Vec<ChannelRest>,
}

impl Verdict {
    /// The channels above the noise, the largest first.
    pub fn remaining(&self) -> impl Iterator<Item = &ChannelRest> {
        self.channels.iter().filter(|c| c.above)
    }
}

/// The final model's verdict. `predicted`: its prediction; `spread`: its replay spread (a variance per
/// sample and channel) where measured; `held`: the held-out samples; `phases`: each sample's phase;
/// `named`: how many effects the search added.
pub fn assess(
    replay: &Replay,
    predicted: &Signals,
    sigma: &[f64],
    spread: Option<&Signals>,
    held: &[bool],
    phases: &[Phase],
    named: usize,
) -> Verdict {
    let nch = sigma.len();
    let z = upper_normal_quantile(FALSE_ALARM / nch.max(1) as f64);
    let mut channels = Vec::with_capacity(nch);
    for c in 0..nch {
        let unit = |i: usize| -> Option<f64> {
            let r = replay.measured[i][c] - predicted[i][c];
            let v = spread.map_or(0.0, |s| s[i][c]);
            let z = r / (sigma[c] * sigma[c] + v).sqrt();
            z.is_finite().then_some(z)
        };
        let (mut s2, mut n, mut raw, mut used) = (0.0, 0usize, 0.0, 0usize);
        let mut per_phase = [(0.0, 0usize); 3];
        for i in (0..replay.samples()).filter(|i| held[*i]) {
            let Some(x) = unit(i) else { continue };
            s2 += x * x;
            n += 1;
            let r = replay.measured[i][c] - predicted[i][c];
            raw += r * r;
            used += 1;
            let k = Phase::ALL.iter().position(|p| *p == phases[i]).unwrap();
            per_phase[k].0 += x * x;
            per_phase[k].1 += 1;
        }
        let ms = s2 / n.max(1) as f64;
        let estimated_from = replay.measured.iter().filter(|m| m[c].is_finite()).count();
        let bound = noise_bound(n, estimated_from, z).sqrt();
        let ratio = ms.sqrt();
        let by_phase = Phase::ALL
            .iter()
            .zip(per_phase)
            .filter(|(_, (_, k))| *k > 0)
            .map(|(p, (s, k))| (*p, (s / k as f64).sqrt()))
            .collect();
        channels.push(ChannelRest {
            channel: c,
            rms: (raw / used.max(1) as f64).sqrt(),
            noise: sigma[c],
            ratio,
            bound,
            above: n > 0 && ratio > bound,
            by_phase,
            worst_window: worst_window(&replay.t, unit),
        });
    }
    channels.sort_by(|a, b| b.ratio.total_cmp(&a.ratio));
    let above = channels.iter().any(|c| c.above);
    let outcome = match (named, above) {
        (0, false) => Outcome::WithinNoise,
        (0, true) => Outcome::Unexplained,
        _ => Outcome::EffectsNamed,
    };
    Verdict { outcome, channels }
}

/// The largest mean squared residual (in noise units) that `n` white-noise samples reach with
/// probability `P(Z > z)`, the noise itself estimated from `estimated_from` samples. The chi-square
/// quantile is Wilson and Hilferty's; the noise estimate (a median of absolute second differences, 37%
/// efficient, from overlapping differences) has a relative variance of about 2.7 / N in the standard
/// deviation, four times that in the variance, and its error multiplies every residual's.
pub fn noise_bound(n: usize, estimated_from: usize, z: f64) -> f64 {
    if n == 0 {
        return f64::INFINITY;
    }
    let k = n as f64;
    let chi2 = (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
    let est = (4.0 * 2.7 / estimated_from.max(1) as f64).sqrt();
    chi2 * (z * est).exp()
}

/// The one-second window with the largest mean squared residual: (start, end, sqrt of that mean).
fn worst_window(t: &[f64], unit: impl Fn(usize) -> Option<f64>) -> (f64, f64, f64) {
    let n = t.len();
    if n == 0 {
        return (0.0, 0.0, 0.0);
    }
    let dt = if n > 1 { (t[n - 1] - t[0]) / (n - 1) as f64 } else { 1.0 };
    let w = ((1.0 / dt.max(1e-6)).round() as usize).clamp(1, n);
    let sq: Vec<(f64, usize)> = (0..n).map(|i| unit(i).map_or((0.0, 0), |x| (x * x, 1))).collect();
    let (mut s, mut k) = (0.0, 0usize);
    let mut best = (0.0, 0.0, 0.0);
    for i in 0..n {
        s += sq[i].0;
        k += sq[i].1;
        if i >= w {
            s -= sq[i - w].0;
            k -= sq[i - w].1;
        }
        if i + 1 >= w && k > 0 {
            let ms = (s / k as f64).sqrt();
            if ms > best.2 {
                best = (t[i + 1 - w], t[i] + dt, ms);
            }
        }
    }
    best
}

/// `z` with `P(Z > z) = p` for a standard normal `Z` (bisection on the complementary error function).
pub fn upper_normal_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-300, 0.5);
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 0.5 * erfc(mid / std::f64::consts::SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The complementary error function (Numerical Recipes' Chebyshev fit, relative error below 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.26551223
        + t * (1.00002368
            + t * (0.37409196
                + t * (0.09678418
                    + t * (-0.18628806
                        + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantiles() {
        assert!((upper_normal_quantile(0.025) - 1.95996).abs() < 1e-3);
        assert!((upper_normal_quantile(0.001) - 3.09023).abs() < 1e-3);
    }

    /// Normal draws for the tests (xorshift and Box-Muller).
    fn normals(seed: u64, n: usize) -> Vec<f64> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut u = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n).map(|_| (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos()).collect()
    }

    /// Pure white noise exceeds the bound about as often as asked; noise with an offset of 0.7 of its
    /// level, over 300 held-out samples, almost always does.
    #[test]
    fn the_bound_holds_its_false_alarm_rate() {
        let (n, trials, p) = (300, 4000, 0.01);
        let z = upper_normal_quantile(p);
        let b = noise_bound(n, usize::MAX / 2, z);
        let ms = |offset: f64, seed: u64| normals(seed, n).iter().map(|x| (x + offset).powi(2)).sum::<f64>() / n as f64;
        let alarms = (0..trials).filter(|k| ms(0.0, *k as u64 + 1) > b).count() as f64 / trials as f64;
        assert!(alarms > 0.2 * p && alarms < 2.5 * p, "pure noise above the bound in {alarms} of trials for {p}");
        let caught = (0..500).filter(|k| ms(0.7, 10_000 + *k as u64) > b).count();
        assert!(caught > 450, "an offset of 0.7 of the noise caught in {caught} of 500");
    }
}
