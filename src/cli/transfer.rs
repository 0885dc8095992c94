//! `simtwin transfer`: the hidden cabinet offset swept with the Twin module on and off against the
//! in-process emulated Baxter, along the approach axis, sideways and in yaw (a grid of the three); a
//! CSV of every case, a PNG of success rate versus offset, and the tolerable range of each slice of the
//! grid, with the region every slice tolerates and the offsets where the module does worse.

use crate::cli::config::Config;
use crate::io::plot::{palette, Heatmap, LinePlot, Series};
use crate::twin::net::TwinNet;
use crate::twin::policy::{DemoPolicy, Policy, SacPolicy};
use crate::twin::sim::TwinSim;
use crate::twin::training::find_net;
use crate::twin::transfer::{lost_to_the_module, success_rates, sweep, tolerable, TransferConfig};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The Twin-Net: a `twin_net.bin`, or a folder holding one (a `twin train` folder or a main-job run).
    #[arg(long)]
    pub twin: PathBuf,
    /// A training run whose SAC policy runs in the twin (default: the scripted demonstration).
    #[arg(long)]
    pub run: Option<PathBuf>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Episodes per offset (each with its own sensor noise).
    #[arg(long, default_value_t = 4)]
    pub episodes: usize,
    /// Offsets along the sweep's axis (cm), comma-separated (default -15..15 in 1 cm steps).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub offsets_cm: Option<Vec<f64>>,
    /// Sweep the offset sideways (world y) instead of along the approach axis.
    #[arg(long)]
    pub lateral: bool,
    /// Offsets in the other horizontal direction (world y, or x with `--lateral`; cm),
    /// comma-separated: every one with every offset along the axis (default 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub across_cm: Option<Vec<f64>>,
    /// The cabinet turned about its base's vertical axis (degrees), comma-separated: every one with
    /// every offset above (default 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub yaw_deg: Option<Vec<f64>>,
    /// The emulated robot: `baxter` (servos and sensors as the twin models them) or `other` (a Baxter
    /// whose servos lag and whose force and gripper read otherwise).
    #[arg(long, value_enum, default_value = "baxter")]
    pub robot_model: crate::twin::emulator::RobotModel,
    /// Feedback latency of the emulated robot (s).
    #[arg(long, default_value_t = 0.02)]
    pub latency: f64,
    #[command(flatten)]
    pub wait: crate::cli::common::WaitArgs,
    /// Baxter's sensor noise on the emulated robot, times this.
    #[arg(long, default_value_t = 1.0)]
    pub noise_scale: f64,
    /// The real handle's radius and half length (mm); the defaults are smaller than the model's.
    #[arg(long)]
    pub handle_radius_mm: Option<f64>,
    #[arg(long)]
    pub handle_half_length_mm: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub view: crate::view::ViewArgs,
}

/// One line of the grid: the offsets along the sweep's axis at one offset in the other horizontal
/// direction and one yaw.
#[derive(serde::Serialize)]
struct Slice {
    across_m: f64,
    yaw_deg: f64,
    offsets_m: Vec<f64>,
    success_with_twin: Vec<f64>,
    success_without_twin: Vec<f64>,
    tolerable_with_twin_m: Option<[f64; 2]>,
    tolerable_without_twin_m: Option<[f64; 2]>,
}

#[derive(serde::Serialize)]
struct Summary {
    policy: String,
    axis: &'static str,
    /// The slice through no offset across and no yaw (or the grid's first): its offsets, success
    /// rates and tolerable ranges.
    offsets_m: Vec<f64>,
    episodes: usize,
    success_with_twin: Vec<f64>,
    success_without_twin: Vec<f64>,
    robot_model: crate::twin::emulator::RobotModel,
    wait_for_arm: Option<f64>,
    tolerable_with_twin_m: Option<[f64; 2]>,
    tolerable_without_twin_m: Option<[f64; 2]>,
    /// A tolerable range that ends at the sweep's last offset is only a lower bound.
    tolerable_with_twin_capped_by_sweep: bool,
    mean_corrections_with_twin: f64,
    /// (offset, episode) cases that succeeded without the module and failed with it.
    lost_to_the_module: Vec<([f64; 3], usize)>,
    /// Corrections the module made, and undid, at offset zero; readings it doubted there.
    corrections_at_nominal: usize,
    undone_at_nominal: usize,
    doubted_runs_at_nominal: usize,
    /// Episodes with the module whose hidden offset (along the approach axis) lies outside what the
    /// module's evidence allowed, and episodes in which it handed back the nominal model.
    truth_outside_estimate: usize,
    gave_up: usize,
    /// Every slice of the grid, and the range along the axis that every slice tolerates (at >= 90%
    /// success): with the sweep's offsets across and yaws, the region tolerated as a box.
    slices: Vec<Slice>,
    region_with_twin_m: Option<[f64; 2]>,
    region_without_twin_m: Option<[f64; 2]>,
    /// Offsets (x m, y m, yaw rad) where the success rate with the module is below the rate without.
    worse_with_module: Vec<[f64; 3]>,
    wall_time_s: f64,
}

