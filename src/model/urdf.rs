//! URDF (via urdf-rs) to the flat [`Articulation`], with every check that a broken file needs.

use super::articulation::*;
use super::error::ModelError;
use glam::{DMat3, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The most movable joints one articulation may have (the solver's fixed-size per-environment arrays).
pub const MAX_JOINTS: usize = 16;

pub fn load_file(path: &Path) -> Result<Articulation, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|cause| ModelError::Io { file: path.to_path_buf(), cause })?;
    load_str(&text, path)
}

/// Parses URDF text; `file` is used only to name the source in errors.
pub fn load_str(text: &str, file: &Path) -> Result<Articulation, ModelError> {
    let robot =
        urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse { file: file.to_path_buf(), message: e.to_string() })?;
    build(&robot, file.to_path_buf())
}

fn pose(p: &urdf_rs::Pose) -> Pose {
    Pose::from_xyz_rpy(p.xyz.0, p.rpy.0)
}

fn build(robot: &urdf_rs::Robot, file: PathBuf) -> Result<Articulation, ModelError> {
    check_names_and_numbers(robot, &file)?;
    let link_index: HashMap<&str, usize> = robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();

    // The parent joint of every link, checking both ends of each joint exist.
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    for (ji, joint) in robot.joints.iter().enumerate() {
        for (role, name) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
            if !link_index.contains_key(name.as_str()) {
                return Err(ModelError::MissingLink { file, joint: joint.name.clone(), role, link: name.clone() });
            }
        }
        let child = link_index[joint.child.link.as_str()];
        if let Some(first) = parent_joint[child] {
            return Err(ModelError::TwoParents {
                file,
                link: joint.child.link.clone(),
                first: robot.joints[first].name.clone(),
                second: joint.name.clone(),
            });
        }
        parent_joint[child] = Some(ji);
    }

    let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| parent_joint[i].is_none()).collect();
    if roots.len() > 1 {
        let names = roots.iter().map(|&i| robot.links[i].name.clone()).collect();
        return Err(ModelError::Roots { file, count: roots.len(), roots: names });
    }
    if roots.is_empty() {
        let links = robot.links.iter().map(|l| l.name.clone()).collect();
        return Err(ModelError::Cycle { file, links });
    }

    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for joint in &robot.joints {
        children[link_index[joint.parent.link.as_str()]].push(link_index[joint.child.link.as_str()]);
    }

    // Depth-first from the root: a link on a fixed joint joins its parent's body, a link on a movable
    // joint starts a new body. Children are visited in file order, so the order is stable.
    let mut bodies: Vec<Body> = Vec::new();
    let mut links: Vec<LinkFrame> = Vec::new();
    let mut link_place: Vec<Option<(usize, Pose)>> = vec![None; robot.links.len()];
    let mut joint_body: HashMap<&str, usize> = HashMap::new();
    let mut stack = vec![roots[0]];
    while let Some(li) = stack.pop() {
        let link = &robot.links[li];
        let (body, pose_in_body) = match parent_joint[li] {
            None => {
                bodies.push(Body { name: link.name.clone(), parent: None, joint: None, inertia: Inertia::ZERO });
                (0, Pose::IDENTITY)
            }
            Some(ji) => {
                let joint = &robot.joints[ji];
                let (pb, parent_pose) = link_place[link_index[joint.parent.link.as_str()]].expect("parent placed before child");
                let origin = parent_pose.compose(&pose(&joint.origin));
                match movable_kind(joint, &file)? {
                    None => (pb, origin),
                    Some(kind) => {
                        let j = movable_joint(joint, kind, origin, &file)?;
                        bodies.push(Body { name: link.name.clone(), parent: Some(pb), joint: Some(j), inertia: Inertia::ZERO });
                        joint_body.insert(joint.name.as_str(), bodies.len() - 1);
                        (bodies.len() - 1, Pose::IDENTITY)
                    }
                }
            }
        };
        link_place[li] = Some((body, pose_in_body));
        let inertia = link_inertia(link, &file)?.map(|i| i.transformed(&pose_in_body));
        if let Some(inertia) = &inertia {
            bodies[body].inertia = bodies[body].inertia.combined(inertia);
        }
        links.push(LinkFrame { name: link.name.clone(), body, pose: pose_in_body, inertia });
        // Reverse so that the first child in the file is visited first.
        stack.extend(children[li].iter().rev());
    }

    if links.len() < robot.links.len() {
        // Every unreachable link has a parent; following parents from one must come back round a cycle.
        let start = (0..robot.links.len()).find(|&i| link_place[i].is_none()).unwrap();
        let parent_link = |l: usize| link_index[robot.joints[parent_joint[l].unwrap()].parent.link.as_str()];
        let mut seen = vec![false; robot.links.len()];
        let mut l = start;
        while !seen[l] {
            seen[l] = true;
            l = parent_link(l);
        }
        let mut cycle = vec![robot.links[l].name.clone()];
        let mut k = parent_link(l);
        while k != l {
            cycle.push(robot.links[k].name.clone());
            k = parent_link(k);
        }
        // Parent to child, starting from the cycle's first link in the file.
        cycle.reverse();
        let first = (0..cycle.len()).min_by_key(|&i| link_index[cycle[i].as_str()]).unwrap();
        cycle.rotate_left(first);
        return Err(ModelError::Cycle { file, links: cycle });
    }

    let movable = bodies.len() - 1;
    if movable > MAX_JOINTS {
        return Err(ModelError::TooManyJoints { file, count: movable, max: MAX_JOINTS });
    }

    // A body that moves must carry mass somewhere below it, else its row of the mass matrix is zero.
    let mut subtree_mass: Vec<f64> = bodies.iter().map(|b| b.inertia.mass).collect();
    for i in (1..bodies.len()).rev() {
        let p = bodies[i].parent.unwrap();
        subtree_mass[p] += subtree_mass[i];
    }
    for (i, b) in bodies.iter().enumerate().skip(1) {
        if subtree_mass[i] <= 0.0 {
            return Err(ModelError::MasslessBody { file, joint: b.joint.as_ref().unwrap().name.clone(), link: b.name.clone() });
        }
    }

    resolve_mimics(robot, &mut bodies, &joint_body, &file)?;

    let mut colliders = Vec::new();
    let mut ignored_meshes = Vec::new();
    for (li, link) in robot.links.iter().enumerate() {
        let (body, link_pose) = link_place[li].unwrap();
        for (ci, c) in link.collision.iter().enumerate() {
            let name = c.name.clone().unwrap_or_else(|| format!("{}/{}", link.name, ci));
            let Some(shape) = collision_shape(&c.geometry, &link.name, &name, &file)? else {
                ignored_meshes.push(link.name.clone());
                continue;
            };
            colliders.push(Collider { name, link: link.name.clone(), body, pose: link_pose.compose(&pose(&c.origin)), shape });
        }
    }

    Ok(Articulation { name: robot.name.clone(), file, bodies, links, colliders, ignored_meshes })
}

