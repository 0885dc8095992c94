use simtwin::model::*;
use std::path::Path;

fn robot(body: &str) -> String {
    format!(r#"<robot name="arm">{body}</robot>"#)
}
const L: &str = r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn show(label: &str, text: &str) {
    match load_str(text, Path::new("broken/arm.urdf")) {
        Ok(a) => println!("{label}: OK joints={:?} bodies={:?} colliders={:?}", a.bodies.iter().map(|b| b.joint.clone()).collect::<Vec<_>>(), a.bodies.iter().map(|b| (&b.name, b.inertia.mass)).collect::<Vec<_>>(), a.colliders),
        Err(e) => println!("{label}: ERR {e:?}\n   {e}"),
    }
}

#[test]
fn probe() {
    let j = |axis: &str, lim: &str| robot(&format!(r#"<link name="a"/><link name="b">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="{axis}"/>{lim}</joint>"#));
    show("nan axis", &j("nan 0 1", r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#));
    show("inf axis", &j("inf 0 1", r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#));
    show("nan limit", &j("0 0 1", r#"<limit lower="nan" upper="1" effort="1" velocity="1"/>"#));
    show("no limit", &j("0 0 1", ""));
    show("no velocity", &j("0 0 1", r#"<limit lower="-1" upper="1" effort="1"/>"#));
    let bx = |size: &str| robot(&format!(r#"<link name="a"><collision><geometry><box size="{size}"/></geometry></collision></link>"#));
    show("nan box", &bx("nan 1 1"));
    show("inf box", &bx("inf 1 1"));
    show("zero box", &bx("0 1 1"));
    show("dup links", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><link name="b">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("point mass", &robot(&format!(r#"<link name="a"/><link name="b"><inertial><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("cycle+tail", &robot(&format!(r#"<link name="r"/><link name="a">{L}</link><link name="b">{L}</link><link name="c">{L}</link><link name="d">{L}</link>
      <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
      <joint name="ca" type="fixed"><parent link="c"/><child link="a"/></joint>
      <joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>"#)));
    show("bad xml", r#"<robot name="arm"><link name="a"></robot>"#);
    show("no child", r#"<robot name="arm"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/></joint></robot>"#);
    show("no type", r#"<robot name="arm"><link name="a"/><link name="b"/><joint name="j"><parent link="a"/><child link="b"/></joint></robot>"#);
    show("bad type", r#"<robot name="arm"><link name="a"/><link name="b"/><joint name="j" type="hinge"><parent link="a"/><child link="b"/></joint></robot>"#);
    show("v1.2 bad limits", &j("0 0 1", r#"<limit lower="1" upper="-1" effort="1" velocity="1"/>"#).replace(r#"name="arm""#, r#"name="arm" version="1.2""#));
    show("mimic on fixed", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><link name="c">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><joint name="k" type="fixed"><parent link="b"/><child link="c"/><mimic joint="nope"/></joint>"#)));
    show("mimic kinds", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><link name="c">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><joint name="k" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j"/></joint>"#)));
    show("dup joint names", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><link name="c">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><joint name="j" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("massless inertial mesh", &robot(&format!(r#"<link name="a"><collision><geometry><mesh filename="x.stl"/></geometry></collision></link>"#)));
    show("neg cyl", &robot(r#"<link name="a"><collision><geometry><cylinder radius="0.1" length="-1"/></geometry></collision></link>"#));
    show("nan origin", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="nan 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("nan inertial origin", &robot(&format!(r#"<link name="a"/><link name="b"><inertial><origin xyz="nan 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("inf mass", &robot(&format!(r#"<link name="a"/><link name="b"><inertial><mass value="inf"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#)));
    show("neg damping", &robot(&format!(r#"<link name="a"/><link name="b">{L}</link><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="-5"/></joint>"#)));
}
