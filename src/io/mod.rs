//! Files a run writes to its folder: data files, written atomically ([`files`]), and figures as PNG
//! ([`plot`]), drawn with a built-in bitmap font ([`font`]) so that no plotting or font stack is needed.

pub mod files;
pub mod font;
pub mod plot;

pub use files::{run_folder, write_atomic};