/// The range of offsets that lies within each of `ranges`, none if one of them is none.
fn common(mut ranges: impl Iterator<Item = Option<[f64; 2]>>) -> Option<[f64; 2]> {
    ranges.try_fold([f64::NEG_INFINITY, f64::INFINITY], |[l, h], r| r.map(|[a, b]| [l.max(a), h.min(b)]))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let cfg = match (&a.run, &a.config) {
        (Some(r), None) => Config::of_run(r)?,
        (_, c) => Config::load(c.as_deref())?,
    };
    let mut t = TransferConfig::sweep(a.lateral, a.episodes, a.seed, cfg.task.success_opening);
    t.latency = a.latency;
    t.robot = a.robot_model;
    t.wait_for_arm = a.wait.wait_for_arm()?;
    t.noise_scale = a.noise_scale;
    if let Some(r) = a.handle_radius_mm {
        t.handle_radius = r / 1000.0;
    }
    if let Some(h) = a.handle_half_length_mm {
        t.handle_half_length = h / 1000.0;
    }
    // The axis swept (x, or y with `--lateral`), the other horizontal direction, and yaw.
    let axis_i = usize::from(a.lateral);
    let along: Vec<f64> = match &a.offsets_cm {
        Some(cm) => cm.iter().map(|c| c / 100.0).collect(),
        None => t.offsets.iter().map(|o| o[axis_i]).collect(),
    };
    let across: Vec<f64> = a.across_cm.as_ref().map_or(vec![0.0], |cm| cm.iter().map(|c| c / 100.0).collect());
    let yaw_degs: Vec<f64> = a.yaw_deg.clone().unwrap_or_else(|| vec![0.0]);
    let yaws: Vec<f64> = yaw_degs.iter().map(|d| d.to_radians()).collect();
    t.offsets.clear();
    for &yaw in &yaws {
        for &c in &across {
            for &d in &along {
                t.offsets.push(if a.lateral { [c, d, yaw] } else { [d, c, yaw] });
            }
        }
    }
    let file = find_net(&a.twin)?;
    crate::twin::net::load(&file, &crate::rl::device::cpu_device())?;
    let net_file = file.clone();
    let make_net =
        move || -> anyhow::Result<TwinNet> { Ok(crate::twin::net::load(&net_file, &crate::rl::device::cpu_device())?.0) };
    let run = a.run.clone();
    let make_policy = move |twin: &TwinSim| -> anyhow::Result<Box<dyn Policy>> {
        Ok(match &run {
            Some(r) => {
                let trained = Config::of_run(r)?;
                Box::new(SacPolicy::load(r, &trained.task, &trained.sac, &twin.env)?)
            }
            None => Box::new(DemoPolicy),
        })
    };
    let out = crate::io::run_folder("transfer", a.out.clone())?;
    let cases = t.offsets.len() * t.episodes * 2;
    let bar = ProgressBar::new(cases as u64);
    bar.set_style(ProgressStyle::with_template("transfer {bar:40} {pos}/{len} episodes").unwrap());
    let view = crate::view::View::open(&a.view, std::sync::Arc::new(cfg.model.build()?.0), cases)?;
    let results =
        sweep(&cfg.model, &cfg.task, &t, &cfg.twin.module, &make_policy, Some(&make_net), view.as_ref(), &|| bar.inc(1))?;
    bar.finish_and_clear();
    if let Some(view) = &view {
        view.close(&a.view, &format!("the first {} cases side by side", view.shown()))?;
    }

    let axis = if a.lateral { "y (sideways)" } else { "x (approach, + toward the robot)" };
    let with_all = success_rates(&t, &results, true);
    let without_all = success_rates(&t, &results, false);
    let across_i = 1 - axis_i;
    let mut slices = Vec::new();
    for (&yaw, &yaw_deg) in yaws.iter().zip(&yaw_degs) {
        for &c in &across {
            let idx: Vec<usize> =
                (0..t.offsets.len()).filter(|&i| t.offsets[i][across_i] == c && t.offsets[i][2] == yaw).collect();
            let offsets: Vec<f64> = idx.iter().map(|&i| t.offsets[i][axis_i]).collect();
            let with: Vec<f64> = idx.iter().map(|&i| with_all[i]).collect();
            let without: Vec<f64> = idx.iter().map(|&i| without_all[i]).collect();
            slices.push(Slice {
                across_m: c,
                yaw_deg,
                tolerable_with_twin_m: tolerable(&offsets, &with, 0.9),
                tolerable_without_twin_m: tolerable(&offsets, &without, 0.9),
                offsets_m: offsets,
                success_with_twin: with,
                success_without_twin: without,
            });
        }
    }
    let head = slices.iter().position(|s| s.across_m == 0.0 && s.yaw_deg == 0.0).unwrap_or(0);
    let (offsets, with, without) =
        (slices[head].offsets_m.clone(), slices[head].success_with_twin.clone(), slices[head].success_without_twin.clone());
    let twin_cases: Vec<_> = results.iter().filter(|r| r.twin).collect();
    let with_range = slices[head].tolerable_with_twin_m;
    let (lo_end, hi_end) = along.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &o| (l.min(o), h.max(o)));
    let nominal: Vec<_> = twin_cases.iter().filter(|r| r.offset == [0.0, 0.0, 0.0]).collect();
    let summary = Summary {
        robot_model: a.robot_model,
        wait_for_arm: t.wait_for_arm,
        tolerable_with_twin_capped_by_sweep: with_range.is_some_and(|[l, h]| l <= lo_end || h >= hi_end),
        lost_to_the_module: lost_to_the_module(&results),
        corrections_at_nominal: nominal.iter().map(|r| r.corrections.len()).sum(),
        undone_at_nominal: nominal.iter().flat_map(|r| &r.corrections).filter(|c| c.undone_at.is_some()).count(),
        doubted_runs_at_nominal: nominal.iter().map(|r| r.doubts.len()).sum(),
        truth_outside_estimate: twin_cases.iter().filter(|r| r.truth_allowed == Some(false)).count(),
        gave_up: twin_cases.iter().filter(|r| r.estimate.as_ref().is_some_and(|e| e.gave_up.is_some())).count(),
        policy: a.run.as_ref().map(|r| format!("sac ({})", r.display())).unwrap_or_else(|| "demo".into()),
        axis,
        tolerable_with_twin_m: with_range,
        tolerable_without_twin_m: slices[head].tolerable_without_twin_m,
        region_with_twin_m: common(slices.iter().map(|s| s.tolerable_with_twin_m)),
        region_without_twin_m: common(slices.iter().map(|s| s.tolerable_without_twin_m)),
        worse_with_module: (0..t.offsets.len()).filter(|&i| with_all[i] < without_all[i]).map(|i| t.offsets[i]).collect(),
        offsets_m: offsets.clone(),
        episodes: t.episodes,
        success_with_twin: with.clone(),
        success_without_twin: without.clone(),
        mean_corrections_with_twin: twin_cases.iter().map(|r| r.corrections.len() as f64).sum::<f64>()
            / twin_cases.len().max(1) as f64,
        wall_time_s: t0.elapsed().as_secs_f64(),
        slices,
    };

    let mut csv = String::from(
        "offset_x_m,offset_y_m,offset_yaw_rad,twin,episode,opening_m,success,corrections,estimated_offset_m,allowed_lo_m,allowed_hi_m,truth_allowed,gave_up,stop\n",
    );
    for r in &results {
        let interval = r.estimate.as_ref().and_then(|e| e.interval_m);
        let bound = |i: usize| interval.map(|iv| format!("{:.4}", iv[i])).unwrap_or_default();
        csv += &format!(
            "{},{},{},{},{},{:.4},{},{},{:.4},{},{},{},{},\"{}\"\n",
            r.offset[0],
            r.offset[1],
            r.offset[2],
            r.twin,
            r.episode,
            r.opening,
            r.success,
            r.corrections.len(),
            r.estimated_offset,
            bound(0),
            bound(1),
            r.truth_allowed.map(|b| b.to_string()).unwrap_or_default(),
            r.estimate.as_ref().is_some_and(|e| e.gave_up.is_some()),
            r.stop.clone().unwrap_or_default().replace('"', "'")
        );
    }
    crate::io::write_atomic(&out.join("transfer.csv"), csv.as_bytes())?;
    crate::io::write_atomic(&out.join("corrections.json"), serde_json::to_string_pretty(&results)?.as_bytes())?;
    crate::io::write_atomic(&out.join("transfer.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let mut plot = LinePlot::new("Success rate vs hidden cabinet offset", format!("offset along {axis} (cm)"), "success rate");
    let pts = |s: &[f64]| offsets.iter().zip(s).map(|(o, v)| (100.0 * o, *v)).collect::<Vec<_>>();
    plot.series.push(Series::new("with the Twin module", pts(&with), palette(0)));
    plot.series.push(Series::new("randomisation only", pts(&without), palette(1)));
    plot.save_png(&out.join("transfer.png"))?;
    if summary.slices.len() > 1 {
        // The grid: a row per offset across and yaw, a column per offset along the axis.
        let across_name = if a.lateral { "x" } else { "y" };
        for (file, twin) in [("transfer_region_with_twin.png", true), ("transfer_region_without_twin.png", false)] {
            let rows = summary
                .slices
                .iter()
                .map(|s| if twin { s.success_with_twin.clone() } else { s.success_without_twin.clone() })
                .collect();
            let mut map = Heatmap::new(
                format!("Success rate {} the Twin module", if twin { "with" } else { "without" }),
                format!("offset along {axis} (cm)"),
                format!("{across_name} (cm), yaw (deg)"),
                rows,
            );
            map.col_labels = along.iter().map(|o| format!("{:+.0}", 100.0 * o)).collect();
            map.row_labels = summary.slices.iter().map(|s| format!("{:+.0}, {:+.1}", 100.0 * s.across_m, s.yaw_deg)).collect();
            map.save_png(&out.join(file))?;
        }
    }

    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    eprintln!("{:>10} {:>12} {:>12}", "offset cm", "with twin", "without");
    for (i, o) in offsets.iter().enumerate() {
        eprintln!("{:>10.1} {:>11.0}% {:>11.0}%", 100.0 * o, 100.0 * with[i], 100.0 * without[i]);
    }
    let range = |r: Option<[f64; 2]>| match r {
        Some([lo, hi]) => format!("{:+.0} .. {:+.0} cm", 100.0 * lo, 100.0 * hi),
        None => "none (the nominal position fails)".into(),
    };
    eprintln!(
        "tolerable range (>= 90% success): with the Twin module {}{}, without {}",
        range(summary.tolerable_with_twin_m),
        if summary.tolerable_with_twin_capped_by_sweep { " (the sweep's end: at least this)" } else { "" },
        range(summary.tolerable_without_twin_m)
    );
    if summary.slices.len() > 1 {
        eprintln!("{:>10} {:>8} {:>22} {:>22}", if a.lateral { "x cm" } else { "y cm" }, "yaw deg", "with twin", "without");
        for s in &summary.slices {
            eprintln!(
                "{:>10.1} {:>8.1} {:>22} {:>22}",
                100.0 * s.across_m,
                s.yaw_deg,
                range(s.tolerable_with_twin_m),
                range(s.tolerable_without_twin_m)
            );
        }
        eprintln!(
            "tolerated by every slice: with the Twin module {}, without {}; offsets where the module does worse: {}",
            range(summary.region_with_twin_m),
            range(summary.region_without_twin_m),
            summary.worse_with_module.len()
        );
    }
    eprintln!(
        "episodes lost to the module: {}; at the nominal placement {} corrections ({} undone), {} runs of doubted readings",
        summary.lost_to_the_module.len(),
        summary.corrections_at_nominal,
        summary.undone_at_nominal,
        summary.doubted_runs_at_nominal
    );
    eprintln!(
        "the module's estimate: the hidden offset outside what its evidence allowed in {} of {} episodes; the nominal model handed back in {}",
        summary.truth_outside_estimate,
        twin_cases.len(),
        summary.gave_up
    );
    println!("{}", out.display());
    Ok(())
}
