//! The diagnosis in the 3D view: at each measured sample, the model's replay of the recorded commands
//! (the nominal model in `env_0`, the corrected one in `env_1`) with the measured arm beside each as a
//! translucent ghost, and every channel's measured, nominal and corrected signal as one plot.

use super::fit::Search;
use super::replay::{Replay, Signals};
use crate::physics::Params;
use crate::view::{Level, View};

/// Draws the whole recording; `nominal`: the model's parameters (the arm's base and the cabinet, which
/// both replays share: the effects change the arm's dynamics, not where things stand).
pub fn draw(view: &mut View, replay: &Replay, search: &Search, nominal: &Params<f32>) -> anyhow::Result<()> {
    let scene = replay.scene.clone();
    let layout = &replay.layout;
    anyhow::ensure!(
        layout.joints == scene.arm_dofs.len(),
        "view: the recording has {} arm joints, the model {}",
        layout.joints,
        scene.arm_dofs.len()
    );
    let drawer = layout.names.iter().position(|n| n == "drawer");
    let mut rest = *replay.initial();
    rest.contact_force = [0.0; crate::physics::scene::MAX_CONTACTS];
    let q_of = |signals: &Signals, i: usize| {
        let mut q = rest.q;
        for (k, &d) in scene.arm_dofs.iter().enumerate() {
            q[d] = signals[i][k] as f32;
        }
        if let Some(c) = drawer.filter(|&c| signals[i][c].is_finite()) {
            q[scene.drawer_dof] = signals[i][c] as f32;
        }
        q
    };
    let lines = ["measured", "nominal", "corrected"].map(String::from);
    view.at(0, replay.t.first().copied().unwrap_or(0.0));
    view.event(
        Level::Info,
        "env_0: the nominal model's replay; env_1: the corrected model's; the measured arm translucent in both",
    )?;
    for (i, &t) in replay.t.iter().enumerate() {
        view.at(i as u64, t);
        let measured = q_of(&replay.recorded, i);
        for (e, predicted) in [&search.baseline.predicted, &search.model.predicted].into_iter().enumerate() {
            let mut s = rest;
            s.q = q_of(predicted, i);
            view.environment(e, &s, nominal)?;
            view.ghost(e, &measured, nominal)?;
        }
        for (c, name) in layout.names.iter().enumerate() {
            let values = [&replay.recorded, &search.baseline.predicted, &search.model.predicted].map(|s| s[i][c]);
            view.plot(&format!("plots/{name}"), &lines, &values)?;
        }
    }
    view.finish()
}
