//! Per-environment state and parameters. Both are flat `#[repr(C)]` records of scalars so that a batch
//! can store them as structure of arrays (word `k` of environment `e` at `[k * envs + e]`), the layout the
//! GPU buffers use. Every physical quantity that randomisation or fitting changes is a parameter here.

use super::math::Real;
use super::scene::{Scene, MAX_CONTACTS};
use super::tree::{MAX_BODIES, MAX_DOFS};
use serde::{Deserialize, Serialize};

/// Longest actuation delay, in physics steps.
pub const MAX_DELAY: usize = 32;

#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct State<T> {
    pub q: [T; MAX_DOFS],
    pub qd: [T; MAX_DOFS],
    /// The joint velocity as the drives' derivative term sees it: `qd` low-passed with
    /// `Params::velocity_filter` (equal to `qd` without a filter).
    pub qd_filtered: [T; MAX_DOFS],
    /// The servo's integral of its position error (rad s), for [`Params::integral_rate`]; zero
    /// without an integral term.
    pub integral: [T; MAX_DOFS],
    /// Input: position-mode targets for the driven DOFs (rad or m).
    pub q_target: [T; MAX_DOFS],
    /// Input: an external force at the end-effector point, world frame (N); for tests and perturbations.
    pub ext_force: [T; 3],
    /// Input: generalised forces applied directly to the DOFs (N m or N), as MuJoCo's `qfrc_applied`.
    pub applied: [T; MAX_DOFS],
    /// Tangential spring stretch of each contact slot, world frame (m); zero while the slot is open.
    pub spring: [[T; 3]; MAX_CONTACTS],
    /// Ring of past targets for the actuation delay; `head` is the slot written last.
    pub history: [[T; MAX_DOFS]; MAX_DELAY],
    pub head: T,
    /// Output of the last physics step: contact wrench on the gripper (force N, torque N m about the
    /// end-effector point), robot base frame.
    pub contact_wrench: [T; 6],
    /// Output: the same wrench estimated from joint torques, as Baxter estimates it.
    pub estimated_wrench: [T; 6],
    /// Output: actuator torque applied per DOF (drive plus gravity compensation).
    pub tau_actuator: [T; MAX_DOFS],
    /// Output: normal force per contact slot (N).
    pub contact_force: [T; MAX_CONTACTS],
}

#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct Params<T> {
    /// Position-mode gains (N m/rad, N m s/rad; N/m, N s/m for the gripper).
    pub kp: [T; MAX_DOFS],
    pub kd: [T; MAX_DOFS],
    /// Passive joint viscous damping and Coulomb friction.
    pub damping: [T; MAX_DOFS],
    pub friction: [T; MAX_DOFS],
    /// Offset between where a drive thinks a joint is and where it is (calibration error).
    pub q_offset: [T; MAX_DOFS],
    /// Scaling of each body's mass and rotational inertia.
    pub mass_scale: [T; MAX_BODIES],
    pub inertia_scale: [T; MAX_BODIES],
    /// Gain of the robot's own gravity compensation (1 = its model exactly cancels nominal gravity).
    pub gravity_comp: T,
    /// A point mass at the end effector that the robot's gravity model does not know of (kg), and its
    /// position in the end-effector body frame.
    pub payload_mass: T,
    pub payload_com: [T; 3],
    /// Actuation delay in physics steps (0..MAX_DELAY-1).
    pub delay: T,
    /// Time constant (s) of the first-order low-pass on the velocity that the drives' derivative term
    /// acts on (servo firmware differentiates and filters the encoder); 0: the true velocity.
    pub velocity_filter: T,
    /// Integral gain of the drives as a share of each one's position gain (1/s): `ki = rate kp`, the
    /// integral term bounded by the effort limit. 0: a PD servo (the model's own).
    pub integral_rate: T,
    /// Robot and cabinet bases: x, y, z (m) and yaw (rad) in the world.
    pub robot_base: [T; 4],
    pub cabinet_base: [T; 4],
    /// Handle capsule radius and half length (m).
    pub handle_radius: T,
    pub handle_half_length: T,
    pub contact: ContactParams<T>,
}

/// The compliant contact law: normal spring-damper, and a tangential spring (Cundall-Strack) whose force
/// is capped at `friction` times the normal force.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactParams<T> {
    /// Normal stiffness (N/m) and damping (N s/m).
    pub stiffness: T,
    pub damping: T,
    /// Tangential stiffness (N/m) and damping (N s/m).
    pub tangential_stiffness: T,
    pub tangential_damping: T,
    /// Coulomb friction coefficient.
    pub friction: T,
}

/// Drive gains by DOF name; DOFs not listed are passive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveGains {
    pub joint: String,
    pub kp: f64,
    pub kd: f64,
}

