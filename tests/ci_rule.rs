//! The skip rule every test that needs a tool or a device follows (`tests/common/ci.rs`): CI as CI
//! services and `.ci/run` set it fails a test whose tool is missing; only outside CI is it skipped.

#[path = "common/ci.rs"]
mod ci;

#[test]
fn ci_values() {
    for v in ["true", "TRUE", "1", "yes", "github"] {
        assert!(ci::is_ci(Some(v)), "CI={v} is a CI run");
    }
    for v in [None, Some(""), Some("0"), Some("false"), Some("False"), Some("no")] {
        assert!(!ci::is_ci(v), "CI={v:?} is not a CI run");
    }
}

#[test]
fn a_missing_tool_fails_under_ci_and_is_skipped_elsewhere() {
    let under = std::panic::catch_unwind(|| ci::missing_when(true, "t", "no `rosmaster`", "apt-get install python3-rosmaster"));
    let message = under.expect_err("a missing tool under CI fails the test");
    let text = message.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(text.contains("rosmaster") && text.contains("apt-get install"), "{text}");
    ci::missing_when(false, "t", "no `rosmaster`", "apt-get install python3-rosmaster");
}

#[test]
fn ci_script_exports_ci() {
    // Without it a CI run would skip every shader and ROS test and pass.
    let script = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/.ci/run")).unwrap();
    assert!(script.lines().any(|l| l.trim() == "export CI=true"), ".ci/run must export CI=true");
}
