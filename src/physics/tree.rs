//! The solver's view of a scene: one or more articulations flattened into a forest of bodies, with
//! joints mapped onto degrees of freedom (a mimic joint shares the DOF of the joint it follows).

use super::math::{Mat3, Real, Transform, Vec3};
use crate::model::{Articulation, JointKind};

/// Fixed capacities of the per-environment arrays (the GPU buffers use the same).
pub const MAX_BODIES: usize = 16;
pub const MAX_DOFS: usize = 12;

/// How mimic joints are treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mimics {
    /// A mimic joint follows its target: one DOF for both (the simulator).
    Coupled,
    /// Every movable joint is its own DOF (`simtwin dynamics`, comparisons with other libraries).
    Independent,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyInertia<T> {
    pub mass: T,
    /// Centre of mass in the body frame.
    pub com: Vec3<T>,
    /// Rotational inertia about the centre of mass, body frame.
    pub inertia: Mat3<T>,
}

#[derive(Clone, Debug)]
pub struct Body<T> {
    pub name: String,
    /// `None` for a root, fixed to the world at the root pose numbered `root`.
    pub parent: Option<usize>,
    pub root: Option<usize>,
    /// `None` for a root.
    pub kind: Option<JointKind>,
    pub origin: Transform<T>,
    pub axis: Vec3<T>,
    /// The DOF that moves this body's joint: `q_joint = gain * q[dof] + offset`.
    pub dof: usize,
    pub gain: T,
    pub offset: T,
    pub inertia: BodyInertia<T>,
    /// Which articulation (index into the list given to [`Tree::build`]) the body belongs to.
    pub articulation: usize,
}

#[derive(Clone, Debug)]
pub struct Dof<T> {
    pub name: String,
    pub body: usize,
    pub kind: JointKind,
    pub lower: T,
    pub upper: T,
    pub effort: T,
    pub velocity: T,
    pub damping: T,
    pub friction: T,
}

#[derive(Clone, Debug)]
pub struct Tree<T> {
    pub bodies: Vec<Body<T>>,
    pub dofs: Vec<Dof<T>>,
    pub n_roots: usize,
    /// For every articulation, its first body and its link frames (name, body, pose in body).
    pub articulation_first_body: Vec<usize>,
    pub links: Vec<(String, usize, Transform<T>)>,
}

impl<T: Real> Tree<T> {
    /// Flattens articulations into one forest; articulation `k`'s root sits at root pose `k`. Fails if
    /// the forest exceeds the solver's fixed capacities.
    pub fn build(articulations: &[&Articulation], mimics: Mimics) -> Result<Tree<T>, String> {
        let mut bodies = Vec::new();
        let mut dofs: Vec<Dof<T>> = Vec::new();
        let mut links = Vec::new();
        let mut first = Vec::new();
        for (k, art) in articulations.iter().enumerate() {
            let base = bodies.len();
            first.push(base);
            let mut dof_of_body = vec![usize::MAX; art.bodies.len()];
            // Primary joints first claim DOFs; mimics then borrow theirs.
            for (i, b) in art.bodies.iter().enumerate() {
                let Some(j) = &b.joint else { continue };
                if mimics == Mimics::Coupled && j.mimic.is_some() {
                    continue;
                }
                dof_of_body[i] = dofs.len();
                dofs.push(Dof {
                    name: j.name.clone(),
                    body: base + i,
                    kind: j.kind,
                    lower: T::of(j.lower),
                    upper: T::of(j.upper),
                    effort: T::of(j.effort),
                    velocity: T::of(j.velocity),
                    damping: T::of(j.damping),
                    friction: T::of(j.friction),
                });
            }
            // A coupled mimic's actuator adds its effort to the shared DOF (Baxter's fingers each push).
            if mimics == Mimics::Coupled {
                for b in &art.bodies {
                    if let Some(j) = &b.joint {
                        if let Some(m) = j.mimic {
                            let d = &mut dofs[dof_of_body[m.body]];
                            d.effort += T::of(j.effort * m.multiplier.abs());
                        }
                    }
                }
            }
            for (i, b) in art.bodies.iter().enumerate() {
                let inertia = BodyInertia {
                    mass: T::of(b.inertia.mass),
                    com: Vec3::from_f64(b.inertia.com),
                    inertia: Mat3::from_f64(b.inertia.inertia),
                };
                let (kind, origin, axis, dof, gain, offset) = match &b.joint {
                    None => (None, Transform::identity(), Vec3::zero(), usize::MAX, T::ZERO, T::ZERO),
                    Some(j) => {
                        let (dof, gain, offset) = match (j.mimic, mimics) {
                            (Some(m), Mimics::Coupled) => (dof_of_body[m.body], T::of(m.multiplier), T::of(m.offset)),
                            _ => (dof_of_body[i], T::ONE, T::ZERO),
                        };
                        (Some(j.kind), Transform::from_pose(&j.origin), Vec3::from_f64(j.axis), dof, gain, offset)
                    }
                };
                bodies.push(Body {
                    name: b.name.clone(),
                    parent: b.parent.map(|p| p + base),
                    root: b.parent.is_none().then_some(k),
                    kind,
                    origin,
                    axis,
                    dof,
                    gain,
                    offset,
                    inertia,
                    articulation: k,
                });
            }
            for l in &art.links {
                links.push((l.name.clone(), base + l.body, Transform::from_pose(&l.pose)));
            }
        }
        let files = articulations.iter().map(|a| a.file.display().to_string()).collect::<Vec<_>>().join(" + ");
        if bodies.len() > MAX_BODIES {
            return Err(format!(
                "{files}: {} moving and root bodies; the solver holds at most {MAX_BODIES} (physics::tree::MAX_BODIES)",
                bodies.len()
            ));
        }
        if dofs.len() > MAX_DOFS {
            return Err(format!(
                "{files}: {} degrees of freedom; the solver holds at most {MAX_DOFS} (physics::tree::MAX_DOFS)",
                dofs.len()
            ));
        }
        Ok(Tree { bodies, dofs, n_roots: articulations.len(), articulation_first_body: first, links })
    }

    pub fn n_bodies(&self) -> usize {
        self.bodies.len()
    }

    pub fn n_dofs(&self) -> usize {
        self.dofs.len()
    }

    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d.name == name)
    }

    /// Body of a URDF link of articulation `k`, with the link frame in that body.
    pub fn link(&self, articulation: usize, name: &str) -> Option<(usize, Transform<T>)> {
        self.links.iter().find(|(n, b, _)| n == name && self.bodies[*b].articulation == articulation).map(|(_, b, p)| (*b, *p))
    }

    /// Whether body `a` is `b` or one of its ancestors.
    pub fn is_ancestor_or_self(&self, a: usize, mut b: usize) -> bool {
        loop {
            if a == b {
                return true;
            }
            match self.bodies[b].parent {
                Some(p) => b = p,
                None => return false,
            }
        }
    }
}
