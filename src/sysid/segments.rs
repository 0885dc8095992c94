//! Where a recording's samples stand, read from the signals alone: the hand in contact (the gripper
//! closed on something, or told to close where the fingers are not measured; or the drawer moving), the arm moving in free space, or the arm at rest. A
//! recording may be the scripted demonstration, an excitation sweep without a cabinet, teleoperation or
//! `deploy`'s session; none of them says what it was doing, so nothing here reads a script.

use super::replay::Replay;
use crate::io::recording::Recording;

/// What the robot was doing at a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// The arm and its commands still, nothing held.
    Rest,
    /// The arm moving in free space.
    Motion,
    /// The gripper holding something, or the drawer moving.
    Contact,
}

impl Phase {
    pub const ALL: [Phase; 3] = [Phase::Rest, Phase::Motion, Phase::Contact];

    pub fn name(self) -> &'static str {
        match self {
            Phase::Rest => "rest",
            Phase::Motion => "motion",
            Phase::Contact => "contact",
        }
    }
}

/// A run of samples in one phase: `[from, to)` as sample indices, and its times (s from the start).
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub phase: Phase,
    pub from: usize,
    pub to: usize,
    pub t_from: f64,
    pub t_to: f64,
}

/// The arm is at rest where every joint's measured speed, averaged over this window (s), is below
/// [`REST_SPEED`] and no command moved in it.
const WINDOW: f64 = 0.1;
/// A tenth of the slowest motion worth identifying anything on, and well above Baxter's velocity noise
/// once averaged over [`WINDOW`].
const REST_SPEED: f64 = 0.02;
/// Commands that change by less than this (rad) over [`WINDOW`] are still.
const COMMAND_STILL: f64 = 1e-4;
/// Fingers stopped this far (m) short of their closed end while told to close hold something
/// (Baxter's narrow fingers squeeze the cabinet's bar at 1.4 mm), their reading averaged over
/// [`WINDOW`] against the encoders' noise.
const HOLD_GAP: f64 = 0.0007;
/// Fingers moving faster than this (m/s) have not closed on anything yet.
const FINGER_SPEED: f64 = 0.01;
/// A drawer moving faster than this (m/s) is being pulled or pushed.
const DRAWER_SPEED: f64 = 0.002;
/// Runs shorter than this (s) join the run before them: a joint passing through zero speed in the
/// middle of a sweep is not a rest.
const SHORTEST: f64 = 0.2;

