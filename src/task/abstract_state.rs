//! The abstract states the Twin-Net learns, from simulator truth: `NotGrasping` unless both finger pads
//! press on the handle (normal force above `contact_force`); then `PullingBack` while the drawer opens
//! faster than `pull_speed`, else `Grasping` (just grasped, or holding a drawer that does not move).

use super::config::AbstractStateConfig;
use super::observation::TaskFrames;
use crate::physics::State;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[repr(u8)]
pub enum AbstractState {
    NotGrasping = 0,
    Grasping = 1,
    PullingBack = 2,
}

pub fn abstract_state(c: &AbstractStateConfig, frames: &TaskFrames, s: &State<f32>, opening_rate: f32) -> AbstractState {
    let pressed = |slot: usize| s.contact_force[slot] as f64 > c.contact_force;
    if !(pressed(frames.left_pad_slot) && pressed(frames.right_pad_slot)) {
        AbstractState::NotGrasping
    } else if opening_rate as f64 > c.pull_speed {
        AbstractState::PullingBack
    } else {
        AbstractState::Grasping
    }
}
