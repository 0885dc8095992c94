//! A scene compiled for the solver: the robot and the cabinet as one forest, the roles of their joints,
//! and the fixed list of contact slots (each a primitive pair, or one corner of a box against a box).

use super::math::{Real, Transform, Vec3};
use super::tree::{Mimics, Tree};
use crate::model::{Articulation, SceneSpec, Shape};

/// The most contact slots a scene may have (fixed-size per-environment contact state).
pub const MAX_CONTACTS: usize = 32;
pub const ROBOT: usize = 0;
pub const CABINET: usize = 1;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShapeT<T> {
    Box { half: Vec3<T> },
    Capsule { radius: T, half_length: T },
    Sphere { radius: T },
}

#[derive(Clone, Debug)]
pub struct SceneCollider<T> {
    pub name: String,
    pub body: usize,
    /// Shape frame in the body frame.
    pub pose: Transform<T>,
    pub shape: ShapeT<T>,
}

/// One contact the solver tracks from step to step (its tangential spring lives in the state).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactSlot {
    /// Robot-side and cabinet-side colliders.
    pub a: usize,
    pub b: usize,
    /// For a box against a box: which corner of `a` (0..8) meets the box `b`.
    pub corner: Option<u8>,
}

/// What a force sensor at the wrist carries: the links merged into the end effector's body after the
/// one that defines its frame (the hand and what is fixed to it, not the wrist link the sensor sits
/// on), and every body below it (the fingers). A payload, held at the end-effector point, adds to it.
#[derive(Clone, Debug)]
pub struct WristLoad<T> {
    pub body: usize,
    pub mass: T,
    /// Centre of mass in `body`'s frame.
    pub com: Vec3<T>,
    pub below: Vec<usize>,
}

#[derive(Clone, Debug)]
pub struct Scene<T> {
    pub tree: Tree<T>,
    pub spec: SceneSpec,
    pub arm_dofs: Vec<usize>,
    pub gripper_dof: usize,
    pub drawer_dof: usize,
    /// DOFs of the robot: driven, gravity compensated.
    pub robot_dofs: Vec<usize>,
    pub endpoint_body: usize,
    pub endpoint_local: Vec3<T>,
    pub wrist_load: WristLoad<T>,
    pub colliders: Vec<SceneCollider<T>>,
    /// Every collision element of both models, collided or not (the arm's links, the cabinet's
    /// walls): what a view draws.
    pub shapes: Vec<SceneCollider<T>>,
    pub slots: Vec<ContactSlot>,
    /// Index of the handle collider (the capsule on the drawer), for tasks and randomisation.
    pub handle_collider: Option<usize>,
    pub gravity: Vec3<T>,
    /// Nominal root poses (robot base, cabinet base) from the spec.
    pub roots: [Transform<T>; 2],
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("scene: joint '{name}' (scene.{field}) is not a movable joint of {file}; movable joints are: {known}")]
    UnknownJoint { field: &'static str, name: String, file: String, known: String },
    #[error("scene: link '{name}' (scene.{field}) is not a link of {file}")]
    UnknownLink { field: &'static str, name: String, file: String },
    #[error("scene.contact_pairs: collision element '{name}' is not in {file}; its collision elements are: {known}")]
    UnknownCollider { name: String, file: String, known: String },
    #[error("scene.contact_pairs: {a} ({sa}) against {b} ({sb}) is not a pair the solver collides; use box, capsule or sphere against a box or capsule")]
    UnsupportedPair { a: String, b: String, sa: &'static str, sb: &'static str },
    #[error("scene: {0}")]
    TooLarge(String),
    #[error("scene.contact_pairs: {count} contact slots exceed the solver's {max}")]
    TooManyContacts { count: usize, max: usize },
}

fn shape_name(s: &Shape) -> &'static str {
    match s {
        Shape::Box { .. } => "box",
        Shape::Capsule { .. } => "capsule",
        Shape::Sphere { .. } => "sphere",
    }
}

fn shape_t<T: Real>(s: &Shape) -> ShapeT<T> {
    match *s {
        Shape::Box { half_extents } => ShapeT::Box { half: Vec3::from_f64(half_extents) },
        Shape::Capsule { radius, half_length } => ShapeT::Capsule { radius: T::of(radius), half_length: T::of(half_length) },
        Shape::Sphere { radius } => ShapeT::Sphere { radius: T::of(radius) },
    }
}

