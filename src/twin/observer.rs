//! Observers of the twin loop: each gets every control tick's measured sample beside the simulated one,
//! and the twin simulator itself, so that an observer can correct its parameters (the Twin module does;
//! the session log only records).

use super::robot::{Feedback, GripperFeedback, JointFeedback, WrenchFeedback};
use super::sim::{Simulated, TwinSim};

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The slow move of the arm to the simulator's start pose.
    Approach,
    /// The policy runs in the simulator and the arm follows.
    Policy,
}

/// One control tick as the observers see it.
pub struct Sample<'a> {
    pub tick: u64,
    /// Loop clock (s) when the command was sent.
    pub t: f64,
    pub phase: Phase,
    /// Arm joint names (the model's) and the positions just commanded (rad), after the safety clamps.
    pub names: &'a [String],
    pub command: &'a [f64],
    pub gripper_percent: f64,
    /// What arrived since the previous tick, in arrival order.
    pub arrived: &'a [Feedback],
    /// The latest joint state and the model arm joints' positions and velocities taken from it.
    pub joints: Option<&'a JointFeedback>,
    pub measured_q: &'a [f64],
    pub measured_qd: &'a [f64],
    pub wrench: Option<&'a WrenchFeedback>,
    /// The latest end-effector state of the gripper, if the robot sends one.
    pub gripper: Option<&'a GripperFeedback>,
    pub simulated: &'a Simulated,
}

pub trait Observer {
    fn observe(&mut self, sample: &Sample, twin: &mut TwinSim) -> anyhow::Result<()>;
    /// What arrived after the last command (the sample that made a safety stop, say), at the end.
    fn end(&mut self, _arrived: &[Feedback]) -> anyhow::Result<()> {
        Ok(())
    }
}

/// What went out and what came in, with stamps, in order.
#[derive(Clone, Debug, serde::Serialize)]
pub enum Event {
    Command { t: f64, names: Vec<String>, positions: Vec<f64> },
    Gripper { t: f64, percent: f64 },
    Feedback(Feedback),
}

/// One row per tick of the session: command, measurement and simulation side by side.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TickRow {
    pub tick: u64,
    pub t: f64,
    pub phase: Phase,
    pub command: Vec<f64>,
    pub gripper_percent: f64,
    pub measured_q: Vec<f64>,
    pub measured_force: [f64; 3],
    pub sim_time: f64,
    pub sim_q: Vec<f64>,
    pub sim_opening: f64,
    pub sim_abstract_state: crate::task::abstract_state::AbstractState,
    pub sim_estimated_force: [f64; 3],
}

/// The logger: keeps the whole session in memory (a minute at 100 Hz is a few megabytes) and writes it
/// to the run folder at the end.
#[derive(Default)]
pub struct SessionLog {
    pub names: Vec<String>,
    pub events: Vec<Event>,
    pub ticks: Vec<TickRow>,
    last_gripper: Option<f64>,
}

impl Observer for SessionLog {
    fn observe(&mut self, s: &Sample, _twin: &mut TwinSim) -> anyhow::Result<()> {
        if self.names.is_empty() {
            self.names = s.names.to_vec();
        }
        self.events.extend(s.arrived.iter().cloned().map(Event::Feedback));
        self.events.push(Event::Command { t: s.t, names: s.names.to_vec(), positions: s.command.to_vec() });
        if self.last_gripper != Some(s.gripper_percent) {
            self.events.push(Event::Gripper { t: s.t, percent: s.gripper_percent });
            self.last_gripper = Some(s.gripper_percent);
        }
        let sim = s.simulated;
        self.ticks.push(TickRow {
            tick: s.tick,
            t: s.t,
            phase: s.phase,
            command: s.command.to_vec(),
            gripper_percent: s.gripper_percent,
            measured_q: s.measured_q.to_vec(),
            measured_force: s.wrench.map(|w| w.force).unwrap_or([f64::NAN; 3]),
            sim_time: sim.time,
            sim_q: sim.q.clone(),
            sim_opening: sim.opening,
            sim_abstract_state: sim.abstract_state,
            sim_estimated_force: [sim.estimated_wrench[0], sim.estimated_wrench[1], sim.estimated_wrench[2]],
        });
        Ok(())
    }

    fn end(&mut self, arrived: &[Feedback]) -> anyhow::Result<()> {
        self.events.extend(arrived.iter().cloned().map(Event::Feedback));
        Ok(())
    }
}

impl SessionLog {
    /// `session.csv`: one row per tick (command, measured, simulated).
    pub fn ticks_csv(&self) -> String {
        let mut out = String::from("tick,t,phase");
        for prefix in ["cmd", "meas", "sim"] {
            for n in &self.names {
                out += &format!(",{prefix}.{n}");
            }
        }
        out += ",gripper_percent,meas.fx,meas.fy,meas.fz,sim.fx,sim.fy,sim.fz,sim_time,sim_opening,sim_state\n";
        for r in &self.ticks {
            let phase = match r.phase {
                super::observer::Phase::Approach => "approach",
                super::observer::Phase::Policy => "policy",
            };
            out += &format!("{},{:.6},{phase}", r.tick, r.t);
            for v in r.command.iter().chain(&r.measured_q).chain(&r.sim_q) {
                out += &format!(",{v:.6}");
            }
            out += &format!(",{:.2}", r.gripper_percent);
            for v in r.measured_force.iter().chain(&r.sim_estimated_force) {
                out += &format!(",{v:.4}");
            }
            out += &format!(",{:.4},{:.5},{:?}\n", r.sim_time, r.sim_opening, r.sim_abstract_state);
        }
        out
    }
}
