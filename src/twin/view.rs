//! The twin loop in the 3D view: the twin (its arm, cabinet and contacts), the measured arm beside it as
//! a translucent ghost, the measured and simulated forces and joints, both abstract states, the
//! Twin-Net's probabilities and the Twin module's corrections as events. It wraps the module so that
//! what the module read and changed on a tick is drawn on that tick.

use super::module::TwinModule;
use super::observer::{Observer, Sample};
use super::robot::Feedback;
use super::sim::TwinSim;
use crate::task::abstract_state::AbstractState;
use crate::view::{Level, View};

pub struct Viewed<'a> {
    pub view: &'a mut View,
    pub module: Option<&'a mut TwinModule>,
    /// The environment of the view this loop draws (transfer shows several cases side by side).
    env: usize,
    readings_seen: usize,
    corrections_seen: usize,
    undone_seen: usize,
}

impl<'a> Viewed<'a> {
    pub fn new(view: &'a mut View, module: Option<&'a mut TwinModule>, env: usize) -> Viewed<'a> {
        Viewed { view, module, env, readings_seen: 0, corrections_seen: 0, undone_seen: 0 }
    }

    fn module_news(&mut self) -> anyhow::Result<()> {
        let Some(m) = self.module.as_deref() else { return Ok(()) };
        for r in &m.readings[self.readings_seen..] {
            self.view.scalar(&format!("plots/env_{}/abstract_state/measured", self.env), r.measured.index() as f64)?;
            for s in AbstractState::ALL {
                self.view.scalar(&format!("plots/env_{}/twin_net/{}", self.env, s.name()), r.probabilities[s.index()] as f64)?;
            }
        }
        self.readings_seen = m.readings.len();
        for c in &m.log[self.corrections_seen..] {
            let text = format!(
                "env_{}: correction ({}): {} {:.4} -> {:.4}; the twin read {} where the robot was {} (p = {:.2})",
                self.env,
                c.correction,
                c.change.parameter,
                c.change.before,
                c.change.after,
                c.mismatch.simulated.name(),
                c.mismatch.measured.name(),
                c.mismatch.probabilities[c.mismatch.measured.index()]
            );
            self.view.event(Level::Warn, &text)?;
        }
        self.corrections_seen = m.log.len();
        let undone: Vec<&str> = m.log.iter().filter_map(|c| c.undone_because.as_deref()).collect();
        for why in &undone[self.undone_seen.min(undone.len())..] {
            self.view.event(Level::Warn, &format!("env_{}: correction undone: {why}", self.env))?;
        }
        self.undone_seen = undone.len();
        Ok(())
    }
}

impl Observer for Viewed<'_> {
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        if let Some(m) = self.module.as_deref_mut() {
            m.observe(sample, twin)?;
        }
        self.view.at(sample.tick, sample.t);
        let state = *twin.state();
        let params = twin.params();
        self.view.environment(self.env, &state, &params)?;
        let scene = twin.env.scene.clone();
        if sample.measured_q.len() == scene.arm_dofs.len() {
            let mut q = state.q;
            for (&d, &m) in scene.arm_dofs.iter().zip(sample.measured_q) {
                q[d] = m as f32;
            }
            if let Some(g) = sample.gripper {
                let dof = &scene.tree.dofs[scene.gripper_dof];
                q[scene.gripper_dof] = dof.lower + (g.position_percent as f32 / 100.0) * (dof.upper - dof.lower);
            }
            self.view.ghost(self.env, &q, &params)?;
            for (i, name) in sample.names.iter().enumerate() {
                self.view.scalar(&format!("plots/env_{}/joints/{name}/measured", self.env), sample.measured_q[i])?;
                self.view.scalar(&format!("plots/env_{}/joints/{name}/simulated", self.env), sample.simulated.q[i])?;
            }
        }
        if let Some(w) = sample.wrench {
            let f = w.force.map(|v| v as f32);
            self.view.series(&format!("plots/env_{}/force/measured", self.env), &[("fx", f[0]), ("fy", f[1]), ("fz", f[2])])?;
        }
        let e = sample.simulated.estimated_wrench.map(|v| v as f32);
        self.view.series(&format!("plots/env_{}/force/simulated", self.env), &[("fx", e[0]), ("fy", e[1]), ("fz", e[2])])?;
        self.view.scalar(
            &format!("plots/env_{}/abstract_state/simulated", self.env),
            sample.simulated.abstract_state.index() as f64,
        )?;
        self.module_news()
    }

    fn end(&mut self, arrived: &[Feedback]) -> anyhow::Result<()> {
        if let Some(m) = self.module.as_deref_mut() {
            m.end(arrived)?;
        }
        self.module_news()?;
        self.view.finish()
    }
}
