//! `simtwin transfer`: the hidden cabinet offset swept with the Twin module on and off against the
//! in-process emulated Baxter; a CSV of every case, a PNG of success rate versus offset, and the
//! tolerable range of each.

use crate::cli::config::Config;
use crate::io::plot::{palette, LinePlot, Series};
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
    /// Offsets (cm), comma-separated (default -15..15 in 1 cm steps).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub offsets_cm: Option<Vec<f64>>,
    /// Sweep the offset sideways (world y) instead of along the approach axis.
    #[arg(long)]
    pub lateral: bool,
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

#[derive(serde::Serialize)]
struct Summary {
    policy: String,
    axis: &'static str,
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
    lost_to_the_module: Vec<([f64; 2], usize)>,
    /// Corrections the module made, and undid, at offset zero; readings it doubted there.
    corrections_at_nominal: usize,
    undone_at_nominal: usize,
    doubted_runs_at_nominal: usize,
    /// Episodes with the module whose hidden offset (along the approach axis) lies outside what the
    /// module's evidence allowed, and episodes in which it handed back the nominal model.
    truth_outside_estimate: usize,
    gave_up: usize,
    wall_time_s: f64,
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
    if let Some(cm) = &a.offsets_cm {
        t.offsets = cm.iter().map(|c| c / 100.0).map(|d| if a.lateral { [0.0, d] } else { [d, 0.0] }).collect();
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
    let offsets: Vec<f64> = t.offsets.iter().map(|o| if a.lateral { o[1] } else { o[0] }).collect();
    let with = success_rates(&t, &results, true);
    let without = success_rates(&t, &results, false);
    let twin_cases: Vec<_> = results.iter().filter(|r| r.twin).collect();
    let with_range = tolerable(&offsets, &with, 0.9);
    let (lo_end, hi_end) = offsets.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &o| (l.min(o), h.max(o)));
    let nominal: Vec<_> = twin_cases.iter().filter(|r| r.offset == [0.0, 0.0]).collect();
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
        tolerable_without_twin_m: tolerable(&offsets, &without, 0.9),
        offsets_m: offsets.clone(),
        episodes: t.episodes,
        success_with_twin: with.clone(),
        success_without_twin: without.clone(),
        mean_corrections_with_twin: twin_cases.iter().map(|r| r.corrections.len() as f64).sum::<f64>()
            / twin_cases.len().max(1) as f64,
        wall_time_s: t0.elapsed().as_secs_f64(),
    };

    let mut csv = String::from(
        "offset_x_m,offset_y_m,twin,episode,opening_m,success,corrections,estimated_offset_m,allowed_lo_m,allowed_hi_m,truth_allowed,gave_up,stop\n",
    );
    for r in &results {
        let interval = r.estimate.as_ref().and_then(|e| e.interval_m);
        let bound = |i: usize| interval.map(|iv| format!("{:.4}", iv[i])).unwrap_or_default();
        csv += &format!(
            "{},{},{},{},{:.4},{},{},{:.4},{},{},{},{},\"{}\"\n",
            r.offset[0],
            r.offset[1],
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
