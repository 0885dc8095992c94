//! The one rule for a test that needs something the machine may lack (a software Vulkan adapter,
//! `rosmaster`, `check_urdf`): under CI the lack fails the test and names the package that provides
//! it; elsewhere the test prints a SKIPPED line and returns. CI is `CI` set to anything but empty,
//! `0`, `false` or `no` (CI services set `CI=true`, and `.ci/run` exports it), so a CI run can skip
//! nothing.
#![allow(dead_code)]

/// Whether a value of the `CI` variable means a CI run.
pub fn is_ci(value: Option<&str>) -> bool {
    value.is_some_and(|v| !matches!(v.trim().to_ascii_lowercase().as_str(), "" | "0" | "false" | "no"))
}

pub fn under_ci() -> bool {
    is_ci(std::env::var("CI").ok().as_deref())
}

/// `test` cannot run without `what`, which `fix` provides: a failure under CI, else a SKIPPED line.
#[track_caller]
pub fn missing(test: &str, what: &str, fix: &str) {
    missing_when(under_ci(), test, what, fix)
}

#[track_caller]
pub fn missing_when(ci: bool, test: &str, what: &str, fix: &str) {
    assert!(!ci, "{test}: {what}; CI must provide it: {fix}");
    eprintln!("SKIPPED {test}: {what} ({fix} to run it)");
}