pub fn yaw_pose<T: Real>(p: [f64; 3], yaw: f64) -> Transform<T> {
    let m = crate::model::Pose::from_xyz_rpy(p, [0.0, 0.0, yaw]);
    Transform::from_pose(&m)
}

impl<T: Real> Scene<T> {
    pub fn build(spec: &SceneSpec, robot: &Articulation, cabinet: &Articulation) -> Result<Scene<T>, SceneError> {
        let tree: Tree<T> = Tree::build(&[robot, cabinet], Mimics::Coupled).map_err(SceneError::TooLarge)?;
        let first = &tree.articulation_first_body;
        let dof_of = |field: &'static str, name: &str, art: &Articulation| {
            tree.dof_index(name)
                .filter(|&d| {
                    tree.bodies[tree.dofs[d].body].articulation == if std::ptr::eq(art, robot) { ROBOT } else { CABINET }
                })
                .ok_or_else(|| SceneError::UnknownJoint {
                    field,
                    name: name.to_string(),
                    file: art.file.display().to_string(),
                    known: art.joint_names().join(", "),
                })
        };
        let arm_dofs = spec.arm_joints.iter().map(|j| dof_of("arm_joints", j, robot)).collect::<Result<Vec<_>, _>>()?;
        let gripper_dof = dof_of("gripper_joint", &spec.gripper_joint, robot)?;
        let drawer_dof = dof_of("drawer_joint", &spec.drawer_joint, cabinet)?;
        let robot_dofs = (0..tree.n_dofs()).filter(|&d| tree.bodies[tree.dofs[d].body].articulation == ROBOT).collect();
        let (endpoint_body, endpoint_pose) = tree.link(ROBOT, &spec.endpoint_link).ok_or_else(|| SceneError::UnknownLink {
            field: "endpoint_link",
            name: spec.endpoint_link.clone(),
            file: robot.file.display().to_string(),
        })?;

        let mut colliders = Vec::new();
        let mut slots = Vec::new();
        let collider_index = |art: &Articulation, k: usize, name: &str, colliders: &mut Vec<SceneCollider<T>>| {
            if let Some(i) =
                colliders.iter().position(|c: &SceneCollider<T>| c.name == name && tree.bodies[c.body].articulation == k)
            {
                return Ok(i);
            }
            let c = art.collider(name).ok_or_else(|| SceneError::UnknownCollider {
                name: name.to_string(),
                file: art.file.display().to_string(),
                known: art.colliders.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
            })?;
            colliders.push(SceneCollider {
                name: name.to_string(),
                body: first[k] + c.body,
                pose: Transform::from_pose(&c.pose),
                shape: shape_t(&c.shape),
            });
            Ok(colliders.len() - 1)
        };
        for [ra, cb] in &spec.contact_pairs {
            let a = collider_index(robot, ROBOT, ra, &mut colliders)?;
            let b = collider_index(cabinet, CABINET, cb, &mut colliders)?;
            let (sa, sb) = (robot.collider(ra).unwrap().shape, cabinet.collider(cb).unwrap().shape);
            match (&sa, &sb) {
                (Shape::Box { .. }, Shape::Box { .. }) => slots.extend((0..8).map(|k| ContactSlot { a, b, corner: Some(k) })),
                (_, Shape::Box { .. }) | (_, Shape::Capsule { .. }) => slots.push(ContactSlot { a, b, corner: None }),
                _ => {
                    return Err(SceneError::UnsupportedPair {
                        a: ra.clone(),
                        b: cb.clone(),
                        sa: shape_name(&sa),
                        sb: shape_name(&sb),
                    });
                }
            }
        }
        if slots.len() > MAX_CONTACTS {
            return Err(SceneError::TooManyContacts { count: slots.len(), max: MAX_CONTACTS });
        }
        let handle_collider = colliders
            .iter()
            .position(|c| tree.bodies[c.body].articulation == CABINET && matches!(c.shape, ShapeT::Capsule { .. }));
        let mut shapes = Vec::new();
        for (k, art) in [(ROBOT, robot), (CABINET, cabinet)] {
            for c in &art.colliders {
                shapes.push(SceneCollider {
                    name: c.name.clone(),
                    body: first[k] + c.body,
                    pose: Transform::from_pose(&c.pose),
                    shape: shape_t(&c.shape),
                });
            }
        }
        let roots = [yaw_pose(spec.robot_base, spec.robot_yaw), yaw_pose(spec.cabinet_base, spec.cabinet_yaw)];
        let wrist_load = wrist_load(&tree, robot, first[ROBOT], endpoint_body);
        Ok(Scene {
            tree,
            spec: spec.clone(),
            arm_dofs,
            gripper_dof,
            drawer_dof,
            robot_dofs,
            endpoint_body,
            endpoint_local: endpoint_pose.pos,
            wrist_load,
            colliders,
            shapes,
            slots,
            handle_collider,
            gravity: Vec3::new(T::ZERO, T::ZERO, T::of(-9.81)),
            roots,
        })
    }

    pub fn n_dofs(&self) -> usize {
        self.tree.n_dofs()
    }
}

