//! Where the cabinet can stand along the approach axis, as the robot's evidence leaves it: a set of
//! offsets from the nominal place (world x, positive toward the robot) on a grid of the search's step,
//! within the module's reach. Each piece of evidence removes the offsets it rules out, so repeated
//! evidence narrows the set and never widens it; the one exception is a placement by touch that the
//! next contact refuted, which is withdrawn (its window comes back) and whose place is ruled out.
//!
//! The search that drives the corrections reads the set: a grasp of air moves the twin's cabinet to an
//! offset the set still allows, and when none is left the module hands the policy the nominal model.

use serde::Serialize;

/// A touch the twin lacked places the cabinet where the twin's gripper, put at the real arm's pose
/// when the touch was first believed, just touches it: the search's own resolution is a millimetre,
/// and the twin's gripper shapes are not the robot's, so the cabinet may stand `TOUCH_OVER` (m) nearer
/// the nominal place than that. By the time the touch is believed the real arm has pressed into the
/// cabinet, so the placement falls short of the truth, never past it: the cabinet may stand up to
/// `TOUCH_SHORT` (m) nearer the robot (the transfer sweep's +12 cm: placed at +8.6 cm on the first
/// touch, +12.2 on the next).
pub const TOUCH_OVER: f64 = 0.01;
pub const TOUCH_SHORT: f64 = 0.05;
/// A grasp of air rules out the handle within this of the twin's (m): any gripper that grasps at all
/// holds a bar that close to where its fingers closed (the in-process robot holds from -2 to +1 cm,
/// the MuJoCo stand-ins from 1.5 cm of the pads at the least).
pub const MISS_RADIUS: f64 = 0.01;
/// A real grasp places the handle within this of the twin's (m): wide, because a gripper with long
/// fingers still closes on a bar that stands several centimetres deeper or shallower (MuJoCo's Baxter
/// held it 6 cm farther than the twin believed).
pub const GRIP_REACH: f64 = 0.08;

/// One piece of evidence about the cabinet's place (offsets from the nominal place, m).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Evidence {
    /// A touch the twin lacked, placed by the search here: the cabinet is `TOUCH_OVER` farther from
    /// the robot at most, `TOUCH_SHORT` nearer.
    Touch { t: f64, at: f64, withdrawn: bool },
    /// The real gripper closed on air with the twin's handle here: not within [`MISS_RADIUS`].
    Missed { t: f64, at: f64 },
    /// The real gripper held the bar with the twin's handle here: within [`GRIP_REACH`].
    Gripped { t: f64, at: f64 },
}

/// What the module believes at the end of an episode: the twin's cabinet offset, the interval that
/// holds every offset the evidence still allows, and the allowed offsets as disjoint intervals.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EstimateReport {
    pub offset_m: f64,
    /// The smallest and largest allowed offset (m); `None` where the evidence allows none.
    pub interval_m: Option<[f64; 2]>,
    pub allowed_m: Vec<[f64; 2]>,
    pub evidence: Vec<Evidence>,
    /// Why the module handed back the nominal model, if it did.
    pub gave_up: Option<String>,
}

impl EstimateReport {
    /// Whether `offset` (m) lies in the allowed set, to half a grid step.
    pub fn allows(&self, offset: f64) -> bool {
        self.allowed_m.iter().any(|[lo, hi]| offset >= lo - 5e-4 && offset <= hi + 5e-4)
    }
}

#[derive(Clone, Debug)]
pub struct CabinetEstimate {
    step: f64,
    reach: f64,
    evidence: Vec<Evidence>,
}

impl CabinetEstimate {
    /// Every offset within `reach` (m) on a grid of `step` (m).
    pub fn new(reach: f64, step: f64) -> CabinetEstimate {
        CabinetEstimate { step: step.max(1e-4), reach, evidence: Vec::new() }
    }

    fn cells(&self) -> usize {
        (2.0 * self.reach / self.step).round() as usize + 1
    }

    fn offset(&self, k: usize) -> f64 {
        -self.reach + k as f64 * self.step
    }

    /// Whether each grid offset is still allowed.
    pub fn allowed(&self) -> Vec<bool> {
        let keep = |x: f64, e: &Evidence| match *e {
            Evidence::Touch { at, withdrawn: false, .. } => x >= at - TOUCH_OVER - 1e-9 && x <= at + TOUCH_SHORT + 1e-9,
            Evidence::Touch { at, withdrawn: true, .. } => (x - at).abs() >= MISS_RADIUS - 1e-9,
            Evidence::Missed { at, .. } => (x - at).abs() >= MISS_RADIUS - 1e-9,
            Evidence::Gripped { at, .. } => (x - at).abs() <= GRIP_REACH + 1e-9,
        };
        (0..self.cells()).map(|k| self.offset(k)).map(|x| self.evidence.iter().all(|e| keep(x, e))).collect()
    }

