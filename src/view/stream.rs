//! The few things the view logs, as Rerun archetypes (`rerun` feature), or, without the feature, a
//! stream that cannot be opened and says how to build one.

use crate::physics::math::Transform;
use crate::physics::scene::ShapeT;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
}

#[cfg(feature = "rerun")]
pub use with_rerun::Stream;
#[cfg(not(feature = "rerun"))]
pub use without::Stream;

#[cfg(feature = "rerun")]
mod with_rerun {
    use super::*;
    use anyhow::Context;

    /// Clones share one recording; each thread sets its own time (Rerun keeps it per thread).
    #[derive(Clone)]
    pub struct Stream(rerun::RecordingStream);

    fn quaternion(t: &Transform<f32>) -> rerun::Quaternion {
        let [w, x, y, z] = t.quat_wxyz();
        rerun::Quaternion::from_xyzw([x as f32, y as f32, z as f32, w as f32])
    }

    impl Stream {
        pub fn save(path: &Path) -> anyhow::Result<Stream> {
            let rec = rerun::RecordingStreamBuilder::new("simtwin")
                .save(path)
                .with_context(|| format!("--rerun {}: cannot write the view", path.display()))?;
            Ok(Stream(rec))
        }

        pub fn connect(url: &str) -> anyhow::Result<Stream> {
            let rec = rerun::RecordingStreamBuilder::new("simtwin").connect_grpc_opts(url).with_context(|| {
                format!("--rerun-connect {url}: not a viewer's address (rerun+http://HOST:PORT/proxy, as `rerun` prints)")
            })?;
            Ok(Stream(rec))
        }

        pub fn time(&self, step: i64, secs: f64) {
            self.0.set_time_sequence("step", step);
            self.0.set_duration_secs("time", secs);
        }

        fn log(&self, path: &str, what: &impl rerun::AsComponents, fixed: bool) -> anyhow::Result<()> {
            let r = if fixed { self.0.log_static(path, what) } else { self.0.log(path, what) };
            r.with_context(|| format!("view: cannot log {path}"))
        }

        pub fn z_up(&self, path: &str) -> anyhow::Result<()> {
            self.log(path, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP(), true)
        }

        pub fn pose(&self, path: &str, t: &Transform<f32>, fixed: bool) -> anyhow::Result<()> {
            let p = [t.pos.x, t.pos.y, t.pos.z];
            self.log(path, &rerun::Transform3D::from_translation_rotation(p, quaternion(t)), fixed)
        }

        pub fn shape(&self, path: &str, shape: &ShapeT<f32>, rgba: [u8; 4], fixed: bool) -> anyhow::Result<()> {
            let color = rerun::Color::from_unmultiplied_rgba(rgba[0], rgba[1], rgba[2], rgba[3]);
            let solid = rerun::FillMode::Solid;
            match *shape {
                // Rerun's capsule runs from its origin along +z; the solver's is centred.
                ShapeT::Capsule { radius, half_length } => self.log(
                    path,
                    &rerun::Capsules3D::from_lengths_and_radii([2.0 * half_length], [radius])
                        .with_translations([[0.0, 0.0, -half_length]])
                        .with_colors([color])
                        .with_fill_mode(solid),
                    fixed,
                ),
                ShapeT::Box { half } => self.log(
                    path,
                    &rerun::Boxes3D::from_half_sizes([[half.x, half.y, half.z]]).with_colors([color]).with_fill_mode(solid),
                    fixed,
                ),
                ShapeT::Sphere { radius } => {
                    self.log(path, &rerun::Ellipsoids3D::from_radii([radius]).with_colors([color]).with_fill_mode(solid), fixed)
                }
            }
        }

        pub fn arrows(&self, path: &str, origins: &[[f32; 3]], vectors: &[[f32; 3]], rgba: [u8; 4]) -> anyhow::Result<()> {
            let color = rerun::Color::from_unmultiplied_rgba(rgba[0], rgba[1], rgba[2], rgba[3]);
            let arrows = rerun::Arrows3D::from_vectors(vectors.iter().copied())
                .with_origins(origins.iter().copied())
                .with_colors(vec![color; vectors.len()]);
            self.log(path, &arrows, false)
        }

        /// One value per line of the plot at `path` (NaN: a gap).
        pub fn scalars(&self, path: &str, values: &[f64]) -> anyhow::Result<()> {
            self.log(path, &rerun::Scalars::new(values.iter().copied()), false)
        }

        /// The names of the plot's lines, in the order of `scalars`' values.
        pub fn line_names(&self, path: &str, names: &[String]) -> anyhow::Result<()> {
            self.log(path, &rerun::SeriesLines::new().with_names(names.iter().map(|n| n.as_str())), true)
        }

        pub fn text(&self, path: &str, text: &str, level: Level) -> anyhow::Result<()> {
            let level = match level {
                Level::Info => rerun::TextLogLevel::INFO,
                Level::Warn => rerun::TextLogLevel::WARN,
            };
            self.log(path, &rerun::TextLog::new(text).with_level(level), false)
        }

        pub fn finish(&self) -> anyhow::Result<()> {
            self.0.flush_blocking().context("view: cannot flush the Rerun stream")
        }
    }
}

#[cfg(not(feature = "rerun"))]
mod without {
    use super::*;

    const HOW: &str = "this simtwin was built without the 3D view: build it with `--features rerun` \
                       (cargo run --release --features rerun -- ...)";

    /// No stream exists without the feature: every method is unreachable.
    #[derive(Clone)]
    pub enum Stream {}

    impl Stream {
        pub fn save(path: &Path) -> anyhow::Result<Stream> {
            anyhow::bail!("--rerun {}: {HOW}", path.display())
        }
        pub fn connect(url: &str) -> anyhow::Result<Stream> {
            anyhow::bail!("--rerun-connect {url}: {HOW}")
        }
        pub fn time(&self, _: i64, _: f64) {
            match *self {}
        }
        pub fn z_up(&self, _: &str) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn pose(&self, _: &str, _: &Transform<f32>, _: bool) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn shape(&self, _: &str, _: &ShapeT<f32>, _: [u8; 4], _: bool) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn arrows(&self, _: &str, _: &[[f32; 3]], _: &[[f32; 3]], _: [u8; 4]) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn scalars(&self, _: &str, _: &[f64]) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn line_names(&self, _: &str, _: &[String]) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn text(&self, _: &str, _: &str, _: Level) -> anyhow::Result<()> {
            match *self {}
        }
        pub fn finish(&self) -> anyhow::Result<()> {
            match *self {}
        }
    }
}