fn movable_kind(joint: &urdf_rs::Joint, file: &Path) -> Result<Option<JointKind>, ModelError> {
    use urdf_rs::JointType::*;
    match joint.joint_type {
        Fixed => Ok(None),
        Revolute | Continuous => Ok(Some(JointKind::Revolute)),
        Prismatic => Ok(Some(JointKind::Prismatic)),
        Floating | Planar | Spherical => Err(ModelError::UnsupportedJoint {
            file: file.to_path_buf(),
            joint: joint.name.clone(),
            kind: format!("{:?}", joint.joint_type).to_lowercase(),
        }),
    }
}

fn movable_joint(joint: &urdf_rs::Joint, kind: JointKind, origin: Pose, file: &Path) -> Result<Joint, ModelError> {
    let axis = DVec3::from_array(joint.axis.xyz.0);
    if axis.length() < 1e-9 {
        return Err(ModelError::ZeroAxis { file: file.to_path_buf(), joint: joint.name.clone() });
    }
    let continuous = matches!(joint.joint_type, urdf_rs::JointType::Continuous);
    // urdf-rs fills an absent <limit> with zeros; a real limit always names an effort or a velocity.
    let l = &joint.limit;
    if !continuous && l.lower == 0.0 && l.upper == 0.0 && l.effort == 0.0 && l.velocity == 0.0 {
        let kind = if kind == JointKind::Revolute { "revolute" } else { "prismatic" };
        return Err(ModelError::MissingLimit { file: file.to_path_buf(), joint: joint.name.clone(), kind });
    }
    let (lower, upper) = if continuous { (f64::NEG_INFINITY, f64::INFINITY) } else { (joint.limit.lower, joint.limit.upper) };
    if lower > upper {
        return Err(ModelError::BadLimits { file: file.to_path_buf(), joint: joint.name.clone(), lower, upper });
    }
    let (damping, friction) = joint.dynamics.as_ref().map_or((0.0, 0.0), |d| (d.damping, d.friction));
    let effort = if joint.limit.effort > 0.0 { joint.limit.effort } else { f64::INFINITY };
    let velocity = if joint.limit.velocity > 0.0 { joint.limit.velocity } else { f64::INFINITY };
    Ok(Joint {
        name: joint.name.clone(),
        kind,
        origin,
        axis: axis.normalize(),
        lower,
        upper,
        effort,
        velocity,
        damping,
        friction,
        mimic: None,
    })
}

