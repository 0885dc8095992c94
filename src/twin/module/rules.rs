//! The Twin module's rules, one function each, in the order [`super::TwinModule`]'s `observe` applies
//! them at every twin step: read the robot once per twin step; see whether the contact behind the
//! latest correction has ended; confirm or refute the pending correction; judge a touch the twin lacks
//! and a grasp the robot lacks; keep the run of believed readings; act when the run is long enough.
//! They take plain values, so that each can be tested alone.

use crate::task::abstract_state::AbstractState;

pub fn touching(s: AbstractState) -> bool {
    s != AbstractState::NotGrasping
}

/// One reading per twin step: the Twin-Net learned its history at the simulator's rate, and step 0 is
/// the replan's reset.
pub fn new_twin_step(last: Option<usize>, step: usize) -> bool {
    last != Some(step) && step != 0
}

/// What the robot feels beyond what the twin's own estimate reads now (N, base frame) and its norm:
/// the twin's arm has the same inertia and gravity model, so their estimates share those terms, and a
/// contact of the twin's own is expected on the robot too.
pub fn felt_beyond_twin(force: &[f64; 3], bias: &[f64; 3], twin_force: &[f64]) -> ([f64; 3], f64) {
    let f = [0, 1, 2].map(|i| force[i] - bias[i] - twin_force[i]);
    (f, f.iter().map(|x| x * x).sum::<f64>().sqrt())
}

/// Readings without force or grip after a correction before a new touch may count: a replan takes the
/// twin off the cabinet at once, while the real arm, behind it, goes on pressing for a while; that press
/// is the contact already answered, not a new one. A tenth of a second at the twin's rate.
pub const RELEASE_STEPS: usize = 6;

/// Whether the contact that caused the latest correction has ended.
#[derive(Clone, Debug)]
pub struct Release {
    pub contact_free: usize,
    pub released: bool,
}

impl Default for Release {
    fn default() -> Release {
        Release { contact_free: 0, released: true }
    }
}

impl Release {
    pub fn step(&mut self, contact: bool) {
        self.contact_free = if contact { 0 } else { self.contact_free + 1 };
        self.released |= self.contact_free >= RELEASE_STEPS;
    }

    /// A correction made on a touch leaves the arm pressed; one made on a grasp the robot lacks leaves
    /// nothing pressed, and the next touch is the one it looks for.
    pub fn after_correction(&mut self, placed_by_touch: bool) {
        self.released = !placed_by_touch;
        self.contact_free = 0;
    }
}

/// What a correction was, for its confirmation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The cabinet placed where a touch was felt: the next contact of the corrected twin must be felt.
    Touch,
    /// The cabinet moved to where the handle may be, after a grasp of air: a search step, which a
    /// grasp confirms, a touch supersedes, and a further grasp of air moves on.
    Probe,
    /// The grasp slipped where the cabinet was felt: grasped again in place; a grasp confirms it.
    Regrasp,
}

/// A correction waiting for the evidence that confirms it.
#[derive(Clone, Debug)]
pub struct Pending {
    pub record: usize,
    pub kind: Kind,
    /// When the corrected twin first touched the cabinet.
    pub twin_touched_at: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Confirmation {
    Waiting,
    Confirmed,
    /// The corrected twin touched the cabinet at this time, and the robot felt nothing since.
    Refuted {
        twin_touched_at: f64,
    },
}

/// The confirmation rule. A placement by touch: once the corrected twin touches, the robot must feel
/// it (`felt`: a force, its gripper gripping, or the net reading a touch) within `confirm_within` (s);
/// right after a replan from the start pose the twin touches nothing, so the press that caused the
/// correction cannot confirm it. A probe or a regrasp is confirmed only by the robot holding the bar
/// (`held`): a contact while the twin reaches for a handle farther than the real one is the real arm
/// meeting the cabinet early, not the handle where the twin has it.
pub fn confirmation(p: &mut Pending, t: f64, twin_touching: bool, felt: bool, held: bool, confirm_within: f64) -> Confirmation {
    match p.kind {
        Kind::Probe | Kind::Regrasp => {
            if held {
                Confirmation::Confirmed
            } else {
                Confirmation::Waiting
            }
        }
        Kind::Touch => {
            if !twin_touching {
                return Confirmation::Waiting;
            }
            if felt {
                return Confirmation::Confirmed;
            }
            let t0 = *p.twin_touched_at.get_or_insert(t);
            if t - t0 < confirm_within {
                Confirmation::Waiting
            } else {
                Confirmation::Refuted { twin_touched_at: t0 }
            }
        }
    }
}

/// The robot holds the bar at this reading: while the twin pulls, its gripper says it grips (stopped
/// short of a closing command), or the net is sure the drawer is being pulled. Believed as a grasp
/// only over a [`Streak`] of `persistence_missed_touch` readings: a slow gripper can stop for a moment
/// on its way shut, and the net can read a pull for a step where there is none.
pub fn held(gripping_flag: bool, sure: bool, measured: AbstractState, simulated: AbstractState) -> bool {
    simulated == AbstractState::PullingBack && (gripping_flag || (sure && measured == AbstractState::PullingBack))
}

/// Readings in a row for which something held.
#[derive(Clone, Debug, Default)]
pub struct Streak(pub usize);

impl Streak {
    pub fn step(&mut self, holds: bool) -> usize {
        self.0 = if holds { self.0 + 1 } else { 0 };
        self.0
    }
}

/// A rule's verdict on one reading.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Not a disagreement this rule judges.
    NotApplicable,
    Believed,
    Doubted(&'static str),
}

pub const NO_FORCE: &str = "a touch the twin lacks, without a force change above the calibrated noise";
pub const ANSWERED: &str = "a touch the latest correction answered: the corrected twin has not reached the cabinet yet";
pub const NO_MISS_REPORTED: &str = "a grasp the robot lacks, while the gripper reports no miss";
pub const NO_PLACEMENT: &str =
    "a touch the twin lacks that no placement within reach and within what the evidence allows explains";

/// A touch the twin lacks (the net sure of a touch, the twin touching nothing) is believed only with a
/// force change above the calibrated noise (`force_evidence`), and not while it is the contact the
/// latest correction answered (`answered`).
pub fn touch_verdict(
    sure: bool,
    measured: AbstractState,
    simulated: AbstractState,
    force_evidence: bool,
    answered: bool,
) -> Verdict {
    if !(sure && touching(measured) && !touching(simulated)) {
        Verdict::NotApplicable
    } else if !force_evidence {
        Verdict::Doubted(NO_FORCE)
    } else if answered {
        Verdict::Doubted(ANSWERED)
    } else {
        Verdict::Believed
    }
}

/// How the gripper reports a miss.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MissSource {
    /// Baxter's end-effector state, which has set `gripping` or `missed` this session: its `missed`.
    Flags { missed: bool, gripping: bool },
    /// Only the opening (a finger joint, or a gripper state that never sets the flags): the net, with
    /// the gripper settled (its still grasp of a thin bar and a grasp of air look alike while closing).
    Net { gripper_settled: bool },
}

