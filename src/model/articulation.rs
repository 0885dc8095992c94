//! The flat articulation: what the solver needs from a URDF, with fixed joints merged away.

use glam::{DMat3, DVec3};
use std::path::PathBuf;

/// A rigid transform: `p_parent = rotation * p_child + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rotation: DMat3,
    pub translation: DVec3,
}

impl Pose {
    pub const IDENTITY: Pose = Pose { rotation: DMat3::IDENTITY, translation: DVec3::ZERO };

    /// URDF's `<origin xyz rpy>`: fixed-axis roll about x, then pitch about y, then yaw about z.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
        let rotation = DMat3::from_rotation_z(rpy[2]) * DMat3::from_rotation_y(rpy[1]) * DMat3::from_rotation_x(rpy[0]);
        Pose { rotation, translation: DVec3::from_array(xyz) }
    }

    pub fn from_translation(t: DVec3) -> Pose {
        Pose { rotation: DMat3::IDENTITY, translation: t }
    }

    /// `self * other`: `other` expressed in the frame that `self` is expressed in.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose { rotation: self.rotation * other.rotation, translation: self.rotation * other.translation + self.translation }
    }

    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }
}

/// Mass properties of a body in its own frame: the inertia tensor is about the centre of mass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    pub mass: f64,
    pub com: DVec3,
    pub inertia: DMat3,
}

impl Inertia {
    pub const ZERO: Inertia = Inertia { mass: 0.0, com: DVec3::ZERO, inertia: DMat3::ZERO };

    /// The same mass seen from a frame in which this body's frame sits at `pose`.
    pub fn transformed(&self, pose: &Pose) -> Inertia {
        let r = pose.rotation;
        Inertia { mass: self.mass, com: pose.transform_point(self.com), inertia: r * self.inertia * r.transpose() }
    }

    /// Two masses as one (parallel-axis theorem about the combined centre of mass).
    pub fn combined(&self, other: &Inertia) -> Inertia {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Inertia::ZERO;
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |i: &Inertia| {
            let d = i.com - com;
            i.inertia + (DMat3::from_diagonal(DVec3::splat(d.dot(d))) - outer(d, d)) * i.mass
        };
        Inertia { mass, com, inertia: shift(self) + shift(other) }
    }
}

pub fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// A joint that follows another: `q = multiplier * q_target + offset`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mimic {
    /// Index of the body whose joint is followed.
    pub body: usize,
    pub multiplier: f64,
    pub offset: f64,
}

/// The movable joint between a body and its parent. The child frame is `origin * motion(q)`, where the
/// motion is a rotation about `axis` (revolute) or a translation along it (prismatic).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// The joint frame at q = 0 in the parent body's frame.
    pub origin: Pose,
    /// Unit axis in the joint frame.
    pub axis: DVec3,
    /// Position limits; infinite for a continuous joint.
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    /// Viscous damping (N m s/rad or N s/m) and Coulomb friction (N m or N) from `<dynamics>`.
    pub damping: f64,
    pub friction: f64,
    pub mimic: Option<Mimic>,
}

/// A rigid body: one URDF link with every link fixed to it merged in.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The URDF link that defines this body's frame.
    pub name: String,
    pub parent: Option<usize>,
    /// `None` only for the root, which is fixed to the world.
    pub joint: Option<Joint>,
    pub inertia: Inertia,
}

/// A URDF link and where it sits: every link, merged or not, can be asked for by name.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkFrame {
    pub name: String,
    pub body: usize,
    /// The link's frame in its body's frame.
    pub pose: Pose,
    /// The link's own mass properties in its body's frame (the body's are the sum over its links),
    /// `None` for a massless link: what a sensor between two merged links carries.
    pub inertia: Option<Inertia>,
}

/// Convex primitives the solver collides. Capsules and cylinders lie along the local z axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Box { half_extents: DVec3 },
    Capsule { radius: f64, half_length: f64 },
    Sphere { radius: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Collider {
    /// The URDF `<collision name>` if given, else `<link>/<index>`.
    pub name: String,
    pub link: String,
    pub body: usize,
    /// The shape's frame in its body's frame.
    pub pose: Pose,
    pub shape: Shape,
}

/// One URDF as the solver sees it: bodies in topological order (body 0 is the root, every other body's
/// parent comes before it), each non-root body with the one movable joint that carries it.
#[derive(Clone, Debug, PartialEq)]
pub struct Articulation {
    pub name: String,
    pub file: PathBuf,
    pub bodies: Vec<Body>,
    pub links: Vec<LinkFrame>,
    pub colliders: Vec<Collider>,
    /// Mesh collision elements, which the solver does not collide (link names).
    pub ignored_meshes: Vec<String>,
}

impl Articulation {
    /// Movable joints in the model's order (topological, as `simtwin dynamics --joints` prints them).
    pub fn joints(&self) -> impl Iterator<Item = (usize, &Joint)> {
        self.bodies.iter().enumerate().filter_map(|(i, b)| b.joint.as_ref().map(|j| (i, j)))
    }

    pub fn joint_names(&self) -> Vec<String> {
        self.joints().map(|(_, j)| j.name.clone()).collect()
    }

    pub fn body_index(&self, link: &str) -> Option<usize> {
        self.link(link).map(|l| l.body)
    }

    pub fn link(&self, name: &str) -> Option<&LinkFrame> {
        self.links.iter().find(|l| l.name == name)
    }

    pub fn collider(&self, name: &str) -> Option<&Collider> {
        self.colliders.iter().find(|c| c.name == name)
    }

    /// Index of a movable joint in [`Articulation::joints`] order.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints().position(|(_, j)| j.name == name)
    }
}
