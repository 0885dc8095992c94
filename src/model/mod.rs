//! Robot and scene description: URDF loading into a flat articulation, and collision primitives.

mod articulation;
mod error;
mod scene;
pub mod urdf;

pub use articulation::*;
pub use error::ModelError;
pub use scene::SceneSpec;
pub use urdf::{load_file, load_str};

use std::path::{Path, PathBuf};

/// Where the shipped assets live; tests and the CLI default to these.
pub fn asset_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(relative)
}

/// The shipped Baxter: torso mount, right arm and electric gripper.
pub fn baxter() -> Result<Articulation, ModelError> {
    load_file(&asset_path("baxter/baxter.urdf"))
}

/// The shipped cabinet with its top drawer.
pub fn cabinet() -> Result<Articulation, ModelError> {
    load_file(&asset_path("cabinet/cabinet.urdf"))
}
