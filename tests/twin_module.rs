//! The Twin-Net and the Twin module: the net learns the simulator's abstract states from what a robot
//! measures; the module corrects the twin when the robot and the twin disagree, and only then; and the
//! loop with the module opens the drawer where the loop without it fails.

use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::task::abstract_state::AbstractState;
use simtwin::twin::emulator::RobotModel;
use simtwin::twin::module::{CabinetPosition, Correction, Mismatch};
use simtwin::twin::net::TwinNet;
use simtwin::twin::policy::{DemoPolicy, Policy};
use simtwin::twin::sim::TwinSim;
use simtwin::twin::transfer::{run_case, CaseResult, TransferConfig};
use std::path::PathBuf;
use std::sync::OnceLock;

/// One Twin-Net for the whole file, trained on half the default dataset (512 episodes) with a fixed seed.
fn trained_net() -> &'static PathBuf {
    static NET: OnceLock<PathBuf> = OnceLock::new();
    NET.get_or_init(|| {
        let mut cfg = Config::default_embedded();
        cfg.twin.dataset.envs = 128;
        cfg.twin.dataset.episodes = 4;
        cfg.twin.net.epochs = 20;
        let dir = std::env::temp_dir().join(format!("simtwin-twin-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let o = simtwin::twin::training::train_twin(
            &cfg.model,
            &cfg.task,
            &cfg.twin,
            BackendKind::Cpu,
            AdapterKind::Hardware,
            3,
            None,
            &dir,
        )
        .unwrap();
        eprintln!("held-out per-class accuracy {:?} over {} samples", o.per_class_accuracy, o.heldout.samples);
        dir.join(simtwin::twin::training::NET_FILE)
    })
}

fn load(path: &std::path::Path) -> TwinNet {
    simtwin::twin::net::load(path, &simtwin::rl::device::cpu_device()).unwrap().0
}

