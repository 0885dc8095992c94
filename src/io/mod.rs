//! Files a run writes to its folder: data files, written atomically ([`files`]), and figures as PNG
//! ([`plot`]), drawn with a built-in bitmap font ([`font`]) so that no plotting or font stack is needed;
//! measured data in and out: ROS 1 bags ([`bag`]), the messages in them ([`rosmsg`]: the crate's one set
//! of ROS message types, which the ROS bridge uses too), what those two share ([`ros_message`]: ROS's
//! time and the message trait, so that neither imports the other), CSV tables as spreadsheets write them
//! ([`table`]) and recordings as time series from a bag or CSV ([`recording`]).

pub mod bag;
pub mod files;
pub mod font;
pub mod plot;
pub mod recording;
pub mod ros_message;
pub mod rosmsg;
pub mod table;

pub use files::{run_folder, write_atomic};
