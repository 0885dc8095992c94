//! The twin loop's commands under a corrected model (`physics::inverse`): where the model says the
//! robot's servos carry weight its compensation misses, the loop sends the command that holds the
//! real arm at the twin's pose, and the start check expects the arm there. Against the in-process
//! emulated Baxter built from the nominal model with an effect hidden in it; the twin runs either the
//! nominal model or the nominal model with that effect's correction.

use simtwin::config::Config;
use simtwin::physics::ModelConfig;
use simtwin::sysid::reality::Reality;
use simtwin::twin::emulator::{BaxterEmulator, EmulatedRobot, EmulatorConfig};
use simtwin::twin::observer::SessionLog;
use simtwin::twin::policy::DemoPolicy;
use simtwin::twin::safety::Stop;
use simtwin::twin::sim::TwinSim;
use simtwin::twin::{run_loop, LoopConfig, LoopReport};
use std::sync::atomic::AtomicBool;

const NOISE: &str = "seed = 4\n[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n";

/// The demonstration through the loop: the robot is the nominal model with `hidden` effects, the twin
/// runs `twin_model`. The emulated drawer's largest opening comes back beside the report.
fn deploy(hidden: &str, twin_model: &ModelConfig) -> (LoopReport, SessionLog, f64) {
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str(&format!("{NOISE}{hidden}"), "hidden").unwrap();
    let emulator = BaxterEmulator::new(&cfg.model, &reality, EmulatorConfig::default()).unwrap();
    let mut robot = EmulatedRobot::new(emulator);
    let mut twin = TwinSim::new(twin_model, &cfg.task).unwrap();
    let mut log = SessionLog::default();
    let report =
        run_loop(&mut robot, &mut twin, &mut DemoPolicy, &mut [&mut log], &LoopConfig::default(), &AtomicBool::new(false))
            .unwrap();
    (report, log, robot.emulator.max_opening)
}

#[test]
fn with_the_nominal_model_every_command_is_the_twins_pose() {
    let cfg = Config::default_embedded();
    let (report, log, opening) = deploy("", &cfg.model);
    assert_eq!(report.stop, None, "{report:#?}");
    assert!(opening >= 0.3, "the clean robot opened {opening:.3} m");
    // Exactly zero: the nominal model's holding offsets are zero to the bit, and the pose is sent as it is.
    assert_eq!(report.holding_offset_max_rad, 0.0);
    assert!(log.ticks.len() > 500, "{} ticks", log.ticks.len());
}

#[test]
fn a_payload_the_nominal_model_cannot_start_with_is_carried_by_the_corrected_one() {
    let cfg = Config::default_embedded();
    let payload = "\n[[effect]]\nname = \"payload\"\nmass = 2.5\n";
    let (nominal, _, _) = deploy(payload, &cfg.model);
    assert!(
        matches!(&nominal.stop, Some(Stop::Start { detail }) if detail.contains("start pose")),
        "the nominal twin should refuse to start with a 2.5 kg payload it does not know of: {:?}",
        nominal.stop
    );
    let mut corrected = cfg.model.clone();
    corrected.corrections.payload_mass = 2.5;
    let (report, _, opening) = deploy(payload, &corrected);
    assert_eq!(report.stop, None, "{report:#?}");
    assert!(opening >= 0.3, "with the payload in the twin's model the drawer opened only {opening:.3} m");
    assert!(report.holding_offset_max_rad > 0.01, "held by {} rad", report.holding_offset_max_rad);
}

/// A compensation 30% short sags the arm under the nominal model's commands (the hand 10 mm from the
/// twin's at the median); under the corrected model's the hand tracks as on the clean robot.
#[test]
fn under_the_corrected_compensation_the_hand_tracks_as_on_the_clean_robot() {
    let cfg = Config::default_embedded();
    let short = "\n[[effect]]\nname = \"gravity_compensation_error\"\nerror = -0.3\n";
    let (clean, _, _) = deploy("", &cfg.model);
    let (nominal, _, _) = deploy(short, &cfg.model);
    let mut corrected = cfg.model.clone();
    corrected.physics.gravity_comp = 0.7;
    let (held, _, opening) = deploy(short, &corrected);
    let median = |r: &LoopReport| r.hand_tracking_mm.p50;
    eprintln!(
        "hand from the twin's, median: clean {:.1} mm, nominal {:.1}, corrected {:.1}",
        median(&clean),
        median(&nominal),
        median(&held)
    );
    assert_eq!(held.stop, None, "{held:#?}");
    assert!(opening >= 0.3, "opened {opening:.3} m");
    assert!(median(&nominal) > 1.5 * median(&clean), "the short compensation should show in the tracking");
    assert!(
        (median(&held) - median(&clean)).abs() < 0.2 * median(&clean),
        "corrected {:.1} mm against the clean robot's {:.1} mm",
        median(&held),
        median(&clean)
    );
}

/// An identification on a robot whose model is wrong: the arm cannot reach the sweep's first command
/// within the approach tolerance (a 2.5 kg payload sags it 0.06 rad), so `excite` starts the sweep once
/// the arm has settled near it, and the report says how far off it stood.
#[test]
fn an_identification_starts_once_the_arm_has_settled_off_its_first_command() {
    use simtwin::twin::{play_script, Script};
    let cfg = Config::default_embedded();
    let reality = Reality::from_toml_str(&format!("{NOISE}\n[[effect]]\nname = \"payload\"\nmass = 2.5\n"), "hidden").unwrap();
    let play = |loop_cfg: &LoopConfig| {
        let emulator = BaxterEmulator::new(&cfg.model, &reality, EmulatorConfig::default()).unwrap();
        let mut robot = EmulatedRobot::new(emulator);
        let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
        let script = Script { commands: vec![twin.start_pose(); 200], rate: 100.0 };
        play_script(&mut robot, &mut twin, &script, &mut [], loop_cfg, &AtomicBool::new(false)).unwrap()
    };
    let strict = play(&LoopConfig::default());
    assert!(matches!(strict.stop, Some(Stop::Start { .. })), "{:?}", strict.stop);
    let settle = simtwin::cli::excite::SETTLE_TOLERANCE;
    let report = play(&LoopConfig { settle_tolerance: Some(settle), ..LoopConfig::default() });
    assert_eq!(report.stop, None, "{report:#?}");
    assert!(
        report.start_error_rad > 0.03 && report.start_error_rad < settle,
        "started {} rad from the first command",
        report.start_error_rad
    );
    assert!((report.policy_seconds - 2.0).abs() < 0.05, "played {:.2} s of 2 s", report.policy_seconds);
}
