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
    /// Per correction record, whether its undoing has been drawn.
    undone_drawn: Vec<bool>,
    /// The abstract state the Twin-Net read last (NaN before its first reading).
    measured_state: f64,
}

impl<'a> Viewed<'a> {
    pub fn new(view: &'a mut View, module: Option<&'a mut TwinModule>, env: usize) -> Viewed<'a> {
        Viewed { view, module, env, readings_seen: 0, corrections_seen: 0, undone_drawn: Vec::new(), measured_state: f64::NAN }
    }

    fn module_news(&mut self) -> anyhow::Result<()> {
        let Some(m) = self.module.as_deref() else { return Ok(()) };
        let states: Vec<String> = AbstractState::ALL.iter().map(|s| s.name().to_string()).collect();
        for r in &m.readings[self.readings_seen..] {
            self.measured_state = r.measured.index() as f64;
            let p: Vec<f64> = AbstractState::ALL.iter().map(|s| r.probabilities[s.index()] as f64).collect();
            self.view.plot(&format!("plots/env_{}/twin_net", self.env), &states, &p)?;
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
        self.undone_drawn.resize(m.log.len(), false);
        for (c, drawn) in m.log.iter().zip(self.undone_drawn.iter_mut()) {
            if let (Some(why), false) = (&c.undone_because, *drawn) {
                self.view.event(Level::Warn, &format!("env_{}: correction ({}) undone: {why}", self.env, c.correction))?;
                *drawn = true;
            }
        }
        Ok(())
    }
}

impl Observer for Viewed<'_> {
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()> {
        if let Some(m) = self.module.as_deref_mut() {
            m.observe(sample, twin)?;
        }
        self.view.at(sample.tick, sample.t);
        self.module_news()?;
        let state = *twin.state();
        let params = twin.params();
        self.view.environment(self.env, &state, &params)?;
        let scene = twin.env.scene.clone();
        let sources = ["measured".to_string(), "simulated".to_string()];
        let e = self.env;
        if sample.measured_q.len() == scene.arm_dofs.len() {
            let mut q = state.q;
            for (&d, &m) in scene.arm_dofs.iter().zip(sample.measured_q) {
                q[d] = m as f32;
            }
            if let Some(g) = sample.gripper {
                let dof = &scene.tree.dofs[scene.gripper_dof];
                q[scene.gripper_dof] = dof.lower + (g.position_percent as f32 / 100.0) * (dof.upper - dof.lower);
            }
            self.view.ghost(e, &q, &params)?;
            for (i, name) in sample.names.iter().enumerate() {
                self.view.plot(
                    &format!("plots/env_{e}/joint/{name}"),
                    &sources,
                    &[sample.measured_q[i], sample.simulated.q[i]],
                )?;
            }
        }
        let measured = sample.wrench.map(|w| w.force).unwrap_or([f64::NAN; 3]);
        for (k, axis) in ["fx", "fy", "fz"].iter().enumerate() {
            let path = format!("plots/env_{e}/force/{axis}");
            self.view.plot(&path, &sources, &[measured[k], sample.simulated.estimated_wrench[k]])?;
        }
        let states = [self.measured_state, sample.simulated.abstract_state.index() as f64];
        let names = ["measured (Twin-Net)".to_string(), "simulated".to_string()];
        self.view.plot(&format!("plots/env_{e}/abstract_state"), &names, &states)?;
        self.view.plot(&format!("plots/env_{e}/opening"), &["twin".to_string()], &[sample.simulated.opening])
    }

    fn end(&mut self, arrived: &[Feedback]) -> anyhow::Result<()> {
        if let Some(m) = self.module.as_deref_mut() {
            m.end(arrived)?;
        }
        self.module_news()?;
        self.view.finish()
    }
}
