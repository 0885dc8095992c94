//! A 3D view of a run through Rerun: the arm and the cabinet as the solver sees them (every body's pose
//! and its collision shapes), the contacts with their normal forces, the wrenches, the drawer, and what
//! the twin loop adds (the measured arm as a ghost, the abstract states, the Twin-Net's probabilities,
//! the Twin module's corrections). Written as a `.rrd` file (`--rerun FILE.rrd`, opened with
//! `rerun FILE.rrd`) or streamed to a running viewer (`--rerun-connect`).
//!
//! The SDK is several hundred crates, so it sits behind the `rerun` cargo feature; without it the flags
//! exist and say how to build with it.
//!
//! Entities (Z up, metres):
//! - `world/env_<e>`: one environment of the batch, placed beside the others (a static offset);
//! - `world/env_<e>/<robot|cabinet>/<link>`: each link's pose per step, its collision shapes below it;
//! - `world/env_<e>/contacts`: contact points and force arrows (`ARROW_M_PER_N`);
//! - `world/env_<e>/real/<link>`: the measured arm, translucent, beside the twin (deploy, transfer);
//! - `plots/...`: one plot per quantity, a line per environment or per source (measured, simulated);
//!   `events`: text.
//!
//! Timelines: `step` (control steps of the simulator) and `time` (seconds).

mod stream;

use crate::backend::layout::Soa;
use crate::physics::contacts::slot_geometry;
use crate::physics::kinematics::{forward_kinematics, Kinematics};
use crate::physics::math::{Transform, Vec3};
use crate::physics::scene::{SceneCollider, ShapeT, ROBOT};
use crate::physics::step::base_transform;
use crate::physics::{Params, Scene, State};
use std::path::PathBuf;
use std::sync::Arc;
pub use stream::{Level, Stream};

/// Where `rerun --serve` or a plain `rerun` listens by default.
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Length of a contact's force arrow per newton of normal force: 25 N reads as 10 cm beside a 2.5 cm
/// handle.
pub const ARROW_M_PER_N: f32 = 0.004;

/// Distance between neighbouring environments in the view (m): a cabinet and the arm's reach.
const SPACING: f32 = 2.5;

#[derive(clap::Args, Debug, Clone, Default)]
pub struct ViewArgs {
    /// Write a 3D view of the run to FILE.rrd (open it with `rerun FILE.rrd`). Needs the `rerun` feature.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Stream the 3D view to a running Rerun viewer, at URL (default rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_URL)]
    pub rerun_connect: Option<String>,
    /// How many environments of the batch the view shows, side by side (the first ones).
    #[arg(long, default_value_t = 4)]
    pub rerun_envs: usize,
}

impl ViewArgs {
    pub fn wanted(&self) -> bool {
        self.rerun.is_some() || self.rerun_connect.is_some()
    }
}

/// What a shape stands for: its colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Look {
    Robot,
    Cabinet,
    Handle,
    /// The measured arm: translucent.
    Ghost,
}

impl Look {
    fn rgba(self) -> [u8; 4] {
        match self {
            Look::Robot => [190, 40, 40, 255],
            Look::Cabinet => [150, 110, 70, 255],
            Look::Handle => [220, 180, 60, 255],
            Look::Ghost => [60, 140, 230, 90],
        }
    }
}

pub struct View {
    stream: Stream,
    scene: Arc<Scene<f32>>,
    shown: usize,
    /// The handle drawn per environment (radius, half length): randomisation changes it per episode.
    handles: Vec<Option<(f32, f32)>>,
    ghost_drawn: Vec<bool>,
    /// The plots whose lines are named.
    named: std::collections::HashSet<String>,
}

fn articulation_name(a: usize) -> &'static str {
    if a == ROBOT {
        "robot"
    } else {
        "cabinet"
    }
}

