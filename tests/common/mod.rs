//! Helpers shared by the solver tests.
#![allow(dead_code)]

use simtwin::config::Config;
use simtwin::physics::kinematics::{forward_kinematics, Kinematics};
use simtwin::physics::math::{Transform, Vec3};
use simtwin::physics::step::base_transform;
use simtwin::physics::{control_step, Params, Scene, State};

pub struct World {
    pub cfg: Config,
    pub scene: Scene<f32>,
    pub params: Params<f32>,
    pub h: f32,
}

impl World {
    pub fn new() -> World {
        let cfg = Config::default_embedded();
        let (scene, params) = cfg.model.build().unwrap();
        let h = cfg.model.physics.physics_dt() as f32;
        World { cfg, scene, params, h }
    }

    pub fn roots(&self, p: &Params<f32>) -> [Transform<f32>; 2] {
        [base_transform(&p.robot_base), base_transform(&p.cabinet_base)]
    }

    pub fn steps(&self, p: &Params<f32>, s: &mut State<f32>, n: usize) {
        for _ in 0..n {
            control_step(&self.scene, p, s, self.h, self.cfg.model.physics.substeps).unwrap();
        }
    }

    pub fn seconds(&self, t: f64) -> usize {
        (t / self.cfg.model.physics.control_dt).round() as usize
    }

    pub fn kinematics(&self, p: &Params<f32>, q: &[f32]) -> Kinematics<f32> {
        let mut kin = Kinematics::default();
        forward_kinematics(&self.scene.tree, &self.roots(p), q, &mut kin);
        kin
    }

    /// The handle bar's centre in the frame of the gripper body: constant while the grasp holds.
    pub fn handle_in_gripper(&self, p: &Params<f32>, q: &[f32]) -> Vec3<f32> {
        let kin = self.kinematics(p, q);
        let h = self.scene.handle_collider.unwrap();
        let c = &self.scene.colliders[h];
        let handle = kin.x[c.body].compose(&c.pose).pos;
        kin.x[self.scene.endpoint_body].inv_point(handle)
    }

    /// Gripper open around the handle, then closed and settled for `settle` seconds.
    pub fn grasp(&self, p: &Params<f32>, settle: f64) -> State<f32> {
        let (q, ep, er) = self.scene.grasp_configuration(&self.roots(p), &self.scene.reset_configuration(), 0.015);
        assert!(ep < 1e-4 && er < 1e-3, "grasp IK did not converge: {ep} m, {er} rad");
        let mut s = State::at_rest(&q);
        s.q_target[self.scene.gripper_dof] = 0.0;
        self.steps(p, &mut s, self.seconds(settle));
        s
    }
}

pub mod ci;

/// A software adapter for the shader tests; without one the caller returns ([`ci::missing`]: a
/// failure under CI).
#[track_caller]
pub fn software() -> Option<std::sync::Arc<simtwin::backend::gpu::GpuContext>> {
    use simtwin::backend::gpu::{AdapterChoice, GpuContext};
    match GpuContext::new(AdapterChoice::Software) {
        Ok(c) => Some(c),
        Err(e) => {
            let test = std::thread::current().name().unwrap_or("shader test").to_string();
            ci::missing(&test, &format!("no software Vulkan adapter ({e})"), "apt-get install mesa-vulkan-drivers");
            None
        }
    }
}

use glam::{DQuat, DVec3};

/// splitmix64: tiny, deterministic, good enough to spread poses.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn vec_in(&mut self, half: DVec3) -> DVec3 {
        DVec3::new(self.range(-half.x, half.x), self.range(-half.y, half.y), self.range(-half.z, half.z))
    }
    /// A uniformly random rotation: a uniform point of the 4-ball, normalised.
    pub fn quat(&mut self) -> DQuat {
        loop {
            let q = DQuat::from_xyzw(self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0));
            let n2 = q.length_squared();
            if n2 > 1e-4 && n2 <= 1.0 {
                return q.normalize();
            }
        }
    }
    /// A rotation by quarter turns only: shapes aligned with each other's axes (flat, level contacts).
    pub fn aligned(&mut self) -> DQuat {
        let turn = |k: u64| k as f64 * std::f64::consts::FRAC_PI_2;
        let q = DQuat::from_rotation_x(turn(self.next_u64() % 4)) * DQuat::from_rotation_y(turn(self.next_u64() % 4));
        q * DQuat::from_rotation_z(turn(self.next_u64() % 4))
    }
}

/// The finger pad (half extents) and the handle bar (radius, half length) of the shipped assets.
pub const PAD: DVec3 = DVec3::new(0.005, 0.00675, 0.056);
pub const HANDLE_R: f64 = 0.0108;
pub const HANDLE_HL: f64 = 0.073;

/// Even samples: the finger pad; odd ones: a generic box.
pub fn box_size(rng: &mut Rng, i: usize) -> DVec3 {
    if i % 2 == 0 {
        PAD
    } else {
        DVec3::new(rng.range(0.005, 0.1), rng.range(0.005, 0.1), rng.range(0.005, 0.1))
    }
}

/// Even samples: the handle; odd ones: a generic capsule (down to a sphere, half-length 0).
pub fn capsule_size(rng: &mut Rng, i: usize) -> (f64, f64) {
    if i % 2 == 0 {
        (HANDLE_R, HANDLE_HL)
    } else {
        (rng.range(0.002, 0.05), rng.range(0.0, 0.15))
    }
}