/// `None` for a link without mass properties (urdf-rs gives an all-zero `<inertial>` when absent).
fn link_inertia(link: &urdf_rs::Link, file: &Path) -> Result<Option<Inertia>, ModelError> {
    let i = &link.inertial.inertia;
    let m = link.inertial.mass.value;
    let tensor = DMat3::from_cols_array(&[i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz]);
    let all_zero = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz].iter().all(|v| *v == 0.0);
    if m == 0.0 && all_zero {
        return Ok(None);
    }
    if !(m > 0.0) {
        return Err(ModelError::NonPositiveMass { file: file.to_path_buf(), link: link.name.clone(), mass: m });
    }
    let moments = symmetric_eigenvalues(&tensor);
    let scale = moments.iter().fold(0.0f64, |a, b| a.max(b.abs())).max(f64::MIN_POSITIVE);
    let triangle = moments[0] + moments[1] >= moments[2] * (1.0 - 1e-6)
        && moments[1] + moments[2] >= moments[0] * (1.0 - 1e-6)
        && moments[0] + moments[2] >= moments[1] * (1.0 - 1e-6);
    let point_mass = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz].iter().all(|v| *v == 0.0);
    if !point_mass && (moments.iter().any(|&v| !(v > 1e-12 * scale)) || !triangle) {
        return Err(ModelError::BadInertia { file: file.to_path_buf(), link: link.name.clone(), moments });
    }
    let local = Inertia { mass: m, com: DVec3::ZERO, inertia: tensor };
    Ok(Some(local.transformed(&pose(&link.inertial.origin))))
}

/// Eigenvalues of a symmetric 3x3 matrix, ascending (the trigonometric closed form).
pub fn symmetric_eigenvalues(a: &DMat3) -> [f64; 3] {
    let (a00, a11, a22) = (a.x_axis.x, a.y_axis.y, a.z_axis.z);
    let (a01, a02, a12) = (a.y_axis.x, a.z_axis.x, a.z_axis.y);
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let mut e = if p1 == 0.0 {
        [a00, a11, a22]
    } else {
        let q = (a00 + a11 + a22) / 3.0;
        let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        let b = (*a - DMat3::from_diagonal(DVec3::splat(q))) * (1.0 / p);
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let e1 = q + 2.0 * p * phi.cos();
        let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        [e1, 3.0 * q - e1 - e3, e3]
    };
    e.sort_by(|x, y| x.partial_cmp(y).unwrap());
    e
}

fn resolve_mimics(
    robot: &urdf_rs::Robot,
    bodies: &mut [Body],
    joint_body: &HashMap<&str, usize>,
    file: &Path,
) -> Result<(), ModelError> {
    for joint in &robot.joints {
        let Some(m) = &joint.mimic else { continue };
        let bad = |reason| ModelError::BadMimic {
            file: file.to_path_buf(),
            joint: joint.name.clone(),
            target: m.joint.clone(),
            reason,
        };
        let Some(&body) = joint_body.get(joint.name.as_str()) else {
            return Err(bad("cannot drive a fixed joint (a fixed joint carries no mimic)"));
        };
        if m.joint == joint.name {
            return Err(bad("is the joint itself"));
        }
        let Some(&target) = joint_body.get(m.joint.as_str()) else {
            let exists = robot.joints.iter().any(|j| j.name == m.joint);
            return Err(bad(if exists { "is a fixed joint" } else { "does not exist" }));
        };
        if robot.joints.iter().any(|j| j.name == m.joint && j.mimic.is_some()) {
            return Err(bad("is itself a mimic"));
        }
        let kind_of = |b: usize| bodies[b].joint.as_ref().unwrap().kind;
        if kind_of(target) != kind_of(body) {
            return Err(bad("moves in other units (a revolute and a prismatic joint)"));
        }
        if !(m.multiplier.unwrap_or(1.0).is_finite() && m.offset.unwrap_or(0.0).is_finite()) {
            return Err(bad("has a multiplier or offset that is not finite"));
        }
        let mimic = Mimic { body: target, multiplier: m.multiplier.unwrap_or(1.0), offset: m.offset.unwrap_or(0.0) };
        bodies[body].joint.as_mut().unwrap().mimic = Some(mimic);
    }
    Ok(())
}

