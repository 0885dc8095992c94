//! The twin simulator: one environment of the task on the CPU, nominal (no randomisation), stepped by
//! the policy at the task's control rate (60 Hz). The loop commands the robot at its own rate (100 Hz):
//! the simulator is kept at or just ahead of the loop's clock and the command at a tick is the simulated
//! arm's joint positions interpolated linearly between the two control steps around that tick, so the
//! real arm sees a smooth 100 Hz trajectory with no added lag, not a 60 Hz staircase.

use super::policy::Policy;
use crate::backend::{AdapterKind, BackendKind};
use crate::physics::ModelConfig;
use crate::physics::{Params, State};
use crate::task::abstract_state::AbstractState;
use crate::task::observation::OBS_DIM;
use crate::task::CabinetEnv;
use crate::task::TaskConfig;

/// The simulated side of one sample.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Simulated {
    /// Simulated time of the latest control step (s since the policy started) and its index.
    pub time: f64,
    pub step: usize,
    /// Arm joint positions and velocities of the latest control step (rad, rad/s).
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub gripper_percent: f64,
    pub opening: f64,
    pub abstract_state: AbstractState,
    /// Contact wrench on the gripper and Baxter's estimate of it from joint torques, robot base frame.
    pub contact_wrench: [f64; 6],
    pub estimated_wrench: [f64; 6],
}

pub struct TwinSim {
    pub env: CabinetEnv,
    pub arm_names: Vec<String>,
    dt: f64,
    steps: usize,
    /// The step at which the current plan began (0, or the step of the latest correction).
    episode_start: usize,
    /// The task's start pose of the arm (rad, arm order).
    start: Vec<f64>,
    max_steps: usize,
    obs: [f32; OBS_DIM],
    prev: State<f32>,
    state: State<f32>,
    abstract_state: AbstractState,
}

impl TwinSim {
    /// The twin of `model`'s scene with its nominal parameters, running `task` (not randomised).
    pub fn new(model: &ModelConfig, task: &TaskConfig) -> anyhow::Result<TwinSim> {
        let mut task = task.clone();
        task.randomization.enabled = false;
        let mut env = CabinetEnv::new(model, &task, BackendKind::Cpu, AdapterKind::Hardware, 1, 0)?;
        // The twin's drives hold the policy's targets under the twin's model, as the loop's commands
        // hold the twin's poses on the robot: the policy meets the arm it was trained on.
        env.holds_pose = true;
        let obs = env.reset_all()?[0];
        let state = env.engine.read_state()?.get(0);
        let arm_names = env.scene.arm_dofs.iter().map(|&d| env.scene.tree.dofs[d].name.clone()).collect();
        let start = env.scene.arm_dofs.iter().map(|&d| state.q[d] as f64).collect();
        Ok(TwinSim {
            arm_names,
            dt: model.physics.control_dt,
            steps: 0,
            episode_start: 0,
            start,
            // Stop one step short of the episode's end so the environment does not reset itself.
            max_steps: task.episode_steps.saturating_sub(1),
            obs,
            prev: state,
            state,
            abstract_state: AbstractState::NotGrasping,
            env,
        })
    }

    pub fn control_dt(&self) -> f64 {
        self.dt
    }

    /// The arm's joint positions the episode starts from (rad).
    pub fn start_pose(&self) -> Vec<f64> {
        self.start.clone()
    }

    /// The policy has used up its episode (counted from its latest replan); the simulator holds its last
    /// state.
    pub fn finished(&self) -> bool {
        self.steps - self.episode_start >= self.max_steps
    }

    /// The twin's drawer is fully open ([`crate::task::drawer_fully_open`]): the task is done. A
    /// policy that pulls on only loads the drawer's end stop: the learned one, trained to pull as far
    /// as the drawer goes, then takes the wrench past Baxter's 100 N limit.
    pub fn drawer_fully_open(&self) -> bool {
        crate::task::drawer_fully_open(&self.env.scene, &self.state.q)
    }

    /// The latest control step's full simulator state.
    pub fn state(&self) -> &State<f32> {
        &self.state
    }

    /// After a correction of the parameters: the episode starts over (see `CabinetEnv::replan`) with
    /// the twin's arm put where the real arm is (`arm`, rad, arm order), so that the twin touches where
    /// the robot touches and the next commands start from the real pose, with a full episode ahead of
    /// the policy. Simulated time runs on.
    pub fn replan(&mut self, arm: Option<&[f64]>) -> anyhow::Result<()> {
        let arm: Option<Vec<f32>> = arm.map(|q| q.iter().map(|&v| v as f32).collect());
        self.obs = self.env.replan(0, arm.as_deref())?;
        self.state = self.env.engine.read_state()?.get(0);
        self.prev = self.state;
        self.abstract_state = AbstractState::NotGrasping;
        self.episode_start = self.steps;
        Ok(())
    }

