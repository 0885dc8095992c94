//! The Twin-Net's dataset, made on the batched simulator: episodes of the scripted demonstration (and,
//! given one, of a trained policy) under the task's full randomisation, each driven by a belief about the
//! handle that is off by a random amount along the approach axis, so that the dataset holds what the
//! Twin module will meet: touching the cabinet early, closing on air, grasping and pulling. Each control
//! step gives a condensed observation made from the simulator as a robot would measure it (force noise
//! and bias, joint noise, latency, a handle of random size) and its label, the simulator's abstract state.

use super::condensed::{Condenser, Measured, CONDENSED_DIM};
use super::config::DatasetConfig;
use crate::backend::random::{Draws, Stream};
use crate::physics::math::Vec3;
use crate::task::abstract_state::AbstractState;
use crate::task::observation::{shift_handle, OBS_DIM};
use crate::task::CabinetEnv;

/// One episode: condensed observations as measured (latency applied) and the simulator's labels.
#[derive(Clone, Debug)]
pub struct Episode {
    pub observations: Vec<[f32; CONDENSED_DIM]>,
    pub labels: Vec<AbstractState>,
    /// The belief error along world x (m) and who drove the arm.
    pub belief_error: f32,
    pub by_policy: bool,
}

/// A batch policy: observations (rows of `OBS_DIM`) in, actions (rows of the task's action size) out.
pub type BatchPolicy<'a> = dyn FnMut(&[f32]) -> anyhow::Result<Vec<f32>> + 'a;

/// What each environment's current episode adds to the simulator's truth.
struct EpisodeDraw {
    rng: Draws,
    error: Vec3<f32>,
    bias: [f32; 3],
    latency: usize,
    by_policy: bool,
    robot: RobotDraw,
    raw: Vec<[f32; CONDENSED_DIM]>,
    labels: Vec<AbstractState>,
}

/// The episode's robot: how it senses and follows, beyond the simulator (see `DatasetConfig`), and the
/// filters' states.
struct RobotDraw {
    drift_step: f32,
    drift: [f32; 3],
    inertial_mass: f32,
    velocity_lag: f32,
    gripper_scale: f32,
    gripper_offset: f32,
    gripper_lag: f32,
    velocity: Option<[f32; 3]>,
    filtered_velocity: [f32; 3],
    filtered_opening: Option<f32>,
}

impl RobotDraw {
    fn draw(c: &DatasetConfig, rng: &mut Draws) -> RobotDraw {
        RobotDraw {
            drift_step: uniform(rng, 0.0, c.force_drift),
            drift: [0.0; 3],
            inertial_mass: uniform(rng, -c.inertial_mass, c.inertial_mass),
            velocity_lag: uniform(rng, 0.0, c.velocity_lag),
            gripper_scale: uniform(rng, c.gripper_scale[0], c.gripper_scale[1]),
            gripper_offset: uniform(rng, -c.gripper_offset, c.gripper_offset),
            gripper_lag: uniform(rng, 0.0, c.gripper_lag),
            velocity: None,
            filtered_velocity: [0.0; 3],
            filtered_opening: None,
        }
    }

    /// One condensed observation of the simulator as this robot would report it. The inertial force
    /// uses the true end-effector acceleration; the velocity the net sees is the lagged one.
    fn sense(&mut self, o: &mut [f32; CONDENSED_DIM], rng: &mut Draws, dt: f32) {
        let v = [o[3], o[4], o[5]];
        let a = self.velocity.map_or([0.0; 3], |p| [0, 1, 2].map(|i| (v[i] - p[i]) / dt));
        if self.velocity.is_none() {
            self.filtered_velocity = v;
        }
        self.velocity = Some(v);
        let follow = |lag: f32| if lag > 0.0 { 1.0 - (-dt / lag).exp() } else { 1.0 };
        let (kv, kg) = (follow(self.velocity_lag), follow(self.gripper_lag));
        for i in 0..3 {
            self.drift[i] += self.drift_step * dt.sqrt() * rng.normal();
            o[i] += self.drift[i] - self.inertial_mass * a[i];
            self.filtered_velocity[i] += kv * (v[i] - self.filtered_velocity[i]);
            o[3 + i] = self.filtered_velocity[i];
        }
        let opening = self.gripper_offset + self.gripper_scale * o[6];
        let f = self.filtered_opening.get_or_insert(opening);
        *f += kg * (opening - *f);
        o[6] = f.clamp(0.0, 1.0);
    }
}

fn uniform(d: &mut Draws, lo: f64, hi: f64) -> f32 {
    (lo + (hi - lo) * d.uniform() as f64) as f32
}

fn draw_episode(c: &DatasetConfig, seed: u64, env: u32, episode: u32, with_policy: bool) -> (EpisodeDraw, f32) {
    let mut rng = Draws::new(seed, env, episode, Stream::Twin);
    let exact = rng.uniform() < c.exact_belief_share as f32;
    let ex = uniform(&mut rng, -c.belief_error, c.belief_error);
    let ey = uniform(&mut rng, -c.lateral_belief_error, c.lateral_belief_error);
    let error = if exact { Vec3::new(0.0, 0.0, 0.0) } else { Vec3::new(ex, ey, 0.0) };
    let bias = [0; 3].map(|_| c.force_bias as f32 * rng.normal());
    let latency = ((rng.uniform() * (c.latency_steps + 1) as f32) as usize).min(c.latency_steps);
    let by_policy = with_policy && rng.uniform() < c.policy_share as f32;
    let radius_scale = uniform(&mut rng, c.handle_radius_scale[0], c.handle_radius_scale[1]);
    let robot = RobotDraw::draw(c, &mut rng);
    (EpisodeDraw { rng, error, bias, latency, by_policy, robot, raw: Vec::new(), labels: Vec::new() }, radius_scale)
}