fn collision_shape(g: &urdf_rs::Geometry, link: &str, name: &str, file: &Path) -> Result<Option<Shape>, ModelError> {
    let bad = |reason: String| ModelError::BadCollision {
        file: file.to_path_buf(),
        link: link.to_string(),
        element: name.to_string(),
        reason,
    };
    let shape = match g {
        urdf_rs::Geometry::Box { size } => {
            let h = DVec3::from_array(size.0) * 0.5;
            if !(h.min_element() > 0.0) {
                return Err(bad(format!("<box size> {:?} must be positive in every dimension", size.0)));
            }
            Shape::Box { half_extents: h }
        }
        urdf_rs::Geometry::Cylinder { radius, length } | urdf_rs::Geometry::Capsule { radius, length } => {
            if !(*radius > 0.0) || !(*length >= 0.0) {
                return Err(bad(format!("radius {radius} must be positive and length {length} not negative")));
            }
            // A cylinder becomes the capsule that fits inside its length; a (non-standard) capsule keeps
            // its straight part `length` as ROS tools read it.
            let half_length = match g {
                urdf_rs::Geometry::Cylinder { .. } => (0.5 * length - radius).max(0.0),
                _ => 0.5 * length,
            };
            Shape::Capsule { radius: *radius, half_length }
        }
        urdf_rs::Geometry::Sphere { radius } => {
            if !(*radius > 0.0) {
                return Err(bad(format!("<sphere radius> {radius} must be positive")));
            }
            Shape::Sphere { radius: *radius }
        }
        urdf_rs::Geometry::Mesh { .. } => return Ok(None),
    };
    Ok(Some(shape))
}

/// Names must be unique and every number finite (NaN slips through comparisons, so check it first).
fn check_names_and_numbers(robot: &urdf_rs::Robot, file: &Path) -> Result<(), ModelError> {
    let mut names = std::collections::HashSet::new();
    for l in &robot.links {
        if !names.insert(l.name.as_str()) {
            return Err(ModelError::DuplicateName { file: file.to_path_buf(), element: "link", name: l.name.clone() });
        }
    }
    names.clear();
    for j in &robot.joints {
        if !names.insert(j.name.as_str()) {
            return Err(ModelError::DuplicateName { file: file.to_path_buf(), element: "joint", name: j.name.clone() });
        }
    }
    let bad = |element: String, field: &'static str, value: f64, expected: &'static str| ModelError::BadNumber {
        file: file.to_path_buf(),
        element,
        field,
        value: value.to_string(),
        expected,
    };
    let finite = |element: &dyn Fn() -> String, field: &'static str, values: &[f64]| -> Result<(), ModelError> {
        match values.iter().find(|v| !v.is_finite()) {
            Some(&v) => Err(bad(element(), field, v, "finite")),
            None => Ok(()),
        }
    };
    for j in &robot.joints {
        let el = || format!("joint '{}'", j.name);
        finite(&el, "<origin xyz>", &j.origin.xyz.0)?;
        finite(&el, "<origin rpy>", &j.origin.rpy.0)?;
        finite(&el, "<axis xyz>", &j.axis.xyz.0)?;
        if !matches!(j.joint_type, urdf_rs::JointType::Continuous) {
            finite(&el, "<limit lower/upper>", &[j.limit.lower, j.limit.upper])?;
        }
        for (field, v) in [("<limit effort>", j.limit.effort), ("<limit velocity>", j.limit.velocity)] {
            if !(v >= 0.0) || v.is_nan() {
                return Err(bad(el(), field, v, "a number >= 0"));
            }
        }
        if let Some(d) = &j.dynamics {
            for (field, v) in [("<dynamics damping>", d.damping), ("<dynamics friction>", d.friction)] {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(bad(el(), field, v, "a finite number >= 0"));
                }
            }
        }
    }
    for l in &robot.links {
        let el = || format!("link '{}'", l.name);
        let i = &l.inertial;
        finite(&el, "<inertial><origin>", &[i.origin.xyz.0, i.origin.rpy.0].concat())?;
        finite(&el, "<mass value>", &[i.mass.value])?;
        finite(&el, "<inertia>", &[i.inertia.ixx, i.inertia.ixy, i.inertia.ixz, i.inertia.iyy, i.inertia.iyz, i.inertia.izz])?;
        for c in &l.collision {
            finite(&el, "<collision><origin>", &[c.origin.xyz.0, c.origin.rpy.0].concat())?;
            let dims: Vec<f64> = match &c.geometry {
                urdf_rs::Geometry::Box { size } => size.0.to_vec(),
                urdf_rs::Geometry::Cylinder { radius, length } | urdf_rs::Geometry::Capsule { radius, length } => {
                    vec![*radius, *length]
                }
                urdf_rs::Geometry::Sphere { radius } => vec![*radius],
                urdf_rs::Geometry::Mesh { .. } => vec![],
            };
            finite(&el, "<collision><geometry>", &dims)?;
        }
    }
    Ok(())
}
