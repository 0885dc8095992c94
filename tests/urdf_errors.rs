//! The URDF loader on small hand-written robots, each broken in one way: every error is the right
//! `ModelError` variant and its message names the file, the element at fault and what to change. Then
//! the shipped Baxter and cabinet, and the mass properties the loader derives (continuous limits,
//! inertia rotated by the inertial origin's rpy, fixed links merged into their movable parent).

use glam::{DMat3, DVec3};
use simtwin::model::{self, Articulation, JointKind, Mimic, ModelError, Shape};
use std::f64::consts::FRAC_PI_2;
use std::path::Path;

/// The name every broken robot is loaded under: each message must carry it.
const FILE: &str = "broken/arm.urdf";

/// A valid three-link arm: base --shoulder (revolute z)--> upper_arm --elbow (revolute y)--> forearm.
const ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="base">
    <collision name="pedestal">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.1"/></geometry>
    </collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="20" velocity="2"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.005"/>
    </inertial>
    <collision name="upper_arm_box">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.3"/></geometry>
    </collision>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="2"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/>
    </inertial>
  </link>
</robot>
"#;

/// The forearm's whole `<inertial>`, for variants that change or remove it.
const FOREARM_INERTIAL: &str = r#"<inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/>
    </inertial>"#;

/// A 1 kg inertial for the extra links some variants add.
const UNIT_INERTIAL: &str =
    r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

/// `text` with `from` replaced by `to`; `from` must occur exactly once, so that no variant silently
/// stays the valid arm.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once in the URDF");
    text.replacen(from, to, 1)
}

/// The arm with `extra` elements added at the end of `<robot>`.
fn arm_with(extra: &str) -> String {
    edit(ARM, "</robot>", &format!("{extra}\n</robot>"))
}

/// A link with a 1 kg inertial.
fn massive_link(name: &str) -> String {
    format!(r#"<link name="{name}">{UNIT_INERTIAL}</link>"#)
}

/// A movable joint with a z axis and limits -1..1.
fn joint(name: &str, kind: &str, parent: &str, child: &str, inner: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="1"/>{inner}</joint>"#
    )
}

fn load(text: &str) -> Result<Articulation, ModelError> {
    model::load_str(text, Path::new(FILE))
}

/// The error that loading `text` must give; its message must start with the file's name.
fn error_of(text: &str) -> ModelError {
    match load(text) {
        Ok(a) => panic!(
            "the broken URDF loaded: joints {:?}, links {:?}",
            a.joint_names(),
            a.links.iter().map(|l| &l.name).collect::<Vec<_>>()
        ),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("{FILE}: ")), "message does not start with the file: {msg}");
            e
        }
    }
}

/// The message names every one of `names` (the element at fault) and carries the fix `hint`.
fn assert_message(e: &ModelError, names: &[&str], hint: &str) {
    let msg = e.to_string();
    assert!(msg.contains(FILE), "message lacks the file {FILE}: {msg}");
    for n in names {
        assert!(msg.contains(n), "message lacks {n:?}: {msg}");
    }
    assert!(msg.contains(hint), "message lacks the hint {hint:?}: {msg}");
}

fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

fn assert_vec_close(a: DVec3, b: DVec3, tol: f64, what: &str) {
    assert!((a - b).abs().max_element() <= tol, "{what}: {a} vs {b}");
}

fn assert_mat_close(a: DMat3, b: DMat3, tol: f64, what: &str) {
    let d = (a - b).to_cols_array();
    assert!(d.iter().all(|v| v.abs() <= tol), "{what}:\n{a}\nvs\n{b}");
}

// ---------------------------------------------------------------------------------------------------
// The valid arm, the base every broken variant starts from.

#[test]
fn valid_arm_loads() {
    let a = load(ARM).unwrap();
    assert_eq!(a.name, "arm");
    assert_eq!(a.file, Path::new(FILE));
    assert_eq!(a.joint_names(), ["shoulder", "elbow"]);
    assert_eq!(a.bodies.len(), 3);
    let (_, elbow) = a.joints().nth(1).unwrap();
    assert_eq!(elbow.kind, JointKind::Revolute);
    assert_eq!((elbow.lower, elbow.upper), (-2.0, 2.0));
    assert_eq!((elbow.effort, elbow.velocity), (10.0, 2.0));
    assert_eq!(elbow.axis, DVec3::Y);
    assert_vec_close(elbow.origin.translation, DVec3::new(0.0, 0.0, 0.3), 1e-15, "elbow origin");
    let forearm = &a.bodies[a.body_index("forearm").unwrap()];
    assert_eq!(forearm.inertia.mass, 0.8);
    assert_vec_close(forearm.inertia.com, DVec3::new(0.0, 0.0, 0.1), 1e-15, "forearm com");
    assert_eq!(a.colliders.len(), 2);
    let pedestal = a.collider("pedestal").unwrap();
    assert_eq!(pedestal.body, 0);
    assert!(matches!(pedestal.shape, Shape::Box { half_extents } if half_extents == DVec3::new(0.1, 0.1, 0.05)));
}

