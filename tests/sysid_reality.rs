//! The hidden-reality format: parsing, errors, and what it changes in the parameters and the samples.

use simtwin::config::Config;
use simtwin::physics::Params;
use simtwin::sysid::{library, Reality, Sample};

const EXAMPLE: &str = r#"
seed = 3
[noise]
position = 0.001
wrench = 0.5

[[effect]]
name = "joint_viscous_damping"
joint = "right_e1"
damping = 4.0

[[effect]]
name = "actuator_delay"
delay = 0.02

[[effect]]
name = "cabinet_offset"
dx = 0.03
dy = -0.02

[[effect]]
name = "cabinet_yaw"
dyaw = 0.05

[[effect]]
name = "handle_size"
radius = 0.012
half_length = 0.06

[[effect]]
name = "force_sensor_bias"
fx = 1.0
fy = 0
fz = -2.5
"#;

#[test]
fn reality_changes_parameters_and_samples() {
    let r = Reality::from_toml_str(EXAMPLE, "example.toml").unwrap();
    assert_eq!(r.seed, 3);
    assert_eq!(r.effects.len(), 6);
    let cfg = Config::default_embedded();
    let (scene, nominal) = cfg.model.build().unwrap();
    let h = cfg.model.physics.physics_dt();
    let mut p: Params<f32> = nominal;
    r.apply_to_params(&scene, h, &mut p).unwrap();
    let e1 = scene.tree.dof_index("right_e1").unwrap();
    assert!((p.damping[e1] - nominal.damping[e1] - 4.0).abs() < 1e-6);
    assert_eq!(p.delay, 12.0, "20 ms at 600 Hz");
    assert!((p.cabinet_base[0] - nominal.cabinet_base[0] - 0.03).abs() < 1e-6);
    assert!((p.cabinet_base[1] - nominal.cabinet_base[1] + 0.02).abs() < 1e-6);
    assert!((p.cabinet_base[3] - nominal.cabinet_base[3] - 0.05).abs() < 1e-6, "the cabinet's yaw");
    assert_eq!(p.handle_radius, 0.012);

    let clean =
        Sample { position: vec![0.0; 8], velocity: vec![0.0; 8], effort: vec![0.0; 8], wrench: [0.0; 6], drawer: Some(0.1) };
    let mut a = clean.clone();
    r.apply_to_sample(5, &mut a);
    let mut b = clean.clone();
    r.apply_to_sample(5, &mut b);
    assert_eq!(a, b, "the noise of a sample depends only on the seed and its index");
    let mut c = clean.clone();
    r.apply_to_sample(6, &mut c);
    assert_ne!(a, c);
    assert_eq!(a.velocity, clean.velocity, "no velocity noise was asked for");
    // Many samples: the bias and the noise level come out.
    let n = 4000;
    let (mut sum, mut sq) = (0.0, 0.0);
    for i in 0..n {
        let mut s = clean.clone();
        r.apply_to_sample(i, &mut s);
        sum += s.wrench[2];
        sq += s.position[0] * s.position[0];
    }
    assert!((sum / n as f64 + 2.5).abs() < 0.05, "{}", sum / n as f64);
    assert!(((sq / n as f64).sqrt() - 0.001).abs() < 0.0001);

    // It writes back to the same reality.
    let again = Reality::from_toml_str(&r.to_toml(), "again").unwrap();
    assert_eq!(again, r);
}

#[test]
fn bad_reality_files_say_what_to_fix() {
    for (text, expect) in [
        ("[[effect]]\nname = \"warp_drive\"\n", "unknown effect `warp_drive`"),
        ("[[effect]]\nname = \"joint_viscous_damping\"\ndamping = 1.0\n", "give `joint"),
        ("[[effect]]\nname = \"payload\"\n", "parameter `mass`"),
        ("[[effect]]\nname = \"payload\"\nmass = 1.0\nmas = 2.0\n", "unknown key `mas`"),
        ("[noise]\npositon = 0.1\n", "unknown field `positon`"),
        ("[noise]\nposition = -0.1\n", "must be >= 0"),
        ("[noise]\neffort = nan\n", "noise.effort"),
        ("sed = 1\n", "unknown field `sed`"),
        ("seed = -1\n", "seed"),
        ("[[effect]]\nname = \"payload\"\nmass = \"heavy\"\n", "mass"),
    ] {
        let e = Reality::from_toml_str(text, "r.toml").unwrap_err().to_string();
        assert!(e.contains("r.toml") && e.contains(expect), "{text}: {e}");
    }
    let r =
        Reality::from_toml_str("[[effect]]\nname = \"joint_coulomb_friction\"\njoint = \"left_e1\"\nfriction = 1\n", "j.toml")
            .unwrap();
    let cfg = Config::default_embedded();
    let (scene, mut p) = cfg.model.build().unwrap();
    let e = r.apply_to_params(&scene, 1.0 / 600.0, &mut p).unwrap_err().to_string();
    assert!(e.contains("left_e1") && e.contains("right_e1"), "{e}");
}

#[test]
fn every_effect_writes_into_a_config_that_loads() {
    for e in library().iter().filter(|e| e.searched()) {
        let mut cfg = Config::default_embedded();
        let joint = (e.scope() == simtwin::sysid::Scope::ArmJoint).then_some("right_e1");
        let values: Vec<f64> = e.params().iter().map(|p| 0.5 * (p.lower + p.upper) + 0.1 * (p.upper - p.lower)).collect();
        e.correct(joint, &values, &mut cfg.model).unwrap();
        let text = toml::to_string(&cfg).unwrap();
        let back = Config::parse(&text, "corrected.toml").unwrap();
        assert_eq!(back, cfg, "{}", e.name());
        assert_ne!(back, Config::default_embedded(), "{} changed nothing", e.name());
        back.model.build().unwrap();
    }
}

#[test]
fn fits_at_the_end_of_their_range_are_flagged() {
    use simtwin::sysid::report::at_bounds;
    use simtwin::sysid::EffectInstance;
    let at = |name: &str, values: Vec<f64>| at_bounds(&EffectInstance { name: name.into(), joint: None, values });
    // cabinet_offset searches dx, dy in [-0.08, 0.08] m; zero is "no effect", never flagged.
    assert_eq!(at("cabinet_offset", vec![-0.08, 0.08]), vec![("dx", "lower"), ("dy", "upper")]);
    assert_eq!(at("cabinet_offset", vec![0.02, 0.0]), vec![]);
    assert_eq!(at("payload", vec![3.0]), vec![("mass", "upper")]);
    assert_eq!(at("payload", vec![0.0]), vec![]);
}
