//! The sensors' own conventions, fitted to every hypothesis before it is scored: each joint's effort
//! offset and scale, the force as estimated from the measured efforts, the wrench's standing offset.

use super::{Searcher, Signals};
use crate::sysid::replay::{Replay, EFFORT, FORCE};

/// One joint's effort sensor against the model: `reported = offset + scale * model's effort`.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub channel: usize,
    pub offset: f64,
    pub scale: f64,
}

/// Scales outside this range are not a sensor's calibration but a model that misses something.
const SCALE_RANGE: (f64, f64) = (0.8, 1.25);

/// Each arm joint's effort calibration, fitted by least squares on the samples where `held` is false.
/// A robot's effort sensors (series-elastic springs, motor currents) report in their own convention:
/// an offset and a scale a few percent off, per joint, that no physical effect of the model names and
/// that would otherwise dwarf what the effects change in the efforts. Where the model's effort barely
/// varies the scale is not determined and stays at 1.
///
/// `channels` picks the channel groups fitted. On a force channel only an offset is fitted (its
/// scale stays 1): the standing offset of a wrench nobody tared, as a nuisance instead of an effect.
pub fn sensor_calibration(
    replay: &Replay,
    predicted: &Signals,
    held: &[bool],
    channels: impl Fn(usize) -> bool,
) -> Vec<Calibration> {
    let mut out = Vec::new();
    for (c, g) in replay.layout.group.iter().enumerate() {
        if !channels(*g) {
            continue;
        }
        let pts: Vec<(f64, f64)> = replay
            .measured
            .iter()
            .zip(predicted)
            .zip(held)
            .filter(|(_, h)| !**h)
            .map(|((m, p), _)| (p[c], m[c]))
            .filter(|(p, m)| p.is_finite() && m.is_finite())
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let n = pts.len() as f64;
        let (mp, mm) = (pts.iter().map(|x| x.0).sum::<f64>() / n, pts.iter().map(|x| x.1).sum::<f64>() / n);
        let spp: f64 = pts.iter().map(|x| (x.0 - mp).powi(2)).sum();
        let spm: f64 = pts.iter().map(|x| (x.0 - mp) * (x.1 - mm)).sum();
        let sd = (spp / n).sqrt();
        let scale = if *g == EFFORT && sd > SCALE_NEEDS { (spm / spp).clamp(SCALE_RANGE.0, SCALE_RANGE.1) } else { 1.0 };
        out.push(Calibration { channel: c, offset: mm - scale * mp, scale });
    }
    out
}

/// An effort varying by less than this (N m, standard deviation) cannot determine a scale: ten times
/// a good effort sensor's noise.
const SCALE_NEEDS: f64 = 0.5;

impl<'a> Searcher<'a> {
    /// A prediction as the fit scores it: with each joint's effort calibration fitted on the training
    /// samples where [`FitConfig::calibrate_efforts`] asks for it (then also the calibration).
    pub fn as_scored(&self, predicted: &Signals) -> (Signals, Vec<Calibration>) {
        if !self.calibrates() {
            return (predicted.clone(), Vec::new());
        }
        let cal = self.calibration(predicted);
        (self.calibrated(predicted, &cal), cal)
    }

    pub(super) fn calibrates(&self) -> bool {
        self.cfg.calibrate_efforts || self.cfg.wrench_offset_nuisance
    }

    pub(super) fn calibration(&self, predicted: &Signals) -> Vec<Calibration> {
        let efforts = sensor_calibration(self.replay, predicted, &self.held, |g| g == EFFORT && self.cfg.calibrate_efforts);
        if !self.cfg.wrench_offset_nuisance {
            return efforts;
        }
        // The force offsets are fitted to the force as it is scored.
        let coupled = self.calibrated(predicted, &efforts);
        let mut all = efforts;
        all.extend(sensor_calibration(self.replay, &coupled, &self.held, |g| g == FORCE));
        all
    }

    /// `predicted` as scored: each effort's calibration applied, the force as the model estimates it
    /// from the measured efforts (where [`FitConfig::wrench_from_efforts`]), then the force offsets.
    pub(super) fn calibrated(&self, predicted: &Signals, cal: &[Calibration]) -> Signals {
        let group = &self.replay.layout.group;
        let mut out = predicted.clone();
        let tau: Vec<usize> = (0..group.len()).filter(|c| group[*c] == EFFORT).collect();
        let force: Vec<usize> = (0..group.len()).filter(|c| group[*c] == FORCE).collect();
        for (i, s) in out.iter_mut().enumerate() {
            for k in cal.iter().filter(|k| group[k.channel] == EFFORT) {
                s[k.channel] = k.offset + k.scale * s[k.channel];
            }
            // The force the model predicts from the efforts the robot measured, not from its own: the
            // wrench is a linear map of the efforts, so scored from the model's efforts it would
            // repeat their residual (weighed by the wrench's noise) and count it twice. What the
            // force then says beyond the efforts is its sensor's bias and noise.
            if let Some(map) = &self.effort_to_force {
                let measured = &self.replay.measured[i];
                if tau.iter().all(|&t| measured[t].is_finite()) {
                    for (f, &c) in force.iter().enumerate().take(3) {
                        s[c] += tau.iter().enumerate().map(|(j, &t)| map[i][j][f] * (measured[t] - predicted[i][t])).sum::<f64>();
                    }
                }
            }
            for k in cal.iter().filter(|k| group[k.channel] == FORCE) {
                s[k.channel] += k.offset;
            }
        }
        out
    }
}