    fn arm(&self, v: &[f32]) -> Vec<f64> {
        self.env.scene.arm_dofs.iter().map(|&d| v[d] as f64).collect()
    }

    /// Steps the policy until the simulator's time reaches `t` (s since the policy started).
    pub fn advance_to(&mut self, t: f64, policy: &mut dyn Policy) -> anyhow::Result<()> {
        while (self.steps as f64) * self.dt < t && !self.finished() {
            let action = policy.act(&self.obs, &mut self.env)?;
            let out = self.env.step(&action)?;
            self.obs = out.obs[0];
            self.abstract_state = out.info[0].abstract_state;
            self.prev = self.state;
            self.state = self.env.engine.read_state()?.get(0);
            self.steps += 1;
        }
        Ok(())
    }

    /// The simulated arm's joint positions at `t`, interpolated between the control steps around it.
    pub fn arm_positions_at(&self, t: f64) -> Vec<f64> {
        let t1 = self.steps as f64 * self.dt;
        let w = if self.steps == 0 { 1.0 } else { (1.0 - (t1 - t) / self.dt).clamp(0.0, 1.0) };
        let (a, b) = (self.arm(&self.prev.q), self.arm(&self.state.q));
        a.iter().zip(&b).map(|(a, b)| a + (b - a) * w).collect()
    }

    /// The full DOF vector of the latest step with the arm's joints at `arm` (rad, arm order).
    fn pose_with_arm(&self, arm: &[f64]) -> [f32; crate::physics::tree::MAX_DOFS] {
        let mut q = self.state.q;
        for (&d, &a) in self.env.scene.arm_dofs.iter().zip(arm) {
            q[d] = a as f32;
        }
        q
    }

    /// The command that holds the arm at `arm` (rad, arm order) on a robot that is the twin's model:
    /// the pose plus the model's holding offset ([`crate::physics::inverse::holding_offset`]), so that
    /// where the model's compensation leaves weight to the servos (a payload, a compensation gain off
    /// 1) or its encoders are offset, the real arm settles where the twin's arm is rather than below
    /// it. Where the offset is zero (the nominal model) the command is `arm` itself, to the bit.
    pub fn holding_command(&self, arm: &[f64]) -> Vec<f64> {
        let offset = crate::physics::inverse::holding_offset(&self.env.scene, &self.params(), &self.pose_with_arm(arm));
        self.env.scene.arm_dofs.iter().zip(arm).map(|(&d, &a)| if offset[d] == 0.0 { a } else { a + offset[d] as f64 }).collect()
    }

    /// The end-effector point (world frame, m) with the arm at `arm` (rad, arm order).
    pub fn hand_position(&self, arm: &[f64]) -> [f64; 3] {
        use crate::physics::kinematics::{forward_kinematics, Kinematics};
        let (scene, p) = (&self.env.scene, self.params());
        let roots = [crate::physics::step::base_transform(&p.robot_base), crate::physics::step::base_transform(&p.cabinet_base)];
        let mut kin = Kinematics::default();
        forward_kinematics(&scene.tree, &roots, &self.pose_with_arm(arm), &mut kin);
        kin.x[scene.endpoint_body].point(scene.endpoint_local).to_array().map(|v| v as f64)
    }

    /// The gripper target of the latest step as Baxter's percentage (0 closed, 100 open).
    pub fn gripper_percent(&self) -> f64 {
        let g = &self.env.scene.tree.dofs[self.env.scene.gripper_dof];
        let t = self.state.q_target[self.env.scene.gripper_dof];
        (100.0 * (t - g.lower) / (g.upper - g.lower)).clamp(0.0, 100.0) as f64
    }

    pub fn simulated(&self) -> Simulated {
        let s = &self.state;
        let w = |v: &[f32; 6]| v.map(|x| x as f64);
        Simulated {
            time: self.steps as f64 * self.dt,
            step: self.steps,
            q: self.arm(&s.q),
            qd: self.arm(&s.qd),
            gripper_percent: self.gripper_percent(),
            opening: s.q[self.env.scene.drawer_dof] as f64,
            abstract_state: self.abstract_state,
            contact_wrench: w(&s.contact_wrench),
            estimated_wrench: w(&s.estimated_wrench),
        }
    }

    /// The twin's parameters, for an observer that corrects them (the Twin module).
    pub fn params(&self) -> Params<f32> {
        self.env.params.get(0)
    }

    pub fn set_params(&mut self, p: &Params<f32>) -> anyhow::Result<()> {
        self.env.params.set(0, p);
        self.env.engine.set_params(&self.env.params)
    }
}