impl<T: Real> Scene<T> {
    /// World pose of the handle capsule's centre and its axis at the given drawer opening.
    pub fn handle_frame(&self, roots: &[Transform<T>], q: &[T]) -> Option<Transform<T>> {
        let h = self.handle_collider?;
        let mut kin = super::kinematics::Kinematics::default();
        super::kinematics::forward_kinematics(&self.tree, roots, q, &mut kin);
        let c = &self.colliders[h];
        Some(kin.x[c.body].compose(&c.pose))
    }

    /// An arm configuration with the gripper open around the handle: the end-effector point `depth`
    /// metres beyond the bar's axis along the approach (gripper z, into the cabinet against the drawer's
    /// pull axis), the fingers above and below the bar. Solved by damped least squares from `seed`.
    /// Returns the DOF vector and the remaining position and orientation errors.
    pub fn grasp_configuration(&self, roots: &[Transform<T>], seed: &[T], depth: T) -> (Vec<T>, T, T) {
        use super::kinematics::{solve_ik, IkTarget};
        let mut q = seed.to_vec();
        q[self.gripper_dof] = self.tree.dofs[self.gripper_dof].upper;
        let handle = self.handle_frame(roots, &q).expect("scene has a handle");
        // Pull axis of the drawer in the world, and the vertical.
        let pull = {
            let mut kin = super::kinematics::Kinematics::default();
            super::kinematics::forward_kinematics(&self.tree, roots, &q, &mut kin);
            kin.axis[self.tree.dofs[self.drawer_dof].body]
        };
        let up = Vec3::new(T::ZERO, T::ZERO, T::ONE);
        let z = -pull;
        let y = up;
        let x = y.cross(z);
        let r = super::math::Mat3 { rows: [Vec3::new(x.x, y.x, z.x), Vec3::new(x.y, y.y, z.y), Vec3::new(x.z, y.z, z.z)] };
        let target = IkTarget {
            body: self.endpoint_body,
            local: self.endpoint_local,
            position: handle.pos + z * depth,
            rotation: Some(r),
        };
        let (ep, er) = solve_ik(&self.tree, roots, &mut q, &self.arm_dofs, &target, T::of(0.05), 200);
        (q, ep, er)
    }

    /// The reset pose of the paper's released code (arm joints in `arm_joints` order), fingers open.
    pub fn reset_configuration(&self) -> Vec<T> {
        const RESET: [f64; 7] = [1.0, -0.8653, 0.0475, 1.8469, 0.4385, -1.0343, 1.3056];
        let mut q = vec![T::ZERO; self.n_dofs()];
        for (i, &d) in self.arm_dofs.iter().enumerate() {
            q[d] = T::of(*RESET.get(i).unwrap_or(&0.0));
        }
        q[self.gripper_dof] = self.tree.dofs[self.gripper_dof].upper;
        q
    }
}

fn wrist_load<T: Real>(tree: &Tree<T>, robot: &Articulation, first: usize, body: usize) -> WristLoad<T> {
    let own = &robot.bodies[body - first].name;
    let (mut mass, mut moment) = (0.0, glam::DVec3::ZERO);
    for l in robot.links.iter().filter(|l| l.body == body - first && &l.name != own) {
        if let Some(i) = &l.inertia {
            mass += i.mass;
            moment += i.com * i.mass;
        }
    }
    let com = if mass > 0.0 { moment / mass } else { glam::DVec3::ZERO };
    let below = (0..tree.bodies.len())
        .filter(|&b| {
            let mut p = tree.bodies[b].parent;
            while let Some(q) = p {
                if q == body {
                    return true;
                }
                p = tree.bodies[q].parent;
            }
            false
        })
        .collect();
    WristLoad { body, mass: T::of(mass), com: Vec3::new(T::of(com.x), T::of(com.y), T::of(com.z)), below }
}