impl View {
    /// The view the flags ask for, or `None` when they ask for none. `envs`: the batch's size; the view
    /// shows the first `--rerun-envs` of them.
    pub fn open(args: &ViewArgs, scene: Arc<Scene<f32>>, envs: usize) -> anyhow::Result<Option<View>> {
        if !args.wanted() {
            return Ok(None);
        }
        anyhow::ensure!(args.rerun_envs > 0, "--rerun-envs must be at least 1");
        let stream = match (&args.rerun, &args.rerun_connect) {
            (Some(_), Some(_)) => anyhow::bail!("--rerun FILE and --rerun-connect: give one of them"),
            (Some(path), _) => Stream::save(path)?,
            (None, url) => Stream::connect(url.as_deref().unwrap_or(DEFAULT_URL))?,
        };
        let shown = envs.min(args.rerun_envs);
        let view =
            View { stream, scene, shown, handles: vec![None; shown], ghost_drawn: vec![false; shown], named: Default::default() };
        view.stream.z_up("world")?;
        let columns = (shown as f64).sqrt().ceil() as usize;
        for e in 0..shown {
            let offset = Vec3::new((e / columns) as f32 * SPACING, (e % columns) as f32 * SPACING, 0.0);
            view.stream.pose(&format!("world/env_{e}"), &Transform { rot: identity(), pos: offset }, true)?;
            view.draw_shapes(e, "", |a| Some(if a == ROBOT { Look::Robot } else { Look::Cabinet }))?;
        }
        Ok(Some(view))
    }

    /// Another view of the same recording, for another thread (each sets its own time).
    pub fn share(&self) -> View {
        View {
            stream: self.stream.clone(),
            scene: self.scene.clone(),
            shown: self.shown,
            handles: vec![None; self.shown],
            ghost_drawn: vec![false; self.shown],
            named: Default::default(),
        }
    }

    pub fn shown(&self) -> usize {
        self.shown
    }

    /// Every entity this thread logs after this belongs to step `step` (the simulator's control steps,
    /// or the twin loop's ticks) at `secs` seconds.
    pub fn at(&self, step: u64, secs: f64) {
        self.stream.time(step as i64, secs);
    }

    /// Where shape `col` is drawn, under `prefix` (a collision element without a name is called
    /// `<link>/<index>` by the model: one entity, not two).
    fn shape_path(&self, e: usize, prefix: &str, col: &SceneCollider<f32>) -> String {
        let body = &self.scene.tree.bodies[col.body];
        let name = col.name.replace('/', "_");
        format!("world/env_{e}/{prefix}{}/{}/{name}", articulation_name(body.articulation), body.name)
    }

    /// Whether shape `col` is the handle, whose size is a parameter of each environment.
    fn is_handle(&self, col: &SceneCollider<f32>) -> bool {
        self.scene.handle_collider.map(|h| &self.scene.colliders[h]).is_some_and(|h| h.body == col.body && h.name == col.name)
    }

    /// The static shapes of every body of the articulations `look` colours (the handle excepted),
    /// under `prefix`.
    fn draw_shapes(&self, e: usize, prefix: &str, look: impl Fn(usize) -> Option<Look>) -> anyhow::Result<()> {
        for col in &self.scene.shapes {
            let Some(look) = look(self.scene.tree.bodies[col.body].articulation) else { continue };
            if self.is_handle(col) {
                continue;
            }
            let path = self.shape_path(e, prefix, col);
            self.stream.pose(&path, &col.pose, true)?;
            self.stream.shape(&path, &col.shape, look.rgba(), true)?;
        }
        Ok(())
    }

    /// Environment `e` now: every body's pose from `q`, the handle as `p` sizes it, and the contacts
    /// whose normal force `state.contact_force` gives.
    pub fn environment(&mut self, e: usize, state: &State<f32>, p: &Params<f32>) -> anyhow::Result<()> {
        if e >= self.shown {
            return Ok(());
        }
        let kin = self.kinematics(&state.q, p);
        self.poses(e, "", &kin, |_| true)?;
        if let Some(h) = self.scene.handle_collider {
            let size = (p.handle_radius, p.handle_half_length);
            if self.handles[e] != Some(size) {
                let col = &self.scene.colliders[h];
                let path = self.shape_path(e, "", col);
                self.stream.pose(&path, &col.pose, false)?;
                let shape = ShapeT::Capsule { radius: size.0, half_length: size.1 };
                self.stream.shape(&path, &shape, Look::Handle.rgba(), false)?;
                self.handles[e] = Some(size);
            }
        }
        let (mut points, mut arrows) = (Vec::new(), Vec::new());
        for slot in 0..self.scene.slots.len() {
            let f = state.contact_force[slot];
            if f > 0.0 {
                let c = slot_geometry(&self.scene, p, &kin, slot);
                let mid = (c.point_a + c.point_b) * 0.5;
                points.push([mid.x, mid.y, mid.z]);
                let v = c.normal * (f * ARROW_M_PER_N);
                arrows.push([v.x, v.y, v.z]);
            }
        }
        self.stream.arrows(&format!("world/env_{e}/contacts"), &points, &arrows, [40, 200, 80, 255])
    }

