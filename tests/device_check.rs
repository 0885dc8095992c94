//! The device check (`simtwin bench --all`, `benches/device.sh`) at its small sizes on lavapipe, so that
//! it cannot rot before a hardware GPU runs it: it finishes, device.json names every figure the check
//! promises (physics alone at each size on both engines, the training loop, the learner's updates per
//! second, the parity with the CPU reference) with a measured value, device.png is written, and the
//! adapter probe says once which adapter it chose, with no `error:` line, on a machine without a
//! display (no Wayland display, no XDG_RUNTIME_DIR).

mod common;

use std::process::Command;

#[test]
fn the_small_device_check_names_every_figure_and_prints_no_error() {
    if common::software().is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("simtwin-device-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_simtwin"))
        .args(["bench", "--all", "--small", "--adapter", "software", "--out"])
        .arg(&dir)
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "bench --all --small failed:\n{stdout}\n{stderr}");
    let errors: Vec<&str> = stdout.lines().chain(stderr.lines()).filter(|l| l.contains("error:")).collect();
    assert!(errors.is_empty(), "lines with `error:` where nothing is wrong: {errors:?}");
    let probes: Vec<&str> = stderr.lines().filter(|l| l.starts_with("GPU: ")).collect();
    assert_eq!(probes.len(), 1, "the probe says once which adapter it chose: {probes:?}\n{stderr}");
    assert!(probes[0].contains("as asked (--adapter software)"), "{}", probes[0]);

    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("device.json")).unwrap()).unwrap();
    let number = |v: &serde_json::Value, what: &str| -> f64 {
        let x = v.as_f64().unwrap_or_else(|| panic!("device.json has no number for {what}: {v}"));
        assert!(x.is_finite(), "{what} = {x}");
        x
    };
    let physics = report["physics"].as_array().expect("physics rows");
    for (backend, envs) in [("gpu", 64), ("gpu", 256), ("cpu", 64)] {
        let row = physics
            .iter()
            .find(|r| r["backend"] == backend && r["envs"] == envs)
            .unwrap_or_else(|| panic!("no physics row for {backend} at {envs} environments: {physics:?}"));
        assert!(number(&row["env_steps_per_s"], "physics env-steps/s") > 0.0);
    }
    let l = &report["training_loop"];
    assert_eq!(l["envs"], 64);
    assert!(number(&l["env_steps_per_s"], "the training loop's env-steps/s") > 0.0);
    assert!(number(&l["updates"], "the training loop's updates") > 0.0, "the loop must learn: {l}");
    assert!(number(&l["updates_per_s"], "the training loop's updates/s") > 0.0);
    // With the GPU learner the loop is the device-resident one, and it says what crossed.
    if l["learner"].as_str().unwrap_or("").starts_with("wgpu") {
        assert!(l["device_resident_loop"].is_object(), "{l}");
    }
    assert!(l["per_env_step"].is_object(), "the GPU engine counts its traffic: {l}");
    let learner = report["learner"].as_array().expect("learner rows");
    assert!(learner.iter().any(|r| r["batch"] == 256 && number(&r["updates_per_s"], "updates/s") > 0.0), "{learner:?}");
    let p = &report["parity"];
    for key in ["worst_joint_rad", "worst_drawer_m", "worst_contact_force_share", "peak_contact_force_n"] {
        number(&p[key], key);
    }
    assert!(number(&p["peak_contact_force_n"], "peak contact force") > 1.0, "the pads must press on the bar: {p}");
    assert_eq!(p["within_bounds"], true, "lavapipe keeps the parity test's bounds: {p}");
    assert!(number(&report["wall_time_s"], "wall time") > 0.0);
    let png = std::fs::read(dir.join("device.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "device.png is a PNG");
    let _ = std::fs::remove_dir_all(&dir);
}