/// The solver's settings: rates, contact law and drives (the `[physics]` table of the config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Control period (s): one environment step.
    pub control_dt: f64,
    /// Physics steps per control step.
    pub substeps: usize,
    pub contact: ContactParams<f64>,
    pub drives: Vec<DriveGains>,
    /// Robot gravity-compensation gain (nominal 1).
    pub gravity_comp: f64,
    /// Time constant (s) of the low-pass on the velocity the drives' derivative term uses
    /// ([`Params::velocity_filter`]); 0, the default: the true velocity.
    #[serde(default)]
    pub drive_velocity_filter: f64,
    /// Integral gain of the drives over their position gain (1/s) ([`Params::integral_rate`]); 0, the
    /// default: no integral term.
    #[serde(default)]
    pub drive_integral_rate: f64,
}

impl SolverConfig {
    pub fn physics_dt(&self) -> f64 {
        self.control_dt / self.substeps as f64
    }
}

macro_rules! pod_f32 {
    ($t:ident) => {
        // SAFETY: every field is an f32 or an array of f32 (or of such records), so the record has no
        // padding and every bit pattern is valid.
        unsafe impl bytemuck::Zeroable for $t<f32> {}
        unsafe impl bytemuck::Pod for $t<f32> {}
    };
}
pod_f32!(State);
pod_f32!(Params);
pod_f32!(ContactParams);

impl<T: Real> State<T> {
    /// At rest at `q`, with targets holding `q`.
    pub fn at_rest(q: &[T]) -> State<T> {
        let mut s = State {
            q: [T::ZERO; MAX_DOFS],
            qd: [T::ZERO; MAX_DOFS],
            qd_filtered: [T::ZERO; MAX_DOFS],
            integral: [T::ZERO; MAX_DOFS],
            q_target: [T::ZERO; MAX_DOFS],
            ext_force: [T::ZERO; 3],
            applied: [T::ZERO; MAX_DOFS],
            spring: [[T::ZERO; 3]; MAX_CONTACTS],
            history: [[T::ZERO; MAX_DOFS]; MAX_DELAY],
            head: T::ZERO,
            contact_wrench: [T::ZERO; 6],
            estimated_wrench: [T::ZERO; 6],
            tau_actuator: [T::ZERO; MAX_DOFS],
            contact_force: [T::ZERO; MAX_CONTACTS],
        };
        s.q[..q.len()].copy_from_slice(q);
        s.q_target = s.q;
        s.history = [s.q; MAX_DELAY];
        s
    }
}

impl<T: Real> Params<T> {
    /// The nominal model: URDF damping and friction, configured gains and contact law, nominal poses.
    pub fn nominal(scene: &Scene<T>, cfg: &SolverConfig) -> Result<Params<T>, String> {
        let tree = &scene.tree;
        let mut p = Params {
            kp: [T::ZERO; MAX_DOFS],
            kd: [T::ZERO; MAX_DOFS],
            damping: [T::ZERO; MAX_DOFS],
            friction: [T::ZERO; MAX_DOFS],
            q_offset: [T::ZERO; MAX_DOFS],
            mass_scale: [T::ONE; MAX_BODIES],
            inertia_scale: [T::ONE; MAX_BODIES],
            gravity_comp: T::of(cfg.gravity_comp),
            payload_mass: T::ZERO,
            // A payload is held in the gripper: at the end-effector point, not at its body's origin.
            payload_com: [scene.endpoint_local.x, scene.endpoint_local.y, scene.endpoint_local.z],
            delay: T::ZERO,
            velocity_filter: T::of(cfg.drive_velocity_filter),
            integral_rate: T::of(cfg.drive_integral_rate),
            robot_base: base4(scene.spec.robot_base, scene.spec.robot_yaw),
            cabinet_base: base4(scene.spec.cabinet_base, scene.spec.cabinet_yaw),
            handle_radius: T::ZERO,
            handle_half_length: T::ZERO,
            contact: ContactParams {
                stiffness: T::of(cfg.contact.stiffness),
                damping: T::of(cfg.contact.damping),
                tangential_stiffness: T::of(cfg.contact.tangential_stiffness),
                tangential_damping: T::of(cfg.contact.tangential_damping),
                friction: T::of(cfg.contact.friction),
            },
        };
        for (d, dof) in tree.dofs.iter().enumerate() {
            p.damping[d] = dof.damping;
            p.friction[d] = dof.friction;
        }
        for g in &cfg.drives {
            let d = tree.dof_index(&g.joint).filter(|d| scene.robot_dofs.contains(d)).ok_or_else(|| {
                format!(
                    "physics.drives: '{}' is not a robot joint with its own DOF; robot DOFs are: {}",
                    g.joint,
                    scene.robot_dofs.iter().map(|&d| tree.dofs[d].name.as_str()).collect::<Vec<_>>().join(", ")
                )
            })?;
            p.kp[d] = T::of(g.kp);
            p.kd[d] = T::of(g.kd);
        }
        if let Some(h) = scene.handle_collider {
            if let super::scene::ShapeT::Capsule { radius, half_length } = scene.colliders[h].shape {
                p.handle_radius = radius;
                p.handle_half_length = half_length;
            }
        }
        Ok(p)
    }
}

fn base4<T: Real>(p: [f64; 3], yaw: f64) -> [T; 4] {
    [T::of(p[0]), T::of(p[1]), T::of(p[2]), T::of(yaw)]
}
