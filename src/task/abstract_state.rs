//! The abstract states the Twin-Net learns, from simulator truth: `NotGrasping` while the gripper
//! touches nothing of the cabinet (every contact slot's normal force at or below `contact_force`); once
//! it touches the handle or the drawer, `PullingBack` while the drawer opens faster than `pull_speed`,
//! else `Grasping` (just grasped, pressing on the handle, or holding a drawer that does not move).
//!
//! Touch, not the two pads closed on the bar, is what makes `Grasping`: the paper's Twin module keys on
//! the moment the real gripper touches the cabinet while the simulated one does not, and the measured
//! force shows a touch; which pad carries it, it cannot show.

use super::config::AbstractStateConfig;
use crate::physics::State;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum AbstractState {
    NotGrasping = 0,
    Grasping = 1,
    PullingBack = 2,
}

impl AbstractState {
    pub const ALL: [AbstractState; 3] = [AbstractState::NotGrasping, AbstractState::Grasping, AbstractState::PullingBack];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn from_index(i: usize) -> AbstractState {
        AbstractState::ALL[i.min(2)]
    }

    pub fn name(self) -> &'static str {
        match self {
            AbstractState::NotGrasping => "not_grasping",
            AbstractState::Grasping => "grasping",
            AbstractState::PullingBack => "pulling_back",
        }
    }
}

/// Every contact slot is a gripper shape against a cabinet shape, and unused slots carry no force.
pub fn abstract_state(c: &AbstractStateConfig, s: &State<f32>, opening_rate: f32) -> AbstractState {
    let touching = s.contact_force.iter().any(|&f| f as f64 > c.contact_force);
    if !touching {
        AbstractState::NotGrasping
    } else if opening_rate as f64 > c.pull_speed {
        AbstractState::PullingBack
    } else {
        AbstractState::Grasping
    }
}