fn finish(d: EpisodeDraw) -> Episode {
    let observations = (0..d.raw.len()).map(|t| d.raw[t.saturating_sub(d.latency)]).collect();
    Episode { observations, labels: d.labels, belief_error: d.error.x, by_policy: d.by_policy }
}

/// `episodes` episodes in each of `env`'s environments (from their first episode); `policy`, if given,
/// drives `policy_share` of them. `seed` keys the beliefs and the sensor noise. `progress` is told the
/// steps done.
pub fn generate(
    env: &mut CabinetEnv,
    c: &DatasetConfig,
    episodes: usize,
    seed: u64,
    mut policy: Option<&mut BatchPolicy>,
    progress: &dyn Fn(u64),
) -> anyhow::Result<Vec<Episode>> {
    let envs = env.envs();
    anyhow::ensure!(episodes > 0, "twin dataset: episodes must be positive");
    let mut obs = env.reset_all()?;
    let scene = env.scene.clone();
    let condenser = Condenser::new(scene.clone(), &env.params.get(0));
    let nominal_radius = env.params.get(0).handle_radius;
    let with_policy = policy.is_some();
    let mut draws: Vec<EpisodeDraw> = Vec::with_capacity(envs);
    for e in 0..envs {
        let (d, scale) = draw_episode(c, seed, e as u32, 0, with_policy);
        let mut p = env.params.get(e);
        p.handle_radius = nominal_radius * scale;
        env.params.set(e, &p);
        draws.push(d);
    }
    env.engine.set_params(&env.params)?;
    let k = env.action_dim();
    let dt = env.control_dt();
    let mut done_episodes = vec![0usize; envs];
    let mut out = Vec::with_capacity(envs * episodes);
    let steps = episodes * env.task.episode_steps;
    for step in 0..steps {
        let errors: Vec<Vec3<f32>> = draws.iter().map(|d| d.error).collect();
        let mut actions = env.demo_actions_believing(&errors)?;
        if let Some(policy) = policy.as_deref_mut() {
            let mut believed: Vec<f32> = Vec::with_capacity(envs * OBS_DIM);
            for (e, o) in obs.iter().enumerate() {
                let mut o = *o;
                shift_handle(env.task.preset, &env.last_features[e].base, errors[e], &mut o);
                believed.extend_from_slice(&o);
            }
            let acted = policy(&believed)?;
            anyhow::ensure!(acted.len() == envs * k, "twin dataset: the policy gave {} actions for {envs} x {k}", acted.len());
            for e in (0..envs).filter(|&e| draws[e].by_policy) {
                actions[e * k..(e + 1) * k].copy_from_slice(&acted[e * k..(e + 1) * k]);
            }
        }
        let result = env.step(&actions)?;
        let state = env.engine.read_state()?;
        let mut changed = false;
        for e in 0..envs {
            if result.done[e] {
                // The step that ended the episode reset the environment: its state is the next
                // episode's, so the last label has no measurement and is dropped.
                let next = done_episodes[e] as u32 + 1;
                let (fresh, scale) = draw_episode(c, seed, e as u32, next, with_policy);
                let old = std::mem::replace(&mut draws[e], fresh);
                if done_episodes[e] < episodes {
                    out.push(finish(old));
                }
                done_episodes[e] += 1;
                let mut p = env.params.get(e);
                p.handle_radius = nominal_radius * scale;
                env.params.set(e, &p);
                changed = true;
                continue;
            }
            let s = state.get(e);
            let d = &mut draws[e];
            let mut noise = |std: f64| std as f32 * d.rng.normal();
            let w = &s.estimated_wrench;
            let force = [0, 1, 2].map(|i| (w[i] + d.bias[i] + noise(c.force_noise)) as f64);
            let arm_q: Vec<f64> = scene.arm_dofs.iter().map(|&j| (s.q[j] + noise(c.position_noise)) as f64).collect();
            let arm_qd: Vec<f64> = scene.arm_dofs.iter().map(|&j| (s.qd[j] + noise(c.velocity_noise)) as f64).collect();
            let g = scene.gripper_dof;
            let gripper_opening = condenser.gripper_fraction((s.q[g] + noise(c.position_noise)) as f64);
            let gripper_command = condenser.gripper_fraction(s.q_target[g] as f64);
            let mut o = condenser.condense(&Measured { force, arm_q: &arm_q, arm_qd: &arm_qd, gripper_opening, gripper_command });
            d.robot.sense(&mut o, &mut d.rng, dt);
            d.raw.push(o);
            d.labels.push(result.info[e].abstract_state);
        }
        if changed {
            env.engine.set_params(&env.params)?;
        }
        obs = result.obs;
        progress(step as u64 + 1);
    }
    Ok(out)
}

/// Samples per class.
pub fn class_counts(episodes: &[Episode]) -> [usize; 3] {
    let mut n = [0; 3];
    for e in episodes {
        for l in &e.labels {
            n[l.index()] += 1;
        }
    }
    n
}
