//! The transfer experiment of the paper's Sec. IV-E: the cabinet stands elsewhere than the twin
//! believes, by a hidden offset swept along the approach axis, sideways and in yaw; each offset
//! is tried over several episodes with the Twin module on and off, against the in-process emulated
//! Baxter (the hidden offset, the paper's smaller real handle, Baxter's sensor noise, feedback latency),
//! all cases at once on the CPU's cores. Reports the success rate per offset and the tolerable range:
//! the widest interval of offsets around zero in which every offset succeeds in at least 90% of its
//! episodes.

use super::config::ModuleConfig;
use super::emulator::{BaxterEmulator, EmulatedRobot, RobotModel};
use super::module::{Calibration, CorrectionRecord, Doubt, EstimateReport, TwinModule};
use super::net::TwinNet;
use super::observer::Observer;
use super::policy::Policy;
use super::sim::TwinSim;
use super::{run_loop, LoopConfig};
use crate::physics::ModelConfig;
use crate::sysid::reality::Reality;
use crate::task::TaskConfig;
use crate::view::View;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::AtomicBool;

#[derive(Clone, Debug, Serialize)]
pub struct TransferConfig {
    /// Hidden offsets of the cabinet: world x toward the robot (m), world y (m), and yaw about its
    /// base's vertical axis (rad).
    pub offsets: Vec<[f64; 3]>,
    pub episodes: usize,
    /// The real handle (m): the paper's is smaller than the simulated one.
    pub handle_radius: f64,
    pub handle_half_length: f64,
    /// Feedback latency of the emulated robot (s).
    pub latency: f64,
    /// Baxter's sensor noise times this.
    pub noise_scale: f64,
    /// Success: the real drawer opened at least this far (m).
    pub success_opening: f64,
    pub seed: u64,
    /// The emulated robot: the twin's own servo and sensor model, or one that differs from it.
    pub robot: RobotModel,
    /// [`LoopConfig::wait_for_arm`].
    pub wait_for_arm: Option<f64>,
}

