//! The released code's shaped reward, term for term with the weights of `[task.reward]`, in the world
//! frame (whose x is the drawer's pull axis in the nominal scene).

use super::config::RewardConfig;
use super::observation::Features;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RewardTerms {
    pub dist: f32,
    pub rot: f32,
    pub around: f32,
    pub open: f32,
    pub finger: f32,
    pub action: f32,
    pub bonus: f32,
    pub total: f32,
}

pub fn reward(c: &RewardConfig, f: &Features, action: &[f32]) -> RewardTerms {
    let d = f.grasp_point - f.handle_point;
    let mut dist = (0.2 - d.z.abs()) + (0.4 - 2.0 * (d.x - c.dist_offset as f32).abs()) + (0.2 - d.y.abs());
    if dist > 0.6 {
        dist *= 2.0;
    }
    // Alignment: the approach axis against the drawer's pull axis, the finger axis with the vertical.
    let d1 = f.gripper_z.dot(-f.drawer_x);
    let d2 = f.gripper_y.dot(f.drawer_z);
    let signed_square = |v: f32| v.signum() * v * v;
    let rot = 0.5 * (signed_square(d1) + signed_square(d2));
    let straddles = f.left_point.z > f.handle_point.z && f.right_point.z < f.handle_point.z;
    let around = if straddles { 0.5 } else { 0.0 };
    let behind = d.x < 0.0 && d.x > -0.03;
    let finger = if behind && d.y.abs() < 0.07 && straddles {
        (0.07 - d.y.abs())
            + 2.0 * (0.04 - (f.left_point.z - f.handle_point.z).abs())
            + 2.0 * (0.04 - (f.right_point.z - f.handle_point.z).abs())
    } else {
        0.0
    };
    let action_sq: f32 = action.iter().map(|a| a * a).sum();
    let bonus = c.bonus.iter().find(|[above, _]| f.opening as f64 > *above).map_or(0.0, |[_, b]| *b as f32);
    let t = RewardTerms {
        dist: c.dist as f32 * dist,
        rot: c.rot as f32 * rot,
        around: c.around as f32 * around,
        open: c.open as f32 * f.opening,
        finger: c.finger as f32 * finger,
        action: -(c.action_penalty as f32) * action_sq,
        bonus,
        total: 0.0,
    };
    RewardTerms { total: t.dist + t.rot + t.around + t.open + t.finger + t.action + t.bonus, ..t }
}