/// The phase of every sample of `replay` (whose samples are `rec`'s joint states).
pub fn label(rec: &Recording, replay: &Replay) -> Vec<Phase> {
    let n = replay.samples();
    if n == 0 {
        return Vec::new();
    }
    let joints = replay.layout.joints;
    let t0 = rec.start();
    let dt = if n > 1 { (replay.t[n - 1] - replay.t[0]) / (n - 1) as f64 } else { 0.01 };
    let half = ((0.5 * WINDOW / dt.max(1e-6)).round() as usize).max(1);
    let window = |i: usize| (i.saturating_sub(half), (i + half + 1).min(n));

    let scene = &replay.scene;
    let g = &scene.tree.dofs[scene.gripper_dof];
    let (g_lo, g_hi) = (g.lower as f64, g.upper as f64);
    let finger_at = |t: f64| rec.position.hold(t).and_then(|v| v.get(joints).copied()).filter(|x| x.is_finite());
    let holding = |i: usize| -> bool {
        let t = replay.t[i] + t0;
        let (a, b) = window(i);
        let seen: Vec<f64> = (a..b).filter_map(|j| finger_at(replay.t[j] + t0)).collect();
        let finger = (!seen.is_empty()).then(|| seen.iter().sum::<f64>() / seen.len() as f64);
        let commanded_closed = rec.gripper_command.hold(t).map(|p| p[0] < 50.0);
        match (finger, commanded_closed) {
            // Fingers stopped short of closed while told to close hold something; fingers still
            // closing have not met anything yet.
            (Some(x), closed) => {
                let closing = rec.velocity.hold(t).and_then(|v| v.get(joints).copied()).is_some_and(|v| v.abs() > FINGER_SPEED);
                // Without gripper commands a hand less than half open is taken as closing.
                closed.unwrap_or(x < 0.5 * (g_lo + g_hi)) && x > g_lo + HOLD_GAP && !closing
            }
            // No finger feedback (deploy's session has the gripper's commands only): a hand told to
            // close is taken as holding what it closed on.
            (None, Some(closed)) => closed,
            (None, None) => false,
        }
    };
    // The drawer's speed from the means of the first and last tenth of a second of a half-second
    // window: a difference of single samples would be mostly the sensor's noise.
    let dhalf = ((0.25 / dt.max(1e-6)).round() as usize).max(2);
    let tenth = ((0.1 / dt.max(1e-6)).round() as usize).max(1);
    let drawer_moving = |i: usize| -> bool {
        if !replay.layout.drawer {
            return false;
        }
        let c = replay.layout.len() - 1;
        let (a, b) = (i.saturating_sub(dhalf), (i + dhalf + 1).min(n));
        let k = tenth.min((b - a) / 2).max(1);
        let mean = |r: std::ops::Range<usize>| -> (f64, f64) {
            let m = r.len() as f64;
            (r.clone().map(|j| replay.t[j]).sum::<f64>() / m, r.map(|j| replay.recorded[j][c]).sum::<f64>() / m)
        };
        let ((ta, xa), (tb, xb)) = (mean(a..a + k), mean(b - k..b));
        tb > ta && ((xb - xa) / (tb - ta)).abs() > DRAWER_SPEED
    };
    let still = |i: usize| -> bool {
        let (a, b) = window(i);
        let m = (b - a) as f64;
        let slow = (0..joints).all(|k| {
            let v: f64 = replay.recorded[a..b].iter().map(|s| s[joints + k]).filter(|x| x.is_finite()).sum::<f64>() / m;
            v.abs() < REST_SPEED
        });
        let held = rec
            .command
            .hold(replay.t[a] + t0)
            .zip(rec.command.hold(replay.t[b - 1] + t0))
            .is_none_or(|(x, y)| x.iter().zip(y).all(|(p, q)| (p - q).abs() < COMMAND_STILL));
        slow && held
    };
    let mut phases: Vec<Phase> = (0..n)
        .map(|i| {
            if holding(i) || drawer_moving(i) {
                Phase::Contact
            } else if still(i) {
                Phase::Rest
            } else {
                Phase::Motion
            }
        })
        .collect();
    let shortest = ((SHORTEST / dt.max(1e-6)).round() as usize).max(1);
    let runs = runs_of(&phases);
    for (k, &(from, to)) in runs.iter().enumerate() {
        if k > 0 && to - from < shortest {
            let before = phases[from - 1];
            phases[from..to].fill(before);
        }
    }
    phases
}

/// `[from, to)` of each run of equal phases.
fn runs_of(phases: &[Phase]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut from = 0;
    for i in 1..=phases.len() {
        if i == phases.len() || phases[i] != phases[from] {
            runs.push((from, i));
            from = i;
        }
    }
    runs
}

/// The runs of `phases` as segments, at the sample times `t`.
pub fn segments(phases: &[Phase], t: &[f64]) -> Vec<Segment> {
    let dt = if t.len() > 1 { t[1] - t[0] } else { 0.0 };
    runs_of(phases)
        .into_iter()
        .map(|(from, to)| Segment { phase: phases[from], from, to, t_from: t[from], t_to: t[to - 1] + dt })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_cover_the_samples_in_order() {
        let p = [Phase::Rest, Phase::Rest, Phase::Motion, Phase::Contact, Phase::Contact];
        let t: Vec<f64> = (0..5).map(|i| i as f64 * 0.01).collect();
        let s = segments(&p, &t);
        assert_eq!(
            s.iter().map(|s| (s.phase, s.from, s.to)).collect::<Vec<_>>(),
            vec![(Phase::Rest, 0, 2), (Phase::Motion, 2, 3), (Phase::Contact, 3, 5)]
        );
        assert!((s[2].t_to - 0.05).abs() < 1e-12);
    }
}