    /// A batch's state: the environments shown, and the drawer's opening and the contact force on
    /// the gripper of each as one plot apiece (`plots/opening`, `plots/contact_force`; a line per
    /// environment).
    pub fn batch(&mut self, states: &Soa<State<f32>>, params: &Soa<Params<f32>>) -> anyhow::Result<()> {
        let n = self.shown.min(states.envs());
        let (mut opening, mut force) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for e in 0..n {
            let s = states.get(e);
            self.environment(e, &s, &params.get(e))?;
            opening.push(s.q[self.scene.drawer_dof] as f64);
            force.push(s.contact_wrench[..3].iter().map(|f| (f * f) as f64).sum::<f64>().sqrt());
        }
        let envs: Vec<String> = (0..n).map(|e| format!("env_{e}")).collect();
        self.plot("plots/opening", &envs, &opening)?;
        self.plot("plots/contact_force", &envs, &force)
    }

    /// The measured robot beside environment `e`'s twin: its links from `q` (the twin's DOF vector with
    /// the measured joints put in), translucent, at the twin's base.
    pub fn ghost(&mut self, e: usize, q: &[f32], p: &Params<f32>) -> anyhow::Result<()> {
        if e >= self.shown {
            return Ok(());
        }
        if !self.ghost_drawn[e] {
            self.draw_shapes(e, "real/", |a| (a == ROBOT).then_some(Look::Ghost))?;
            self.ghost_drawn[e] = true;
        }
        let kin = self.kinematics(q, p);
        let tree = &self.scene.tree;
        self.poses(e, "real/", &kin, |b| tree.bodies[b].articulation == ROBOT)
    }

    /// The plot at `path` now: one line per name (named once, on the plot's first values).
    pub fn plot(&mut self, path: &str, names: &[String], values: &[f64]) -> anyhow::Result<()> {
        debug_assert_eq!(names.len(), values.len());
        if self.named.insert(path.to_string()) {
            self.stream.line_names(path, names)?;
        }
        self.stream.scalars(path, values)
    }

    /// A line of text on the `events` log at the current time.
    pub fn event(&self, level: Level, text: &str) -> anyhow::Result<()> {
        self.stream.text("events", text, level)
    }

    /// Flushes what is buffered (the file is complete, the viewer has it).
    pub fn finish(&self) -> anyhow::Result<()> {
        self.stream.finish()
    }

    /// Finishes the view and, for a file, says where it is and what it shows.
    pub fn close(&self, args: &ViewArgs, what: &str) -> anyhow::Result<()> {
        self.finish()?;
        if let Some(rrd) = &args.rerun {
            eprintln!("wrote {} ({what}; open it with `rerun {}`)", rrd.display(), rrd.display());
        }
        Ok(())
    }

    fn kinematics(&self, q: &[f32], p: &Params<f32>) -> Kinematics<f32> {
        let roots = [base_transform(&p.robot_base), base_transform(&p.cabinet_base)];
        let mut kin = Kinematics::default();
        forward_kinematics(&self.scene.tree, &roots, q, &mut kin);
        kin
    }

    fn poses(&self, e: usize, prefix: &str, kin: &Kinematics<f32>, include: impl Fn(usize) -> bool) -> anyhow::Result<()> {
        for (b, body) in self.scene.tree.bodies.iter().enumerate() {
            if include(b) {
                let path = format!("world/env_{e}/{prefix}{}/{}", articulation_name(body.articulation), body.name);
                self.stream.pose(&path, &kin.x[b], false)?;
            }
        }
        Ok(())
    }
}

fn identity() -> crate::physics::math::Mat3<f32> {
    crate::physics::math::Mat3::identity()
}
