//! The shipped URDFs must load in the reference URDF parser (urdfdom's `check_urdf`, Debian package
//! `liburdfdom-tools`), not only in urdf-rs. CI installs it and a missing tool fails there; elsewhere the
//! test says that it was skipped and why.

#[path = "common/ci.rs"]
mod ci;

use std::process::Command;

#[test]
fn shipped_urdfs_pass_urdfdom() {
    let root = env!("CARGO_MANIFEST_DIR");
    let probe = Command::new("check_urdf").arg("--help").output();
    if probe.is_err() {
        ci::missing("shipped_urdfs_pass_urdfdom", "no `check_urdf` on PATH", "apt-get install liburdfdom-tools");
        return;
    }
    for (file, root_link, links) in [("assets/baxter/baxter.urdf", "base", 14), ("assets/cabinet/cabinet.urdf", "sektion", 3)] {
        let out = Command::new("check_urdf").arg(format!("{root}/{file}")).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "check_urdf rejected {file}: {text}{}", String::from_utf8_lossy(&out.stderr));
        assert!(text.contains(&format!("root Link: {root_link}")), "{file}: {text}");
        // One line per link: the root line plus one "child(" line for every other link.
        let children = text.lines().filter(|l| l.trim_start().starts_with("child(")).count();
        assert_eq!(children + 1, links, "{file}: {text}");
    }
}
