//! Baxter's messages and the standard ones they use: the crate's one set of message types, generated
//! by rosrust at build time from `msg/` in [`crate::io::rosmsg`] (where bags read and write the same
//! types), re-exported here for the bridge.

pub use crate::io::rosmsg::{baxter_core_msgs, geometry_msgs, sensor_msgs, std_msgs};

/// Seconds of a ROS time.
pub fn seconds(t: &rosrust::Time) -> f64 {
    t.sec as f64 + t.nsec as f64 * 1e-9
}