    /// The allowed offsets as disjoint intervals, nearest the far end first.
    pub fn intervals(&self) -> Vec<[f64; 2]> {
        let allowed = self.allowed();
        let mut out = Vec::new();
        let mut start = None;
        for (k, &a) in allowed.iter().enumerate() {
            match (a, start) {
                (true, None) => start = Some(k),
                (false, Some(s)) => {
                    out.push([self.offset(s), self.offset(k - 1)]);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            out.push([self.offset(s), self.offset(allowed.len() - 1)]);
        }
        out
    }

    pub fn allows(&self, offset: f64) -> bool {
        self.intervals().iter().any(|[lo, hi]| offset >= lo - self.step / 2.0 && offset <= hi + self.step / 2.0)
    }

    /// Adds evidence unless it would leave no offset allowed (evidence that contradicts everything
    /// kept so far is not believed); says whether it was added.
    pub fn add(&mut self, e: Evidence) -> bool {
        self.evidence.push(e);
        if self.intervals().is_empty() {
            self.evidence.pop();
            return false;
        }
        true
    }

    /// Whether a touch placed at `at` is consistent with the evidence kept so far.
    pub fn admits_touch(&self, at: f64) -> bool {
        let mut trial = self.clone();
        trial.evidence.push(Evidence::Touch { t: 0.0, at, withdrawn: false });
        !trial.intervals().is_empty()
    }

    /// The latest touch placed at `at` was refuted: it is withdrawn, and its place ruled out.
    pub fn refute_touch(&mut self, at: f64) {
        let refuted = self.evidence.iter_mut().rev().find_map(|e| match e {
            Evidence::Touch { at: a, withdrawn, .. } if !*withdrawn && (*a - at).abs() < 1e-6 => Some(withdrawn),
            _ => None,
        });
        if let Some(w) = refuted {
            *w = true;
        }
    }

    /// Where to look after the real gripper closed on air with the twin's handle at `from` (m). The
    /// first grasp of air looks `probe` farther from the robot (so that the approach meets the
    /// cabinet by touch, if it stands in between), at the allowed offset nearest to that. A further
    /// grasp of air with no touch on the way means the probe fell short of the handle, or passed it
    /// (it went between the open fingers): the middle of what is allowed beyond the probe is tried
    /// once, then the middle of the widest allowed interval between the nominal place and the deepest
    /// grasp of air, which halves what is left each time. With a gripper that holds only within
    /// 1.5 cm of the bar and meets nothing on the way, this finds a handle 4 to 14 cm farther than
    /// believed within four corrections (`tests/twin_rules.rs`); a nearer one the probe meets by
    /// touch. A cabinet nearer than believed is not looked for: the arm meets it by touch.
    /// `None`: nothing farther is allowed.
    pub fn next_probe(&self, from: f64, probe: f64) -> Option<f64> {
        let misses: Vec<f64> =
            self.evidence.iter().filter_map(|e| if let Evidence::Missed { at, .. } = e { Some(*at) } else { None }).collect();
        let first = misses.first().copied().unwrap_or(from).max(from);
        let farther: Vec<[f64; 2]> =
            self.intervals().into_iter().map(|[lo, hi]| [lo, hi.min(first - self.step)]).filter(|iv| iv[0] <= iv[1]).collect();
        if farther.is_empty() {
            return None;
        }
        if misses.len() <= 1 {
            let target = from - probe;
            let nearest = farther
                .iter()
                .map(|&[lo, hi]| target.clamp(lo, hi))
                .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()))?;
            return Some(self.snap(nearest));
        }
        // A second grasp of air, at the first probe, with no touch on the way: the handle is beyond
        // the probe (the fingers closed short of it), or the probe passed it between the open fingers.
        // Beyond first, once; then between the nominal place and the deepest grasp of air, the widest
        // interval, of equally wide ones the deepest (where a probe that passed the handle lands).
        let deepest = misses.iter().copied().fold(from, f64::min);
        let beyond: Vec<[f64; 2]> = farther.iter().copied().filter(|iv| iv[1] < deepest).collect();
        if misses.len() == 2 {
            if let Some(iv) = beyond.last() {
                return Some(self.snap(0.5 * (iv[0] + iv[1])));
            }
        }
        let inner: Vec<[f64; 2]> = farther.iter().copied().filter(|iv| iv[0] > deepest).collect();
        let candidates = if inner.is_empty() { &farther } else { &inner };
        let width = candidates.iter().map(|iv| iv[1] - iv[0]).fold(f64::NEG_INFINITY, f64::max);
        let widest = candidates.iter().find(|iv| iv[1] - iv[0] >= width - self.step / 2.0)?;
        Some(self.snap(0.5 * (widest[0] + widest[1])))
    }

    fn snap(&self, x: f64) -> f64 {
        let k = ((x + self.reach) / self.step).round();
        self.offset(k.max(0.0) as usize)
    }

    pub fn evidence(&self) -> &[Evidence] {
        &self.evidence
    }

    pub fn report(&self, offset: f64, gave_up: Option<String>) -> EstimateReport {
        let allowed_m = self.intervals();
        let interval_m = match (allowed_m.first(), allowed_m.last()) {
            (Some(a), Some(b)) => Some([a[0], b[1]]),
            _ => None,
        };
        EstimateReport { offset_m: offset, interval_m, allowed_m, evidence: self.evidence.clone(), gave_up }
    }
}