impl TransferConfig {
    /// -15..15 cm in 1 cm steps along the approach axis (the module's default reach, `max_shift`, so
    /// that the sweep does not cap the range it measures), or sideways with `lateral`.
    pub fn sweep(lateral: bool, episodes: usize, seed: u64, success_opening: f64) -> TransferConfig {
        let offsets = (-15..=15).map(|k| k as f64 * 0.01).map(|d| if lateral { [0.0, d, 0.0] } else { [d, 0.0, 0.0] }).collect();
        TransferConfig {
            offsets,
            episodes,
            handle_radius: 0.0095,
            handle_half_length: 0.06,
            latency: 0.02,
            noise_scale: 1.0,
            success_opening,
            seed,
            robot: RobotModel::Baxter,
            wait_for_arm: Some(super::looper::WAIT_FOR_ARM),
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    pub offset: [f64; 3],
    pub twin: bool,
    pub episode: usize,
    /// The emulated (real) drawer's opening at the end and its largest (m).
    pub opening: f64,
    pub success: bool,
    /// A safety stop, if the loop made one.
    pub stop: Option<String>,
    pub corrections: Vec<CorrectionRecord>,
    /// The twin's cabinet x at the end minus its nominal (m): the module's estimate of the offset.
    pub estimated_offset: f64,
    /// With the module: what it calibrated in free space and the readings it doubted.
    pub calibration: Option<Calibration>,
    pub doubts: Vec<Doubt>,
    /// With the module: where it believes the cabinet stands, what the evidence still allows, and
    /// whether the hidden offset is among that.
    pub estimate: Option<EstimateReport>,
    pub truth_allowed: Option<bool>,
}

/// The reality of one case as `--reality` TOML: Baxter's sensor noise, the offset, the smaller handle.
pub fn reality_toml(t: &TransferConfig, offset: [f64; 3], seed: u64) -> String {
    let k = t.noise_scale;
    let yaw =
        if offset[2] == 0.0 { String::new() } else { format!("[[effect]]\nname = \"cabinet_yaw\"\ndyaw = {}\n", offset[2]) };
    format!(
        "seed = {seed}\n[noise]\nposition = {}\nvelocity = {}\neffort = {}\nwrench = {}\n\
         [[effect]]\nname = \"cabinet_offset\"\ndx = {}\ndy = {}\n\
         [[effect]]\nname = \"handle_size\"\nradius = {}\nhalf_length = {}\n",
        0.0005 * k,
        0.005 * k,
        0.05 * k,
        0.3 * k,
        offset[0],
        offset[1],
        t.handle_radius,
        t.handle_half_length
    ) + &yaw
}

/// Makes a fresh policy for one case (cases run on several threads).
pub type PolicyFactory = dyn Fn(&TwinSim) -> anyhow::Result<Box<dyn Policy>> + Sync;
/// Makes a fresh Twin-Net for one case.
pub type NetFactory = dyn Fn() -> anyhow::Result<TwinNet> + Sync;

/// One episode at one offset: `task` run by the twin on `model`, the robot `model` with the offset.
#[allow(clippy::too_many_arguments)]
pub fn run_case(
    model: &ModelConfig,
    task: &TaskConfig,
    t: &TransferConfig,
    module: &ModuleConfig,
    offset: [f64; 3],
    episode: usize,
    policy: &PolicyFactory,
    net: Option<&NetFactory>,
    view: Option<(View, usize)>,
) -> anyhow::Result<CaseResult> {
    let seed = t.seed.wrapping_mul(1000).wrapping_add(episode as u64);
    let reality = Reality::from_toml_str(&reality_toml(t, offset, seed), "transfer reality")?;
    let mut robot = EmulatedRobot::new(BaxterEmulator::new(model, &reality, t.robot.config(seed))?);
    robot.latency = t.latency;
    let mut twin = TwinSim::new(model, task)?;
    let nominal_x = twin.params().cabinet_base[0] as f64;
    let mut policy = policy(&twin)?;
    let mut twin_module = match net {
        Some(make) => Some(TwinModule::new(make()?, module, &twin)),
        None => None,
    };
    let mut view = view;
    let mut viewed;
    let mut observers: Vec<&mut dyn Observer> = Vec::new();
    match view.as_mut() {
        Some((v, e)) => {
            v.at(0, 0.0);
            let module = if net.is_some() { "on" } else { "off" };
            let what = format!(
                "env_{e}: the cabinet {:+.3} m, {:+.3} m, {:+.1} deg from where the twin believes; episode {episode}; Twin module {module}",
                offset[0],
                offset[1],
                offset[2].to_degrees()
            );
            v.event(crate::view::Level::Info, &what)?;
            viewed = super::view::Viewed::new(v, twin_module.as_mut(), *e);
            observers.push(&mut viewed);
        }
        None => {
            if let Some(m) = twin_module.as_mut() {
                observers.push(m);
            }
        }
    }
    let loop_cfg = LoopConfig { wait_for_arm: t.wait_for_arm, ..LoopConfig::default() };
    let report = run_loop(&mut robot, &mut twin, policy.as_mut(), &mut observers, &loop_cfg, &AtomicBool::new(false))?;
    let opening = robot.emulator.opening();
    let estimate = twin_module.as_ref().and_then(|m| m.estimate(&twin));
    Ok(CaseResult {
        truth_allowed: estimate.as_ref().map(|e| e.allows(offset[0])),
        estimate,
        offset,
        twin: net.is_some(),
        episode,
        opening,
        success: report.stop.is_none() && opening >= t.success_opening,
        stop: report.stop.map(|s| s.to_string()),
        estimated_offset: twin.params().cabinet_base[0] as f64 - nominal_x,
        calibration: twin_module.as_ref().and_then(|m| m.calibration.clone()),
        doubts: twin_module.as_ref().map(|m| m.doubts.clone()).unwrap_or_default(),
        corrections: twin_module.map(|m| m.log).unwrap_or_default(),
    })
}

/// Every offset x episode, with the module (if `net` is given) and without, in parallel; the first
/// `view.shown()` cases drawn in the view.
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    model: &ModelConfig,
    task: &TaskConfig,
    t: &TransferConfig,
    module: &ModuleConfig,
    policy: &PolicyFactory,
    net: Option<&NetFactory>,
    view: Option<&View>,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<CaseResult>> {
    let mut cases = Vec::new();
    for &offset in &t.offsets {
        for episode in 0..t.episodes {
            cases.push((offset, episode, false));
            if net.is_some() {
                cases.push((offset, episode, true));
            }
        }
    }
    cases
        .into_par_iter()
        .enumerate()
        .map(|(k, (offset, episode, with))| {
            // The first cases, side by side in the view (each on its own thread).
            let view = view.filter(|v| k < v.shown()).map(|v| (v.share(), k));
            let r = run_case(model, task, t, module, offset, episode, policy, if with { net } else { None }, view);
            progress();
            r
        })
        .collect()
}

/// Success rate per offset (in `offsets` order) for the cases with or without the module.
pub fn success_rates(t: &TransferConfig, results: &[CaseResult], twin: bool) -> Vec<f64> {
    t.offsets
        .iter()
        .map(|o| {
            let cases: Vec<&CaseResult> = results.iter().filter(|r| r.twin == twin && r.offset == *o).collect();
            if cases.is_empty() {
                f64::NAN
            } else {
                cases.iter().filter(|r| r.success).count() as f64 / cases.len() as f64
            }
        })
        .collect()
}

/// The widest interval [lo, hi] of offsets around zero in which every offset's success rate is at
/// least `threshold` (offsets in any order; one of them zero); `None` if zero itself fails.
pub fn tolerable(offsets: &[f64], success: &[f64], threshold: f64) -> Option<[f64; 2]> {
    let mut order: Vec<usize> = (0..offsets.len()).collect();
    order.sort_by(|&a, &b| offsets[a].total_cmp(&offsets[b]));
    let zero = order.iter().position(|&i| offsets[i].abs() < 1e-9)?;
    let ok = |k: usize| success[order[k]] >= threshold;
    if !ok(zero) {
        return None;
    }
    let (mut lo, mut hi) = (zero, zero);
    while lo > 0 && ok(lo - 1) {
        lo -= 1;
    }
    while hi + 1 < order.len() && ok(hi + 1) {
        hi += 1;
    }
    Some([offsets[order[lo]], offsets[order[hi]]])
}

/// Episodes the module lost: the same offset and episode (the same noise) succeeded without the
/// module and failed with it.
pub fn lost_to_the_module(results: &[CaseResult]) -> Vec<([f64; 3], usize)> {
    results
        .iter()
        .filter(|w| w.twin && !w.success)
        .filter(|w| results.iter().any(|o| !o.twin && o.success && o.offset == w.offset && o.episode == w.episode))
        .map(|w| (w.offset, w.episode))
        .collect()
}
