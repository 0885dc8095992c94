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
        let (scene, params) = cfg.build().unwrap();
        let h = cfg.physics.physics_dt() as f32;
        World { cfg, scene, params, h }
    }

    pub fn roots(&self, p: &Params<f32>) -> [Transform<f32>; 2] {
        [base_transform(&p.robot_base), base_transform(&p.cabinet_base)]
    }

    pub fn steps(&self, p: &Params<f32>, s: &mut State<f32>, n: usize) {
        for _ in 0..n {
            control_step(&self.scene, p, s, self.h, self.cfg.physics.substeps).unwrap();
        }
    }

    pub fn seconds(&self, t: f64) -> usize {
        (t / self.cfg.physics.control_dt).round() as usize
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