// ---------------------------------------------------------------------------------------------------
// Structure: links, parents, cycles, roots.

#[test]
fn missing_parent_link() {
    let e = error_of(&edit(ARM, r#"<parent link="base"/>"#, r#"<parent link="torso"/>"#));
    assert!(
        matches!(&e, ModelError::MissingLink { joint, role: "parent", link, .. } if joint == "shoulder" && link == "torso"),
        "{e:?}"
    );
    assert_message(&e, &["'shoulder'", "'torso'"], r#"Add <link name="torso"/>"#);
    assert_message(&e, &[], "<parent link=...>");
}

#[test]
fn missing_child_link() {
    let e = error_of(&edit(ARM, r#"<child link="forearm"/>"#, r#"<child link="forarm"/>"#));
    assert!(
        matches!(&e, ModelError::MissingLink { joint, role: "child", link, .. } if joint == "elbow" && link == "forarm"),
        "{e:?}"
    );
    assert_message(&e, &["'elbow'", "'forarm'"], r#"Add <link name="forarm"/>"#);
    assert_message(&e, &[], "<child link=...>");
}

#[test]
fn link_with_two_parent_joints() {
    let e =
        error_of(&arm_with(r#"<joint name="forearm_alias" type="fixed"><parent link="base"/><child link="forearm"/></joint>"#));
    assert!(
        matches!(&e, ModelError::TwoParents { link, first, second, .. }
            if link == "forearm" && first == "elbow" && second == "forearm_alias"),
        "{e:?}"
    );
    assert_message(&e, &["'forearm'", "'elbow'", "'forearm_alias'"], "remove one of the joints");
}

#[test]
fn cycle_beside_a_valid_tree() {
    // loop_a -> loop_b -> loop_c -> loop_a: every loop link has a parent, so base stays the one root.
    let extra = [
        massive_link("loop_a"),
        massive_link("loop_b"),
        massive_link("loop_c"),
        joint("loop_ab", "revolute", "loop_a", "loop_b", ""),
        joint("loop_bc", "revolute", "loop_b", "loop_c", ""),
        joint("loop_ca", "revolute", "loop_c", "loop_a", ""),
    ]
    .join("\n");
    let e = error_of(&arm_with(&extra));
    assert!(matches!(&e, ModelError::Cycle { links, .. } if links == &["loop_a", "loop_b", "loop_c"]), "{e:?}");
    assert_message(&e, &["\"loop_a\"", "\"loop_b\"", "\"loop_c\""], "remove one joint of the cycle");
    assert!(!e.to_string().contains("\"forearm\""), "{e}");
}

#[test]
fn cycle_without_a_root() {
    let text = format!(
        r#"<robot name="ring">{}{}{}{}{}{}</robot>"#,
        massive_link("a"),
        massive_link("b"),
        massive_link("c"),
        joint("ab", "fixed", "a", "b", ""),
        joint("bc", "fixed", "b", "c", ""),
        joint("ca", "fixed", "c", "a", ""),
    );
    let e = error_of(&text);
    assert!(matches!(&e, ModelError::Cycle { links, .. } if links == &["a", "b", "c"]), "{e:?}");
    assert_message(&e, &[r#"["a", "b", "c"]"#], "remove one joint of the cycle");
}

#[test]
fn two_roots() {
    let e = error_of(&arm_with(&massive_link("spare_part")));
    assert!(matches!(&e, ModelError::Roots { count: 2, roots, .. } if roots == &["base", "spare_part"]), "{e:?}");
    assert_message(&e, &["2 root links", "\"base\"", "\"spare_part\""], "connect the others with a joint");
}

#[test]
fn too_many_joints() {
    let mut text = String::from(r#"<robot name="snake"><link name="l0"/>"#);
    for i in 1..=17 {
        text += &massive_link(&format!("l{i}"));
        text += &joint(&format!("j{i}"), "revolute", &format!("l{}", i - 1), &format!("l{i}"), "");
    }
    text += "</robot>";
    let e = error_of(&text);
    assert!(matches!(e, ModelError::TooManyJoints { count: 17, max: 16, .. }), "{e:?}");
    assert_message(&e, &["17 movable joints", "at most 16"], "Fix joints that need not move");
}

// ---------------------------------------------------------------------------------------------------
// Joints.

#[test]
fn unsupported_joint_types() {
    for kind in ["floating", "planar", "spherical"] {
        let e = error_of(&edit(ARM, r#"name="elbow" type="revolute""#, &format!(r#"name="elbow" type="{kind}""#)));
        assert!(
            matches!(&e, ModelError::UnsupportedJoint { joint, kind: k, .. } if joint == "elbow" && k == kind),
            "{kind}: {e:?}"
        );
        assert_message(&e, &["'elbow'", &format!("'{kind}'")], "Use revolute, continuous, prismatic or fixed");
    }
}

#[test]
fn zero_axis() {
    let e = error_of(&edit(ARM, r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#));
    assert!(matches!(&e, ModelError::ZeroAxis { joint, .. } if joint == "elbow"), "{e:?}");
    assert_message(&e, &["'elbow'"], r#"Give a unit axis such as <axis xyz="0 0 1"/>"#);
}

#[test]
fn lower_limit_above_upper() {
    let e = error_of(&edit(ARM, r#"lower="-2" upper="2""#, r#"lower="2" upper="-2""#));
    assert!(
        matches!(&e, ModelError::BadLimits { joint, lower, upper, .. } if joint == "elbow" && *lower == 2.0 && *upper == -2.0),
        "{e:?}"
    );
    assert_message(&e, &["'elbow'", r#"lower="2" upper="-2""#], "lower must not exceed upper");
}

#[test]
fn continuous_joint_has_infinite_limits() {
    let a = load(&edit(ARM, r#"name="elbow" type="revolute""#, r#"name="elbow" type="continuous""#)).unwrap();
    let (_, elbow) = a.joints().find(|(_, j)| j.name == "elbow").unwrap();
    assert_eq!(elbow.kind, JointKind::Revolute);
    assert_eq!(elbow.lower, f64::NEG_INFINITY);
    assert_eq!(elbow.upper, f64::INFINITY);
    // The other joint keeps its finite limits.
    let (_, shoulder) = a.joints().next().unwrap();
    assert_eq!((shoulder.lower, shoulder.upper), (-1.5, 1.5));
}

// ---------------------------------------------------------------------------------------------------
// Mass properties.

#[test]
fn negative_mass() {
    let e = error_of(&edit(ARM, r#"<mass value="0.8"/>"#, r#"<mass value="-0.8"/>"#));
    assert!(matches!(&e, ModelError::NonPositiveMass { link, mass, .. } if link == "forearm" && *mass == -0.8), "{e:?}");
    assert_message(&e, &["'forearm'", r#"<mass value="-0.8"/>"#], "Masses must be positive");
}

#[test]
fn zero_mass_with_an_inertia() {
    let e = error_of(&edit(ARM, r#"<mass value="0.8"/>"#, r#"<mass value="0"/>"#));
    assert!(matches!(&e, ModelError::NonPositiveMass { link, mass, .. } if link == "forearm" && *mass == 0.0), "{e:?}");
    assert_message(&e, &["'forearm'", r#"<mass value="0"/>"#], "remove the <inertial> of a massless frame");
}

#[test]
fn inertia_with_a_negative_moment() {
    let e = error_of(&edit(
        ARM,
        r#"ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002""#,
        r#"ixx="-0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002""#,
    ));
    assert!(matches!(&e, ModelError::BadInertia { link, moments, .. } if link == "forearm" && moments[0] < 0.0), "{e:?}");
    assert_message(&e, &["'forearm'", "no rigid body has"], "positive definite");
}

#[test]
fn inertia_violating_the_triangle_inequality() {
    let e = error_of(&edit(
        ARM,
        r#"ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002""#,
        r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3""#,
    ));
    assert!(
        matches!(&e, ModelError::BadInertia { link, moments, .. } if link == "forearm" && *moments == [1.0, 1.0, 3.0]),
        "{e:?}"
    );
    assert_message(&e, &["'forearm'", "[1.0, 1.0, 3.0]"], "each principal moment no larger than the sum of the other two");
}

#[test]
fn massless_movable_body() {
    let e = error_of(&edit(ARM, FOREARM_INERTIAL, ""));
    assert!(matches!(&e, ModelError::MasslessBody { joint, link, .. } if joint == "elbow" && link == "forearm"), "{e:?}");
    assert_message(&e, &["'elbow'", "'forearm'"], "Give the link (or a link fixed to it) an <inertial>");
}

#[test]
fn massless_link_carrying_a_fixed_massive_link_loads() {
    // The forearm has no inertial of its own, but a 1 kg tool is fixed 0.2 m along its z axis.
    let text = edit(ARM, FOREARM_INERTIAL, "");
    let text = edit(
        &text,
        "</robot>",
        &format!(
            r#"{}<joint name="tool_mount" type="fixed"><parent link="forearm"/><child link="tool"/><origin xyz="0 0 0.2"/></joint></robot>"#,
            massive_link("tool")
        ),
    );
    let a = load(&text).unwrap();
    let forearm = a.body_index("forearm").unwrap();
    assert_eq!(a.body_index("tool"), Some(forearm));
    assert_eq!(a.bodies[forearm].inertia.mass, 1.0);
    assert_vec_close(a.bodies[forearm].inertia.com, DVec3::new(0.0, 0.0, 0.2), 1e-15, "tool com");
}

#[test]
fn inertial_rpy_rotates_the_inertia() {
    // Principal moments (1, 2, 1.5) yawed by 45 degrees: with c = s = 1/sqrt(2),
    // I = R diag(1, 2, 1.5) R^T has Ixx = Iyy = c^2 + 2 s^2 = 1.5, Ixy = c s (1 - 2) = -0.5, Izz = 1.5.
    let rotor = |rpy: &str, inertia: &str| {
        format!(
            r#"<robot name="rotor"><link name="base"/>
            <link name="rotor"><inertial><origin xyz="0.1 0.2 0.3" rpy="{rpy}"/><mass value="2"/>
            <inertia {inertia}/></inertial></link>
            {}</robot>"#,
            joint("spin", "continuous", "base", "rotor", "")
        )
    };
    let a = load(&rotor("0 0 0.78539816339744830962", r#"ixx="1" ixy="0" ixz="0" iyy="2" iyz="0" izz="1.5""#)).unwrap();
    let body = &a.bodies[a.body_index("rotor").unwrap()];
    assert_eq!(body.inertia.mass, 2.0);
    assert_vec_close(body.inertia.com, DVec3::new(0.1, 0.2, 0.3), 1e-15, "rotor com");
    let expected = DMat3::from_cols_array(&[1.5, -0.5, 0.0, -0.5, 1.5, 0.0, 0.0, 0.0, 1.5]);
    assert_mat_close(body.inertia.inertia, expected, 1e-12, "yawed inertia");

    // Roll 90 then yaw 90 (fixed axes, R = Rz Ry Rx) maps local x to y, y to z and z to x, so
    // diag(1, 2, 2.5) becomes diag(2.5, 1, 2). The other order (Rx Rz) would give diag(2, 2.5, 1).
    let a = load(&rotor(&format!("{FRAC_PI_2} 0 {FRAC_PI_2}"), r#"ixx="1" ixy="0" ixz="0" iyy="2" iyz="0" izz="2.5""#)).unwrap();
    let body = &a.bodies[a.body_index("rotor").unwrap()];
    let expected = DMat3::from_diagonal(DVec3::new(2.5, 1.0, 2.0));
    assert_mat_close(body.inertia.inertia, expected, 1e-12, "roll-yaw inertia");
}

// ---------------------------------------------------------------------------------------------------
// Mimics: a revolute finger on the forearm.

/// The arm with a 1 kg revolute `finger` on the forearm, mimicking `target`, plus `extra`.
fn mimic_arm(target: &str, extra: &str) -> String {
    arm_with(&format!(
        "{}\n{}\n{extra}",
        massive_link("finger_link"),
        joint(
            "finger",
            "revolute",
            "forearm",
            "finger_link",
            &format!(r#"<mimic joint="{target}" multiplier="0.5" offset="0.1"/>"#)
        )
    ))
}

const MIMIC_HINT: &str = "Point the mimic at a movable joint that is not itself a mimic";

#[test]
fn mimic_of_a_movable_joint_loads() {
    let a = load(&mimic_arm("elbow", "")).unwrap();
    assert_eq!(a.joint_names(), ["shoulder", "elbow", "finger"]);
    let finger = &a.bodies[a.body_index("finger_link").unwrap()];
    let mimic = finger.joint.as_ref().unwrap().mimic;
    let elbow = a.body_index("forearm").unwrap();
    assert_eq!(mimic, Some(Mimic { body: elbow, multiplier: 0.5, offset: 0.1 }));
}

#[test]
fn mimic_of_a_missing_joint() {
    let e = error_of(&mimic_arm("wrist", ""));
    assert!(
        matches!(&e, ModelError::BadMimic { joint, target, reason: "does not exist", .. }
            if joint == "finger" && target == "wrist"),
        "{e:?}"
    );
    assert_message(&e, &["'finger'", r#"<mimic joint="wrist">"#, "does not exist"], MIMIC_HINT);
}

#[test]
fn mimic_of_a_fixed_joint() {
    let mount = format!(
        r#"{}<joint name="tool_mount" type="fixed"><parent link="forearm"/><child link="tool"/></joint>"#,
        massive_link("tool")
    );
    let e = error_of(&mimic_arm("tool_mount", &mount));
    assert!(
        matches!(&e, ModelError::BadMimic { joint, target, reason: "is a fixed joint", .. }
            if joint == "finger" && target == "tool_mount"),
        "{e:?}"
    );
    assert_message(&e, &["'finger'", r#"<mimic joint="tool_mount">"#, "is a fixed joint"], MIMIC_HINT);
}

#[test]
fn mimic_of_itself() {
    let e = error_of(&mimic_arm("finger", ""));
    assert!(
        matches!(&e, ModelError::BadMimic { joint, target, reason: "is the joint itself", .. }
            if joint == "finger" && target == "finger"),
        "{e:?}"
    );
    assert_message(&e, &["'finger'", r#"<mimic joint="finger">"#, "is the joint itself"], MIMIC_HINT);
}

#[test]
fn mimic_of_a_mimic() {
    // finger follows the elbow; thumb follows finger, which is itself a mimic.
    let thumb = format!(
        "{}{}",
        massive_link("thumb_link"),
        joint("thumb", "revolute", "forearm", "thumb_link", r#"<mimic joint="finger"/>"#)
    );
    let e = error_of(&mimic_arm("elbow", &thumb));
    assert!(
        matches!(&e, ModelError::BadMimic { joint, target, reason: "is itself a mimic", .. }
            if joint == "thumb" && target == "finger"),
        "{e:?}"
    );
    assert_message(&e, &["'thumb'", r#"<mimic joint="finger">"#, "is itself a mimic"], MIMIC_HINT);
}

// ---------------------------------------------------------------------------------------------------
// Collisions and parsing.

#[test]
fn box_with_a_zero_size() {
    let e = error_of(&edit(ARM, r#"<box size="0.05 0.05 0.3"/>"#, r#"<box size="0.05 0 0.3"/>"#));
    assert!(
        matches!(&e, ModelError::BadCollision { link, element, .. } if link == "upper_arm" && element == "upper_arm_box"),
        "{e:?}"
    );
    assert_message(&e, &["'upper_arm'", "upper_arm_box", "[0.05, 0.0, 0.3]"], "must be positive in every dimension");
}

#[test]
fn unnamed_collision_is_named_after_its_link() {
    let e = error_of(
        &edit(ARM, r#"<collision name="upper_arm_box">"#, "<collision>")
            .replace(r#"<box size="0.05 0.05 0.3"/>"#, r#"<box size="0.05 0.05 -0.3"/>"#),
    );
    assert!(
        matches!(&e, ModelError::BadCollision { link, element, .. } if link == "upper_arm" && element == "upper_arm/0"),
        "{e:?}"
    );
    assert_message(&e, &["'upper_arm'", "upper_arm/0"], "must be positive in every dimension");
}

#[test]
fn invalid_xml() {
    // The forearm's <link> is never closed.
    let e = error_of(&edit(ARM, "    </inertial>\n  </link>\n</robot>", "    </inertial>\n</robot>"));
    assert!(matches!(&e, ModelError::Parse { message, .. } if !message.is_empty()), "{e:?}");
    assert_message(&e, &["not valid URDF"], "Check the XML against the URDF 1.0 schema");
}

#[test]
fn joint_without_a_child_is_a_parse_error() {
    let e = error_of(&edit(ARM, r#"<child link="forearm"/>"#, ""));
    assert!(matches!(&e, ModelError::Parse { message, .. } if message.contains("child")), "{e:?}");
    assert_message(&e, &["not valid URDF", "child"], "every <joint> a type, <parent> and <child>");
}

#[test]
fn unreadable_file_is_an_io_error() {
    let path = Path::new("broken/no_such_dir/arm.urdf");
    let e = model::load_file(path).unwrap_err();
    assert!(matches!(&e, ModelError::Io { file, .. } if file == path), "{e:?}");
    assert!(e.to_string().starts_with("broken/no_such_dir/arm.urdf: cannot read"), "{e}");
}

// ---------------------------------------------------------------------------------------------------
// The shipped assets.

/// The sum of every `<mass value="...">` in a URDF, read with a plain string scan.
fn urdf_mass_sum(text: &str) -> (f64, usize) {
    let key = "<mass value=\"";
    let mut sum = 0.0;
    let mut count = 0;
    for (at, _) in text.match_indices(key) {
        let rest = &text[at + key.len()..];
        let value = &rest[..rest.find('"').unwrap()];
        sum += value.parse::<f64>().unwrap();
        count += 1;
    }
    (sum, count)
}

#[test]
fn baxter_joints_in_order() {
    let a = model::baxter().unwrap();
    assert_eq!(
        a.joint_names(),
        [
            "right_s0",
            "right_s1",
            "right_e0",
            "right_e1",
            "right_w0",
            "right_w1",
            "right_w2",
            "right_gripper_l_finger_joint",
            "right_gripper_r_finger_joint",
        ]
    );
    assert_eq!(a.bodies.len(), 10);
    assert_eq!(a.bodies[0].name, "base");
    assert!(a.bodies[0].joint.is_none());
    // Topological: every body's parent comes before it.
    for (i, b) in a.bodies.iter().enumerate().skip(1) {
        assert!(b.parent.unwrap() < i, "body {} has parent {:?}", b.name, b.parent);
    }
    let (_, s0) = a.joints().next().unwrap();
    assert_eq!((s0.lower, s0.upper, s0.damping), (-1.70168, 1.70168, 0.7));
}

#[test]
fn baxter_r_finger_mimics_l_finger() {
    let a = model::baxter().unwrap();
    let l = a.body_index("right_gripper_l_finger").unwrap();
    let r = a.body_index("right_gripper_r_finger").unwrap();
    let l_joint = a.bodies[l].joint.as_ref().unwrap();
    let r_joint = a.bodies[r].joint.as_ref().unwrap();
    assert_eq!(l_joint.name, "right_gripper_l_finger_joint");
    assert_eq!(r_joint.name, "right_gripper_r_finger_joint");
    assert_eq!(l_joint.kind, JointKind::Prismatic);
    assert_eq!(r_joint.kind, JointKind::Prismatic);
    assert_eq!(l_joint.mimic, None);
    assert_eq!(r_joint.mimic, Some(Mimic { body: l, multiplier: -1.0, offset: 0.0 }));
}

#[test]
fn baxter_fixed_links_merge_into_their_movable_parent() {
    let a = model::baxter().unwrap();
    let wrist = a.body_index("right_wrist").unwrap();
    assert_eq!(a.bodies[wrist].joint.as_ref().unwrap().name, "right_w2");
    for link in ["right_hand", "right_gripper_base", "right_gripper"] {
        assert_eq!(a.body_index(link), Some(wrist), "{link}");
        assert!(a.bodies.iter().all(|b| b.name != link), "{link} is a body of its own");
    }
    assert_eq!(a.body_index("right_arm_mount"), Some(0));
    assert_eq!(a.body_index("base"), Some(0));
    // Every URDF link is still there by name, in one body or another.
    let text = std::fs::read_to_string(model::asset_path("baxter/baxter.urdf")).unwrap();
    let key = "<link name=\"";
    let names: Vec<&str> = text
        .match_indices(key)
        .map(|(at, _)| {
            let rest = &text[at + key.len()..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect();
    assert_eq!(names.len(), 14);
    assert_eq!(a.links.len(), names.len());
    for name in names {
        assert!(a.link(name).is_some(), "link {name} is missing");
    }

    // The wrist body carries wrist + hand + gripper base, with the merged centre of mass.
    let (m_w, m_h, m_g) = (0.35093, 0.19125, 0.3);
    let body = &a.bodies[wrist].inertia;
    assert_close(body.mass, m_w + m_h + m_g, 1e-12, "wrist body mass");
    let com = (DVec3::new(0.00198, 0.00125, 0.01855) * m_w
        + DVec3::new(0.01093, 0.00042, 0.11355 - 0.01532) * m_h
        + DVec3::new(0.0, 0.0, 0.11355 + 0.025) * m_g)
        / (m_w + m_h + m_g);
    assert_vec_close(body.com, com, 1e-12, "wrist body com");

    // The fingers hang off the gripper base, i.e. off the wrist body, 0.02 m above the base frame.
    for (link, y) in [("right_gripper_l_finger", -0.0015), ("right_gripper_r_finger", 0.0015)] {
        let b = &a.bodies[a.body_index(link).unwrap()];
        assert_eq!(b.parent, Some(wrist), "{link}");
        let origin = b.joint.as_ref().unwrap().origin;
        assert_vec_close(origin.translation, DVec3::new(0.0, y, 0.11355 + 0.025 + 0.02), 1e-12, link);
    }
}

#[test]
fn baxter_total_mass_is_the_sum_of_the_urdf_masses() {
    let text = std::fs::read_to_string(model::asset_path("baxter/baxter.urdf")).unwrap();
    let (sum, count) = urdf_mass_sum(&text);
    assert_eq!(count, 11);
    let a = model::baxter().unwrap();
    let total: f64 = a.bodies.iter().map(|b| b.inertia.mass).sum();
    assert_close(total, sum, 1e-12, "Baxter total mass");
}

#[test]
fn baxter_gripper_frame_sits_on_the_wrist_z_axis() {
    let a = model::baxter().unwrap();
    let wrist = a.link("right_wrist").unwrap();
    let gripper = a.link("right_gripper").unwrap();
    assert_eq!(gripper.body, wrist.body);
    assert_eq!(wrist.pose, model::Pose::IDENTITY);
    assert_vec_close(gripper.pose.translation, DVec3::new(0.0, 0.0, 0.27125), 1e-12, "right_gripper");
    assert_mat_close(gripper.pose.rotation, DMat3::IDENTITY, 1e-15, "right_gripper rotation");
    let hand = a.link("right_hand").unwrap();
    assert_vec_close(hand.pose.translation, DVec3::new(0.0, 0.0, 0.11355), 1e-12, "right_hand");
}

#[test]
fn cabinet_drawer() {
    let a = model::cabinet().unwrap();
    assert_eq!(a.joint_names(), ["drawer_top_joint"]);
    let (body, j) = a.joints().next().unwrap();
    assert_eq!(j.kind, JointKind::Prismatic);
    assert_eq!((j.lower, j.upper), (0.0, 0.4));
    assert_eq!(j.damping, 10.0);
    assert_eq!(j.friction, 1.0);
    assert_eq!(j.axis, DVec3::X);
    assert_eq!(a.body_index("drawer_top"), Some(body));
    assert_eq!(a.body_index("drawer_handle_top"), Some(body));
    assert_close(a.bodies[body].inertia.mass, 2.1, 1e-12, "drawer + handle mass");

    let handle = a.collider("handle_bar").unwrap();
    assert_eq!(handle.link, "drawer_handle_top");
    assert_eq!(handle.body, body);
    match handle.shape {
        Shape::Capsule { radius, half_length } => {
            assert_eq!(radius, 0.0108);
            // A cylinder of length 0.1682 becomes the capsule whose caps stay inside it.
            assert_close(half_length, 0.5 * 0.1682 - 0.0108, 1e-12, "handle half length");
        }
        other => panic!("handle_bar is {other:?}, not a capsule"),
    }
    assert_vec_close(handle.pose.translation, DVec3::new(0.3005, 0.0, 0.01055), 1e-12, "handle pose");

    let drawer = a.collider("drawer_box").unwrap();
    assert_eq!(drawer.link, "drawer_top");
    assert_eq!(drawer.body, body);
    match drawer.shape {
        Shape::Box { half_extents } => assert_vec_close(half_extents, DVec3::new(0.26535, 0.379, 0.052), 1e-12, "drawer box"),
        other => panic!("drawer_box is {other:?}, not a box"),
    }
    for fixed in ["lower_body", "back", "top"] {
        assert_eq!(a.collider(fixed).unwrap().body, 0, "{fixed}");
    }
}

#[test]
fn non_finite_numbers_are_rejected() {
    let cases = [
        (edit(ARM, r#"<axis xyz="0 0 1"/>"#, r#"<axis xyz="nan 0 1"/>"#), "joint 'shoulder'", "<axis xyz>"),
        (edit(ARM, r#"lower="-1.5""#, r#"lower="nan""#), "joint 'shoulder'", "<limit lower/upper>"),
        (
            edit(ARM, r#"<origin xyz="0 0 0.3" rpy="0 0 0"/>"#, r#"<origin xyz="inf 0 0.3" rpy="0 0 0"/>"#),
            "joint 'elbow'",
            "<origin xyz>",
        ),
        (edit(ARM, r#"<mass value="0.8"/>"#, r#"<mass value="inf"/>"#), "link 'forearm'", "<mass value>"),
        (edit(ARM, r#"<box size="0.2 0.2 0.1"/>"#, r#"<box size="nan 0.2 0.1"/>"#), "link 'base'", "<collision><geometry>"),
    ];
    for (text, element, field) in cases {
        let e = error_of(&text);
        assert!(matches!(&e, ModelError::BadNumber { element: el, field: f, .. } if el == element && *f == field), "{e}");
        assert_message(&e, &[element, field], "finite");
    }
    let e = error_of(&edit(
        ARM,
        r#"<limit lower="-2" upper="2" effort="10" velocity="2"/>"#,
        r#"<limit lower="-2" upper="2" effort="10" velocity="2"/><dynamics damping="-5"/>"#,
    ));
    assert!(matches!(&e, ModelError::BadNumber { field: "<dynamics damping>", .. }), "{e}");
}

#[test]
fn movable_joint_without_limit_is_rejected() {
    let e = error_of(&edit(ARM, r#"<limit lower="-2" upper="2" effort="10" velocity="2"/>"#, ""));
    assert!(matches!(&e, ModelError::MissingLimit { joint, kind: "revolute", .. } if joint == "elbow"), "{e}");
    assert_message(&e, &["elbow"], "continuous");
}

#[test]
fn duplicate_names_are_rejected() {
    let e = error_of(&arm_with(&massive_link("forearm")));
    assert!(matches!(&e, ModelError::DuplicateName { element: "link", name, .. } if name == "forearm"), "{e}");
    let e = error_of(&arm_with(&format!("{}{}", massive_link("hand"), joint("elbow", "revolute", "forearm", "hand", ""))));
    assert!(matches!(&e, ModelError::DuplicateName { element: "joint", name, .. } if name == "elbow"), "{e}");
    assert_message(&e, &["elbow"], "rename one");
}

#[test]
fn cycle_lists_only_its_own_links() {
    let extra = format!(
        "{}{}{}{}{}{}{}",
        massive_link("a"),
        massive_link("b"),
        massive_link("c"),
        massive_link("d"),
        r#"<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>"#,
        r#"<joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint><joint name="ca" type="fixed"><parent link="c"/><child link="a"/></joint>"#,
        r#"<joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>"#
    );
    let e = error_of(&arm_with(&extra));
    match &e {
        ModelError::Cycle { links, .. } => {
            let mut l = links.clone();
            l.sort();
            assert_eq!(l, vec!["a", "b", "c"], "{e}");
        }
        _ => panic!("{e}"),
    }
}

#[test]
fn mimic_on_a_fixed_joint_or_across_kinds_is_rejected() {
    let extra = format!(
        "{}{}",
        massive_link("tool"),
        r#"<joint name="tool_mount" type="fixed"><parent link="forearm"/><child link="tool"/><mimic joint="elbow"/></joint>"#
    );
    let e = error_of(&arm_with(&extra));
    assert!(matches!(&e, ModelError::BadMimic { joint, .. } if joint == "tool_mount"), "{e}");
    let extra =
        format!("{}{}", massive_link("slider"), joint("slide", "prismatic", "forearm", "slider", r#"<mimic joint="elbow"/>"#));
    let e = error_of(&arm_with(&extra));
    assert!(matches!(&e, ModelError::BadMimic { joint, reason, .. } if joint == "slide" && reason.contains("units")), "{e}");
}

#[test]
fn point_mass_loads() {
    let text = edit(
        ARM,
        r#"<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/>"#,
        r#"<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#,
    );
    let a = load(&text).expect("a point mass is a valid inertial");
    let forearm = &a.bodies[a.body_index("forearm").unwrap()];
    assert_eq!(forearm.inertia.mass, 0.8);
    assert!(forearm.inertia.inertia.abs_diff_eq(DMat3::ZERO, 1e-20), "{:?}", forearm.inertia.inertia);
}
