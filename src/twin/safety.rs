//! The safety layer between the twin simulator and a real arm: every command is clamped to the joint
//! limits and to a maximum joint speed, and every measured sample is checked; a failed check is a
//! [`Stop`]: the loop sends nothing more, so Baxter leaves position mode after its command timeout and
//! holds where it is.

use super::robot::{JointFeedback, WrenchFeedback};

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Largest joint speed a command may ask for (rad/s), as a step between consecutive commands.
    pub max_joint_speed: f64,
    /// Speed of the slow move to the simulator's start pose (rad/s).
    pub approach_speed: f64,
    /// The arm counts as at the start pose within this (rad), each joint.
    pub approach_tolerance: f64,
    /// Longest allowed for the move to the start pose (s).
    pub approach_timeout: f64,
    /// Feedback older than this (s since it arrived) stops the loop.
    pub stale_after: f64,
    /// Largest end-effector force (N) and torque (N m) magnitude accepted.
    pub max_force: f64,
    pub max_torque: f64,
    /// Commands stay this far (rad) inside the joint limits.
    pub limit_margin: f64,
}

impl Default for SafetyConfig {
    fn default() -> SafetyConfig {
        SafetyConfig {
            max_joint_speed: 1.0,
            approach_speed: 0.3,
            approach_tolerance: 0.03,
            approach_timeout: 30.0,
            stale_after: 0.1,
            max_force: 100.0,
            max_torque: 30.0,
            limit_margin: 0.01,
        }
    }
}

/// Why the loop stopped commanding the arm.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Stop {
    /// No sample of `topic` for `age` seconds.
    Stale { topic: String, age: f64, limit: f64 },
    /// The measured wrench went past its limit.
    Wrench { force: f64, torque: f64, max_force: f64, max_torque: f64 },
    /// A measured value or a command was NaN or infinite.
    NonFinite { what: String },
    /// A joint state message does not name the model's arm joints.
    JointNames { missing: Vec<String>, detail: String },
    /// Ctrl-C.
    Interrupted,
    /// No feedback at all at the start, or the arm did not reach the start pose in time.
    Start { detail: String },
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::Stale { topic, age, limit } => {
                write!(f, "stale feedback: nothing on {topic} for {:.0} ms (limit {:.0} ms)", age * 1e3, limit * 1e3)
            }
            Stop::Wrench { force, torque, max_force, max_torque } => write!(
                f,
                "end-effector wrench over its limit: |F| = {force:.1} N (limit {max_force}), |T| = {torque:.1} N m (limit {max_torque})"
            ),
            Stop::NonFinite { what } => write!(f, "non-finite value: {what}"),
            Stop::JointNames { missing, detail } => {
                write!(f, "joint names do not match the model: missing {}; {detail}", missing.join(", "))
            }
            Stop::Interrupted => write!(f, "interrupted (Ctrl-C)"),
            Stop::Start { detail } => write!(f, "start: {detail}"),
        }
    }
}

/// Where each model arm joint is in a joint state message, or the stop that says what is wrong.
pub fn joint_indices(model: &[String], msg: &JointFeedback) -> Result<Vec<usize>, Stop> {
    let missing: Vec<String> = model.iter().filter(|n| !msg.names.contains(n)).cloned().collect();
    let names_stop = |detail: String| Stop::JointNames { missing: missing.clone(), detail };
    if !missing.is_empty() {
        return Err(names_stop(format!("the message names: {}", msg.names.join(", "))));
    }
    if msg.position.len() != msg.names.len() {
        return Err(names_stop(format!("{} names but {} positions", msg.names.len(), msg.position.len())));
    }
    let mut idx = Vec::with_capacity(model.len());
    for n in model {
        let hits: Vec<usize> = msg.names.iter().enumerate().filter(|(_, m)| *m == n).map(|(i, _)| i).collect();
        if hits.len() != 1 {
            return Err(names_stop(format!("{n} appears {} times", hits.len())));
        }
        idx.push(hits[0]);
    }
    Ok(idx)
}

/// The model arm joints' positions and velocities out of a joint state message, checked.
pub fn arm_state(model: &[String], msg: &JointFeedback) -> Result<(Vec<f64>, Vec<f64>), Stop> {
    let idx = joint_indices(model, msg)?;
    let q: Vec<f64> = idx.iter().map(|&i| msg.position[i]).collect();
    let qd: Vec<f64> = idx.iter().map(|&i| msg.velocity.get(i).copied().unwrap_or(0.0)).collect();
    for (k, n) in model.iter().enumerate() {
        if !q[k].is_finite() || !qd[k].is_finite() {
            return Err(Stop::NonFinite { what: format!("joint state of {n}: position {} velocity {}", q[k], qd[k]) });
        }
    }
    Ok((q, qd))
}

pub fn check_wrench(c: &SafetyConfig, w: &WrenchFeedback) -> Result<(), Stop> {
    if !w.force.iter().chain(w.torque.iter()).all(|v| v.is_finite()) {
        return Err(Stop::NonFinite { what: format!("end-effector wrench {:?} {:?}", w.force, w.torque) });
    }
    let norm = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (force, torque) = (norm(&w.force), norm(&w.torque));
    if force > c.max_force || torque > c.max_torque {
        return Err(Stop::Wrench { force, torque, max_force: c.max_force, max_torque: c.max_torque });
    }
    Ok(())
}

/// Clamps commands to the joint limits and to the speed limit relative to the previous command.
pub struct CommandLimiter {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub names: Vec<String>,
    /// How many joint commands each clamp changed.
    pub clamped_to_limits: u64,
    pub clamped_to_speed: u64,
}

impl CommandLimiter {
    pub fn new(names: Vec<String>, lower: Vec<f64>, upper: Vec<f64>, margin: f64) -> CommandLimiter {
        let lower = lower.iter().map(|l| l + margin).collect();
        let upper = upper.iter().map(|u| u - margin).collect();
        CommandLimiter { lower, upper, names, clamped_to_limits: 0, clamped_to_speed: 0 }
    }

    /// `wanted` limited to the joint range and to `max_step` (rad) away from `previous`.
    pub fn limit(&mut self, wanted: &[f64], previous: &[f64], max_step: f64) -> Result<Vec<f64>, Stop> {
        let mut out = Vec::with_capacity(wanted.len());
        for (k, &w) in wanted.iter().enumerate() {
            if !w.is_finite() {
                return Err(Stop::NonFinite { what: format!("command for {}: {w}", self.names[k]) });
            }
            let mut c = w.clamp(self.lower[k], self.upper[k]);
            if c != w {
                self.clamped_to_limits += 1;
            }
            let step = c - previous[k];
            if step.abs() > max_step {
                c = previous[k] + max_step * step.signum();
                self.clamped_to_speed += 1;
            }
            out.push(c);
        }
        Ok(out)
    }
}

/// Counts header sequence gaps (dropped messages) and sequence or stamp regressions (reordered).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SequenceTracker {
    pub received: u64,
    pub dropped: u64,
    pub reordered: u64,
    #[serde(skip)]
    last: Option<(u32, f64)>,
}

impl SequenceTracker {
    pub fn see(&mut self, seq: u32, stamp: f64) {
        self.received += 1;
        if let Some((s, t)) = self.last {
            // Publishers that leave every sequence number at zero are judged by their stamps alone.
            if seq < s || (seq == s && seq != 0) || stamp < t {
                self.reordered += 1;
                return;
            }
            self.dropped += seq.saturating_sub(s).saturating_sub(1) as u64;
        }
        self.last = Some((seq, stamp));
    }
}