/// A grasp the robot lacks is believed only while the twin pulls: a held handle then drags the
/// drawer's resistance into the measured force.
pub fn miss_verdict(sure: bool, measured: AbstractState, simulated: AbstractState, source: MissSource) -> Verdict {
    if simulated != AbstractState::PullingBack {
        return Verdict::NotApplicable;
    }
    let candidate = sure && !touching(measured);
    match source {
        MissSource::Flags { missed, gripping } => {
            if missed && !gripping {
                Verdict::Believed
            } else if candidate {
                Verdict::Doubted(NO_MISS_REPORTED)
            } else {
                Verdict::NotApplicable
            }
        }
        MissSource::Net { gripper_settled } => {
            if candidate && gripper_settled {
                Verdict::Believed
            } else {
                Verdict::NotApplicable
            }
        }
    }
}

/// Change of the measured gripper opening between the two halves of the window (fraction of the
/// stroke) below which the gripper counts as settled: three standard deviations of that difference
/// under Baxter's position noise (0.5 mm on a 20.8 mm stroke, four readings per half).
pub const GRIPPER_SETTLED: f32 = 0.05;

/// The gripper's opening (one value per reading, oldest first) has not changed between the window's
/// two halves.
pub fn gripper_settled(openings: &[f32]) -> bool {
    let n = openings.len();
    if n < 2 {
        return false;
    }
    let mean = |s: &[f32]| s.iter().sum::<f32>() / s.len() as f32;
    (mean(&openings[n / 2..]) - mean(&openings[..n / 2])).abs() <= GRIPPER_SETTLED
}

/// A run of believed readings. It survives one reading that is not believed: under a hard contact the
/// net's reading can flicker for one step (a sure touch, an unsure one, a sure one again), which is not
/// the end of the touch.
#[derive(Clone, Debug, Default)]
pub struct Run {
    pub believed: usize,
    pub lapsed: bool,
}

impl Run {
    /// The run's length after this reading.
    pub fn step(&mut self, believed: bool) -> usize {
        match (believed, self.believed > 0 && !self.lapsed) {
            (true, _) => self.believed += 1,
            (false, true) => self.lapsed = true,
            (false, false) => *self = Run::default(),
        }
        self.believed
    }
}

/// How many believed readings a disagreement needs: a touch the twin does not have is felt at once
/// (`touch`); a grasp the robot does not have may be the arm lagging behind the twin (`missed`).
pub fn persistence(early_touch: bool, touch: usize, missed: usize) -> usize {
    if early_touch {
        touch
    } else {
        missed
    }
}

/// What the module does once a disagreement is due.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Act {
    /// Nothing: the run is short, the drawer is open, or the module has handed back the nominal model.
    Wait,
    /// A grasp of air while a placement by touch waits for its confirmation: that placement is what the
    /// contact will confirm or refute.
    LeaveToConfirmation,
    /// Ask the corrections for a change.
    Correct,
    /// The corrections' budget is spent without one confirmed: the nominal model back, for good.
    GiveUp,
}

/// The acting rule: with `run` believed readings of `needed`, `made` corrections of at most `max`.
pub fn act(
    run: usize,
    needed: usize,
    drawer_done: bool,
    gave_up: bool,
    missed_while_touch_pending: bool,
    made: usize,
    max: usize,
) -> Act {
    if gave_up || drawer_done || run < needed {
        Act::Wait
    } else if missed_while_touch_pending {
        Act::LeaveToConfirmation
    } else if made >= max {
        Act::GiveUp
    } else {
        Act::Correct
    }
}
