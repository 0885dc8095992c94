use std::path::PathBuf;

/// A model that cannot be simulated. Every variant names the file, the URDF element at fault and what to
/// change, so that a user can fix the file without reading the loader.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{file}: cannot read: {cause}")]
    Io { file: PathBuf, cause: std::io::Error },
    #[error("{file}: not valid URDF: {message}. Check the XML against the URDF 1.0 schema (every <link> and <joint> needs a name, every <joint> a type, <parent> and <child>)")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: joint '{joint}' names {role} link '{link}', which does not exist. Add <link name=\"{link}\"/> or correct the joint's <{role} link=...>")]
    MissingLink { file: PathBuf, joint: String, role: &'static str, link: String },
    #[error("{file}: link '{link}' is the child of two joints ('{first}' and '{second}'). A link has one parent: remove one of the joints")]
    TwoParents { file: PathBuf, link: String, first: String, second: String },
    #[error("{file}: the links {links:?} form a cycle through their joints. A URDF is a tree: remove one joint of the cycle")]
    Cycle { file: PathBuf, links: Vec<String> },
    #[error("{file}: the model has {count} root links {roots:?} (links that are no joint's child). A URDF has exactly one root: connect the others with a joint")]
    Roots { file: PathBuf, count: usize, roots: Vec<String> },
    #[error("{file}: joint '{joint}' has type '{kind}', which SimTwin does not simulate. Use revolute, continuous, prismatic or fixed")]
    UnsupportedJoint { file: PathBuf, joint: String, kind: String },
    #[error("{file}: link '{link}' has <mass value=\"{mass}\"/>. Masses must be positive: give the real mass, or remove the <inertial> of a massless frame")]
    NonPositiveMass { file: PathBuf, link: String, mass: f64 },
    #[error("{file}: link '{link}' has an <inertia> that no rigid body has (principal moments {moments:?}). Give the inertia about the centre of mass in the <inertial> frame: positive definite, each principal moment no larger than the sum of the other two (all zero for a point mass)")]
    BadInertia { file: PathBuf, link: String, moments: [f64; 3] },
    #[error("{file}: joint '{joint}' moves link '{link}', whose subtree has no mass. Give the link (or a link fixed to it) an <inertial>")]
    MasslessBody { file: PathBuf, joint: String, link: String },
    #[error("{file}: joint '{joint}' has <mimic joint=\"{target}\">, which {reason}. Point the mimic at a movable joint that is not itself a mimic")]
    BadMimic { file: PathBuf, joint: String, target: String, reason: &'static str },
    #[error("{file}: joint '{joint}' has a zero <axis>. Give a unit axis such as <axis xyz=\"0 0 1\"/>")]
    ZeroAxis { file: PathBuf, joint: String },
    #[error("{file}: joint '{joint}' has <limit lower=\"{lower}\" upper=\"{upper}\">: lower must not exceed upper")]
    BadLimits { file: PathBuf, joint: String, lower: f64, upper: f64 },
    #[error("{file}: link '{link}' has a collision {element} that SimTwin cannot use: {reason}")]
    BadCollision { file: PathBuf, link: String, element: String, reason: String },
    #[error("{file}: {element} has {field} = {value}, which is not {expected}. Give a finite number")]
    BadNumber { file: PathBuf, element: String, field: &'static str, value: String, expected: &'static str },
    #[error("{file}: joint '{joint}' is {kind} but has no <limit>. URDF requires <limit lower upper effort velocity> on revolute and prismatic joints (use type=\"continuous\" for an unlimited revolute joint)")]
    MissingLimit { file: PathBuf, joint: String, kind: &'static str },
    #[error("{file}: two {element}s are named '{name}'. Names must be unique: rename one")]
    DuplicateName { file: PathBuf, element: &'static str, name: String },
    #[error("{file}: the model has {count} movable joints; the solver holds at most {max}. Fix joints that need not move, or raise the limit in physics")]
    TooManyJoints { file: PathBuf, count: usize, max: usize },
}
