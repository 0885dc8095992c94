//! Timing of the loop: the period between commands, its jitter against the nominal period, and the
//! latency from the newest feedback to the command sent after it.

#[derive(Clone, Debug, Default)]
pub struct Timing {
    /// Loop clock at each command (s).
    pub sends: Vec<f64>,
    /// Command time minus the arrival of the newest joint state (s).
    pub latency: Vec<f64>,
    /// Ticks skipped because the loop was more than a period late.
    pub overruns: u64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    /// Of `v` scaled by `scale` (to milliseconds, say); zeros when empty.
    pub fn of(v: &[f64], scale: f64) -> Percentiles {
        if v.is_empty() {
            return Percentiles { p50: 0.0, p99: 0.0, max: 0.0 };
        }
        let mut s: Vec<f64> = v.iter().map(|x| x * scale).collect();
        s.sort_by(f64::total_cmp);
        let at = |p: f64| s[((p * (s.len() - 1) as f64).round() as usize).min(s.len() - 1)];
        Percentiles { p50: at(0.5), p99: at(0.99), max: s[s.len() - 1] }
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct TimingReport {
    pub commands: usize,
    pub seconds: f64,
    pub rate_hz: f64,
    pub period_ms: Percentiles,
    /// |period - nominal period|.
    pub jitter_ms: Percentiles,
    pub feedback_to_command_ms: Percentiles,
    pub overruns: u64,
}

impl Timing {
    pub fn report(&self, nominal_period: f64) -> TimingReport {
        let periods: Vec<f64> = self.sends.windows(2).map(|w| w[1] - w[0]).collect();
        let jitter: Vec<f64> = periods.iter().map(|p| (p - nominal_period).abs()).collect();
        let seconds = match (self.sends.first(), self.sends.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        TimingReport {
            commands: self.sends.len(),
            seconds,
            rate_hz: if seconds > 0.0 { periods.len() as f64 / seconds } else { 0.0 },
            period_ms: Percentiles::of(&periods, 1e3),
            jitter_ms: Percentiles::of(&jitter, 1e3),
            feedback_to_command_ms: Percentiles::of(&self.latency, 1e3),
            overruns: self.overruns,
        }
    }
}