#[test]
fn the_twin_net_learns_the_abstract_states_on_held_out_episodes() {
    let path = trained_net();
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path.parent().unwrap().join("twin_eval.json")).unwrap()).unwrap();
    let acc: Vec<f64> = eval["per_class_accuracy"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let counts: Vec<u64> = eval["train_class_counts"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    // Every class is in the data, and each is recognised: on this half-size set (seed 3) the net
    // measures 0.974 / 0.956 / 0.982, the full default set 0.950 / 0.961 / 0.982 (the dataset's
    // randomisation over robots costs a few points: without it 0.996 / 0.985 / 0.989). The margin of
    // three points leaves room for another platform's float rounding, not for a net that lost a class.
    assert_eq!(counts.len(), acc.len(), "one training count per class");
    for (c, a) in acc.iter().enumerate() {
        assert!(counts[c] > 0, "class {} has no training sample (counts {counts:?})", AbstractState::from_index(c).name());
        assert!(*a > 0.92, "class {} accuracy {a:.3} (all: {acc:?})", AbstractState::from_index(c).name());
    }
    // The file reloads to the same answers.
    let net = load(path);
    let again = load(path);
    let history = vec![[0.5, -1.0, 2.0, 0.01, 0.0, -0.02, 0.9, 1.0]; 8];
    assert_eq!(net.classify(&history).unwrap().1, again.classify(&history).unwrap().1);
}

fn case(offset: f64, twin: bool, episode: usize, noise_scale: f64) -> CaseResult {
    case_on(RobotModel::Baxter, offset, twin, episode, noise_scale)
}

fn case_on(robot: RobotModel, offset: f64, twin: bool, episode: usize, noise_scale: f64) -> CaseResult {
    let cfg = Config::default_embedded();
    let mut t = TransferConfig::sweep(false, 1, 11, cfg.task.success_opening);
    t.noise_scale = noise_scale;
    t.robot = robot;
    let policy = |_: &TwinSim| -> anyhow::Result<Box<dyn Policy>> { Ok(Box::new(DemoPolicy)) };
    let path = trained_net().clone();
    let net = move || -> anyhow::Result<TwinNet> { Ok(load(&path)) };
    run_case(
        &cfg.model,
        &cfg.task,
        &t,
        &cfg.twin.module,
        [offset, 0.0, 0.0],
        episode,
        &policy,
        if twin { Some(&net) } else { None },
        None,
    )
    .unwrap()
}

#[test]
fn the_twin_opens_the_drawer_at_offsets_where_the_loop_without_it_fails() {
    for offset in [0.04, -0.06] {
        let without = case(offset, false, 0, 1.0);
        let with = case(offset, true, 0, 1.0);
        eprintln!(
            "offset {offset:+.2} m: without {:.3} m ({:?}), with {:.3} m after {} corrections, estimate {:+.3} m",
            without.opening,
            without.stop,
            with.opening,
            with.corrections.len(),
            with.estimated_offset
        );
        assert!(!without.success, "without the module the drawer opened {:.3} m at {offset:+.2} m", without.opening);
        assert!(
            with.success,
            "with the module: {:.3} m, stop {:?}, corrections {:#?}",
            with.opening, with.stop, with.corrections
        );
        // The module's estimate of where the cabinet stands is the hidden offset, to a centimetre, and
        // the offsets its evidence allows hold the truth.
        assert!((with.estimated_offset - offset).abs() < 0.01, "estimate {:+.3} m for {offset:+.2} m", with.estimated_offset);
        let e = with.estimate.as_ref().expect("the module reports its estimate");
        assert_eq!(with.truth_allowed, Some(true), "{e:#?}");
        assert!(e.gave_up.is_none() && !e.evidence.is_empty(), "{e:#?}");
    }
}

#[test]
fn agreement_and_sensor_noise_alone_make_no_correction() {
    for (episode, noise) in [(0, 1.0), (1, 1.0), (2, 2.0), (3, 2.0)] {
        let r = case(0.0, true, episode, noise);
        assert!(r.success, "nominal cabinet, noise x{noise}: opened {:.3} m, stop {:?}", r.opening, r.stop);
        assert!(r.corrections.is_empty(), "noise x{noise} made corrections: {:#?}", r.corrections);
        assert_eq!(r.truth_allowed, Some(true), "{:#?}", r.estimate);
    }
}

/// No handle within the module's reach (the cabinet 30 cm farther than believed): every grasp closes
/// on air, each search step is tried once, and when the corrections' budget is spent the module hands
/// the policy the nominal model for good, instead of cycling between places.
#[test]
fn a_search_that_finds_nothing_hands_back_the_nominal_model() {
    let cfg = Config::default_embedded();
    let t = TransferConfig::sweep(false, 1, 11, cfg.task.success_opening);
    let reality = simtwin::sysid::reality::Reality::from_toml_str(
        &simtwin::twin::transfer::reality_toml(&t, [-0.30, 0.0, 0.0], 11),
        "reality",
    )
    .unwrap();
    let emulator = simtwin::twin::emulator::BaxterEmulator::new(&cfg.model, &reality, Default::default()).unwrap();
    let mut robot = simtwin::twin::emulator::EmulatedRobot::new(emulator);
    robot.latency = t.latency;
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let x0 = twin.params().cabinet_base[0];
    let mut module = simtwin::twin::module::TwinModule::new(load(trained_net()), &cfg.twin.module, &twin);
    demo_with_module(&mut robot, &mut twin, &mut module);
    eprintln!("corrections {:#?}\nestimate {:#?}", module.log, module.estimate(&twin));
    assert!(module.gave_up.is_some(), "the module never gave up: {:#?}", module.log);
    assert!(module.log.len() <= cfg.twin.module.max_corrections, "{:#?}", module.log);
    assert!(module.log.iter().all(|c| c.change.after < x0 as f64), "a search nearer than believed: {:#?}", module.log);
    let places: Vec<f64> = module.log.iter().map(|c| c.change.after).collect();
    for (i, a) in places.iter().enumerate() {
        assert!(places[..i].iter().all(|b| (a - b).abs() > 1e-4), "a place tried twice: {places:?}");
    }
    assert!(module.log.iter().all(|c| c.undone_at.is_some()), "a correction kept after giving up: {:#?}", module.log);
    assert_eq!(twin.params().cabinet_base[0], x0, "the nominal model was not handed back");
}

#[test]
fn a_touch_the_twin_does_not_feel_moves_the_cabinet_to_where_it_was_felt() {
    let cfg = Config::default_embedded();
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let mut demo = DemoPolicy;
    // Into the move toward the grasp: the fingers are near the bar but do not touch it yet.
    twin.advance_to(1.7, &mut demo).unwrap();
    assert_eq!(twin.simulated().abstract_state, AbstractState::NotGrasping);
    // Replanning from the real arm's pose, so that the twin's arm stays where the touch was felt.
    let mut module = cfg.twin.module.clone();
    module.replan_from = simtwin::twin::config::ReplanFrom::RealPose;
    let mut c = CabinetPosition::new(&module, &twin);
    let arm = twin.simulated().q;
    let mismatch = |measured, simulated| Mismatch {
        t: 1.7,
        sim_step: 102,
        measured,
        simulated,
        probabilities: [0.0, 1.0, 0.0],
        measured_q: arm.clone(),
        // No direction: whichever contact comes first.
        force_change: [0.0; 3],
    };
    // Agreeing states, or a disagreement about the drawer's motion, are not the cabinet's position.
    let x0 = twin.params().cabinet_base[0];
    for (m, s) in [(AbstractState::Grasping, AbstractState::PullingBack), (AbstractState::PullingBack, AbstractState::Grasping)] {
        assert!(c.correct(&mismatch(m, s), &mut twin).unwrap().is_none());
    }
    assert_eq!(twin.params().cabinet_base[0], x0);
    // A touch: the cabinet moves toward the robot by the gap the solver's own narrow phase measures
    // between the gripper and the cabinet along world x, to the search step.
    let change = c.correct(&mismatch(AbstractState::Grasping, AbstractState::NotGrasping), &mut twin).unwrap().unwrap();
    let shift = change.after - change.before;
    assert!(shift > 0.0 && shift < 0.15, "{change:?}");
    assert_eq!(twin.params().cabinet_base[0] as f64, change.after);
    // The replan restarts the episode: the twin's gripper now sits on the corrected cabinet.
    assert!(!twin.finished());
    let q = twin.state().q;
    let p = twin.params();
    let scene = &twin.env.scene;
    let roots = [simtwin::physics::step::base_transform(&p.robot_base), simtwin::physics::step::base_transform(&p.cabinet_base)];
    let mut kin = simtwin::physics::kinematics::Kinematics::default();
    simtwin::physics::kinematics::forward_kinematics(&scene.tree, &roots, &q, &mut kin);
    let gap = (0..scene.slots.len())
        .map(|k| simtwin::physics::contacts::slot_geometry(scene, &p, &kin, k).distance)
        .fold(f32::INFINITY, f32::min);
    assert!(gap <= 0.0 && gap > -(cfg.twin.module.search_step as f32) - 1e-4, "closest gap after the correction {gap} m");
}

/// The touch is placed only where a contact can push the way the robot felt: the bar (a capsule
/// along world y) and the drawer's front cannot push the fingers sideways along the bar, so a felt push
/// along world y finds no place, while a push toward the robot places the cabinet as before. A push
/// back with a sideways part larger than any friction cone admits (an impact, as the estimate from
/// joint torques reads it) is placed by the first contact that pushes back by a touch's force.
#[test]
fn a_touch_is_placed_only_by_a_contact_that_pushes_the_way_it_was_felt() {
    let cfg = Config::default_embedded();
    let start = || {
        let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
        twin.advance_to(1.7, &mut DemoPolicy).unwrap();
        let c = CabinetPosition::new(&cfg.twin.module, &twin);
        (twin, c)
    };
    let (mut twin, mut c) = start();
    // World x points toward the robot; the wrench is reported in the robot's base frame.
    let base = simtwin::physics::step::base_transform(&twin.params().robot_base);
    let world = |x: f32, y: f32| {
        let v = base.rot.tmul_vec(simtwin::physics::math::Vec3::new(x, y, 0.0));
        [0, 1, 2].map(|i| 30.0 * v.get(i) as f64)
    };
    let arm = twin.simulated().q.clone();
    let mismatch = |force_change| Mismatch {
        t: 1.7,
        sim_step: 102,
        measured: AbstractState::Grasping,
        simulated: AbstractState::NotGrasping,
        probabilities: [0.0, 1.0, 0.0],
        measured_q: arm.clone(),
        force_change,
    };
    let x0 = twin.params().cabinet_base[0];
    let sideways = mismatch(world(0.0, 1.0));
    assert!(c.correct(&sideways, &mut twin).unwrap().is_none(), "a push along the bar was placed as a touch");
    assert_eq!(twin.params().cabinet_base[0], x0);
    let pushed_back = mismatch(world(1.0, 0.0));
    let change = c.correct(&pushed_back, &mut twin).unwrap().expect("a push toward the robot is placed");
    assert!(change.after > change.before && change.after - change.before < 0.15, "{change:?}");
    assert!(!change.how.contains("friction cone"), "{change:?}");
    // 30 N back and 90 N along the bar: outside every cone, still a touch's push along the normals.
    let (mut twin, mut c) = start();
    let jolt = mismatch([0, 1, 2].map(|i| world(1.0, 0.0)[i] + 3.0 * world(0.0, 1.0)[i]));
    let placed = c.correct(&jolt, &mut twin).unwrap().expect("an impact that pushes back is placed");
    assert!(placed.how.contains("fits no contact's friction cone"), "{placed:?}");
    assert!(placed.after > placed.before && placed.after <= change.after + 1e-6, "{placed:?} against {change:?}");
}

/// Against a Baxter whose servos lag, whose commands are delayed and whose force and gripper read
/// otherwise than the twin's (`EmulatorConfig::other_robot`): at the nominal placement the module keeps
/// no correction and loses no success; where the cabinet stands elsewhere it still finds it.
#[test]
fn on_another_robot_the_module_corrects_only_on_evidence() {
    for episode in 0..3 {
        let without = case_on(RobotModel::Other, 0.0, false, episode, 1.0);
        let with = case_on(RobotModel::Other, 0.0, true, episode, 1.0);
        let kept: Vec<_> = with.corrections.iter().filter(|c| c.undone_at.is_none()).collect();
        eprintln!(
            "other robot, nominal, episode {episode}: without {:.3} m, with {:.3} m, {} corrections ({} kept), {} doubted runs, calibration {:?}",
            without.opening,
            with.opening,
            with.corrections.len(),
            kept.len(),
            with.doubts.len(),
            with.calibration
        );
        assert!(without.success, "{without:#?}");
        assert!(with.success && kept.is_empty(), "the module lost a success: {with:#?}");
        let cal = with.calibration.as_ref().expect("the approach calibrates the module");
        // The other robot's force bias is (2.5, -1.5, 4.0) N: the approach measures it.
        assert!((cal.force_bias[2] - 4.0).abs() < 1.5, "{cal:?}");
    }
    for offset in [0.05, -0.05] {
        let with = case_on(RobotModel::Other, offset, true, 0, 1.0);
        eprintln!(
            "other robot, offset {offset:+.2} m: with {:.3} m after {} corrections, estimate {:+.3} m",
            with.opening,
            with.corrections.len(),
            with.estimated_offset
        );
        assert!(with.success, "{with:#?}");
    }
}

fn demo_with_module(
    robot: &mut simtwin::twin::emulator::EmulatedRobot,
    twin: &mut TwinSim,
    module: &mut simtwin::twin::module::TwinModule,
) -> simtwin::twin::LoopReport {
    let loop_cfg = simtwin::twin::LoopConfig::default();
    simtwin::twin::run_loop(robot, twin, &mut DemoPolicy, &mut [module], &loop_cfg, &std::sync::atomic::AtomicBool::new(false))
        .unwrap()
}

/// A knock on the force sensor in free space, at the nominal placement, with the Twin-Net's reading
/// backed by the force: the module moves the cabinet toward the robot, the corrected twin then reaches
/// for a handle the real arm does not find, and the correction is undone; the drawer still opens.
#[test]
fn a_correction_the_next_contact_does_not_confirm_is_undone() {
    use simtwin::twin::emulator::{BaxterEmulator, EmulatedRobot, EmulatorConfig, Faults};
    let cfg = Config::default_embedded();
    let reality = simtwin::sysid::reality::Reality::from_toml_str(
        "seed = 4\n[noise]\nposition = 0.0005\nvelocity = 0.005\neffort = 0.05\nwrench = 0.3\n",
        "noise",
    )
    .unwrap();
    // Half a second into the policy's reach for the handle (the approach and the rest take about
    // 1.5 s), well before the fingers meet the bar.
    // Along base -x, toward the robot, the way the drawer's front would push: a knock that a contact
    // of the moved cabinet could explain (one that none could is not placed at all).
    let faults = Faults { force_pulse: Some((2.3, 2.6, -40.0)), ..Faults::default() };
    let mut robot =
        EmulatedRobot::with_faults(BaxterEmulator::new(&cfg.model, &reality, EmulatorConfig::default()).unwrap(), faults);
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let mut module = simtwin::twin::module::TwinModule::new(load(trained_net()), &cfg.twin.module, &twin);
    let x0 = twin.params().cabinet_base[0];
    let report = demo_with_module(&mut robot, &mut twin, &mut module);
    eprintln!("corrections {:#?}\ndoubts {:#?}", module.log, module.doubts);
    assert!(!module.log.is_empty(), "the knock made no correction: the test provokes nothing");
    let first = &module.log[0];
    assert!(first.change.after > first.change.before, "{first:#?}");
    assert!(first.undone_at.is_some() && first.confirmed_at.is_none(), "{first:#?}");
    assert!(module.log.iter().all(|c| c.undone_at.is_some()), "a correction was kept: {:#?}", module.log);
    assert_eq!(twin.params().cabinet_base[0], x0);
    assert!(report.stop.is_none() && robot.emulator.opening() >= 0.3, "{report:#?}, opening {:.3}", robot.emulator.opening());
}

/// A gripper state that reports only the opening, never `gripping` or `missed`: a grasp of air is then
/// left to the net (with the gripper settled), and the cabinet 6 cm farther is still found.
#[test]
fn without_the_grippers_flags_a_miss_is_left_to_the_net() {
    use simtwin::twin::emulator::{BaxterEmulator, EmulatedRobot, EmulatorConfig, SensorModel};
    let cfg = Config::default_embedded();
    let t = TransferConfig::sweep(false, 1, 11, cfg.task.success_opening);
    let reality = simtwin::sysid::reality::Reality::from_toml_str(
        &simtwin::twin::transfer::reality_toml(&t, [-0.06, 0.0, 0.0], 11),
        "reality",
    )
    .unwrap();
    let ecfg =
        EmulatorConfig { sensor: SensorModel { gripper_flags: false, ..SensorModel::default() }, ..EmulatorConfig::default() };
    let mut robot = EmulatedRobot::new(BaxterEmulator::new(&cfg.model, &reality, ecfg).unwrap());
    robot.latency = t.latency;
    let mut twin = TwinSim::new(&cfg.model, &cfg.task).unwrap();
    let mut module = simtwin::twin::module::TwinModule::new(load(trained_net()), &cfg.twin.module, &twin);
    let report = demo_with_module(&mut robot, &mut twin, &mut module);
    let opening = robot.emulator.opening();
    eprintln!("opening {opening:.3} m after {:#?}", module.log);
    assert!(module.log.iter().any(|c| c.change.after < c.change.before), "no search away from the robot: {:#?}", module.log);
    assert!(report.stop.is_none() && opening >= 0.3, "{report:#?}, opening {opening:.3}");
}

fn simtwin(args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_simtwin")).args(args).output().unwrap();
    assert!(out.status.success(), "simtwin {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().next().unwrap()).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn transfer_and_twin_eval_print_their_json() {
    let net = trained_net().to_str().unwrap().to_string();
    let dir = std::env::temp_dir().join(format!("simtwin-transfer-cli-{}", std::process::id()));
    let out = dir.to_str().unwrap();
    let t = simtwin(&["transfer", "--twin", &net, "--episodes", "1", "--offsets-cm=-1,0,5", "--out", out, "--json"]);
    assert_eq!(t["offsets_m"], serde_json::json!([-0.01, 0.0, 0.05]));
    let (with, without) = (t["success_with_twin"].as_array().unwrap(), t["success_without_twin"].as_array().unwrap());
    assert_eq!((with.len(), without.len()), (3, 3));
    // 5 cm nearer than believed: the fingers run into the cabinet without the module, not with it.
    assert_eq!((with[2].as_f64(), without[2].as_f64()), (Some(1.0), Some(0.0)), "{t:#}");
    assert_eq!(t["tolerable_with_twin_m"], serde_json::json!([-0.01, 0.05]), "{t:#}");
    assert_eq!(t["tolerable_without_twin_m"], serde_json::json!([-0.01, 0.0]), "{t:#}");
    for f in ["transfer.csv", "transfer.png", "transfer.json", "corrections.json"] {
        assert!(dir.join(f).is_file(), "transfer wrote no {f}");
    }
    // A grid: offsets across and in yaw, each with every offset along the axis; the region is what
    // every slice tolerates, and a yawed case is a yawed cabinet.
    let g = simtwin(&[
        "transfer",
        "--twin",
        &net,
        "--episodes",
        "1",
        "--offsets-cm=0,5",
        "--across-cm=0,3",
        "--yaw-deg=0,4",
        "--out",
        out,
        "--json",
    ]);
    let slices = g["slices"].as_array().unwrap();
    assert_eq!(slices.len(), 4, "{g:#}");
    let range = |v: &serde_json::Value| v.as_array().map(|r| [r[0].as_f64().unwrap(), r[1].as_f64().unwrap()]);
    let ranges: Vec<_> = slices.iter().map(|s| range(&s["tolerable_with_twin_m"])).collect();
    let common = ranges.iter().try_fold([f64::NEG_INFINITY, f64::INFINITY], |[l, h], r| r.map(|[a, b]| [l.max(a), h.min(b)]));
    assert_eq!(range(&g["region_with_twin_m"]), common, "{g:#}");
    assert_eq!((slices[3]["across_m"].as_f64(), slices[3]["yaw_deg"].as_f64()), (Some(0.03), Some(4.0)));
    let csv = std::fs::read_to_string(dir.join("transfer.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 8 * 2, "a row per case");
    assert!(csv.lines().any(|l| l.starts_with(&format!("0.05,0.03,{},true", 4f64.to_radians()))), "{csv}");
    assert!(dir.join("transfer_region_with_twin.png").is_file());
    let t = TransferConfig::sweep(false, 1, 1, 0.3);
    let yawed =
        simtwin::sysid::reality::Reality::from_toml_str(&simtwin::twin::transfer::reality_toml(&t, [0.0, 0.0, 0.07], 1), "r")
            .unwrap();
    assert!(yawed.effects.iter().any(|e| e.name == "cabinet_yaw" && e.values == [0.07]), "{yawed:?}");
    let e = simtwin(&["twin", "eval", "--twin", &net, "--envs", "16", "--seed", "77", "--out", out, "--json"]);
    let acc = e["per_class_accuracy"].as_array().unwrap();
    assert_eq!(acc.len(), 3);
    assert!(acc.iter().all(|a| a.as_f64().unwrap() > 0.8), "{e:#}");
    assert!(dir.join("twin_confusion.png").is_file() && dir.join("twin_confusion.csv").is_file());
}
