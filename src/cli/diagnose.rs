//! `simtwin diagnose`: where the simulation and measured data disagree, which effect the model misses,
//! fitted, and the gap before and after.

use crate::cli::config::Config;
use crate::physics::ModelConfig;
use crate::sysid::fit::FitConfig;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// Measured data: a ROS 1 bag (format 2.0; uncompressed, bz2 or lz4 chunks) with Baxter's topics,
    /// or a CSV file with the columns below.
    #[arg(long)]
    pub measured: PathBuf,
    /// The model to check (default: the embedded configuration); a `model.toml` written by an earlier
    /// diagnose works too.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder for report.json, signals.png and model.toml (default: runs/diagnose-<time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// At most this many effects are added to the model.
    #[arg(long, default_value_t = 2)]
    pub max_effects: usize,
    /// How much the information criterion must improve for an effect to be supported.
    #[arg(long, default_value_t = 10.0)]
    pub margin: f64,
    /// Score the efforts as reported, without fitting each joint's effort calibration (offset and
    /// scale) first.
    #[arg(long)]
    pub no_effort_calibration: bool,
    /// Treat the endpoint wrench's offset as a nuisance (fitted to every hypothesis, like a tare) rather
    /// than as the effect `force_sensor_bias`: for a wrench estimated from joint torques whose
    /// standing offset is unknown. Overrides the convention diagnose would choose from the data.
    #[arg(long)]
    pub wrench_offset_nuisance: bool,
    /// The endpoint wrench comes from a force-torque sensor of its own, scored against the model's
    /// own estimate rather than its estimate from the measured efforts. Overrides the convention
    /// diagnose would choose from the data (by default it tries Baxter's estimate from the efforts, a
    /// tared wrist sensor and a wrist sensor carrying the tool's weight, and keeps the best on
    /// held-out segments).
    #[arg(long)]
    pub wrench_from_sensor: bool,
    /// Score only these channel groups (comma-separated: positions, velocities, efforts, wrench,
    /// drawer); the others are left out of the fit and the report says so. Default: every group the
    /// recording measured (an empty CSV cell, a missing topic or a NaN is never a value).
    #[arg(long, value_delimiter = ',')]
    pub channels: Option<Vec<String>>,
    /// Support an effect only where it removes `min_share` of the excess over the noise, even when its
    /// gain repeats on all three folds.
    #[arg(long)]
    pub share_rule_only: bool,
    /// Per-joint effects (damping, friction, offsets, gains) are fitted at this many joints each
    /// round: the joints where most of the residual sits.
    #[arg(long, default_value_t = FitConfig::default().joints_per_effect)]
    pub joints_per_effect: usize,
    /// Print report.json to stdout as well.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub view: crate::view::ViewArgs,
}

const AFTER_HELP: &str = "\
Bag topics: /robot/limb/right/joint_command (baxter_core_msgs/JointCommand, position mode),
/robot/joint_states (sensor_msgs/JointState, matched by joint name), /robot/limb/right/endpoint_state
(baxter_core_msgs/EndpointState: the wrench), optionally /robot/end_effector/right_gripper/command
(baxter_core_msgs/EndEffectorCommand `go`) and /cabinet/joint_states (the drawer joint).

CSV columns: t, cmd.<joint> (every arm joint), q.<joint>, qd.<joint> (every arm joint), tau.<joint>,
fx fy fz tx ty tz, gripper_cmd (percent, 0 closed), drawer (m); empty cells where not measured.

Effects searched: actuator_delay, joint_viscous_damping, joint_coulomb_friction, payload,
gravity_compensation_error, joint_position_offset, position_gain_error, cabinet_offset, drawer_damping,
drawer_friction, force_sensor_bias. The same names, with handle_size, make a hidden reality for
`simtwin rollout --bag FILE --reality FILE` (see the sysid::reality module for the format).";

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    let out = crate::io::run_folder("diagnose", args.out.clone())?;
    let fit = FitConfig {
        max_effects: args.max_effects,
        margin: args.margin,
        calibrate_efforts: !args.no_effort_calibration,
        wrench_offset_nuisance: args.wrench_offset_nuisance,
        consistent_folds: !args.share_rule_only,
        joints_per_effect: args.joints_per_effect,
        wrench_from_efforts: !args.wrench_from_sensor,
        find_conventions: !(args.wrench_from_sensor || args.wrench_offset_nuisance),
        channels: args.channels.as_ref().map(|names| groups(names)).transpose()?,
        ..FitConfig::default()
    };
    let bar = ProgressBar::new_spinner();
    bar.set_style(ProgressStyle::with_template("{spinner} {msg} {elapsed}").unwrap());
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut view = crate::view::View::open(&args.view, std::sync::Arc::new(cfg.model.build()?.0), 2)?;
    let written =
        crate::sysid::diagnose_viewed(&args.measured, &cfg.model, fit, &out, &|m| bar.set_message(m.to_string()), view.as_mut())?;
    bar.finish_and_clear();
    write_model(&out, &args.measured, &cfg, &written.model)?;
    print!("{}", written.table);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&written.json)?);
    }
    eprintln!(
        "wrote {} (report.json, signals.png, model.toml) in {:.1} s",
        out.display(),
        written.json["seconds"].as_f64().unwrap_or(0.0)
    );
    if let Some(rrd) = &args.view.rerun {
        eprintln!("wrote {} (the replays beside the measured arm; open it with `rerun {}`)", rrd.display(), rrd.display());
    }
    Ok(())
}

/// The corrected model as a configuration file, `model.toml` beside the report: the model diagnose
/// corrected, composed with the checked configuration's other sections, so that `--config` loads it
/// (it is loaded here once before it is written).
fn write_model(out: &Path, measured: &Path, checked: &Config, model: &ModelConfig) -> anyhow::Result<()> {
    let name = crate::sysid::report::MODEL_FILE;
    let corrected = Config { model: model.clone(), ..checked.clone() };
    let text = format!(
        "# Corrected model written by `simtwin diagnose` from {}; load it with --config.\n{}",
        measured.display(),
        corrected.to_toml()?
    );
    Config::parse(&text, name)?;
    crate::io::write_atomic(&out.join(name), text.as_bytes())
}

/// `--channels`' names as channel groups.
fn groups(names: &[String]) -> anyhow::Result<Vec<usize>> {
    names
        .iter()
        .map(|n| {
            crate::sysid::replay::group_named(n).ok_or_else(|| {
                anyhow::anyhow!("--channels: unknown channel group `{n}`; use positions, velocities, efforts, wrench or drawer")
            })
        })
        .collect()
}
