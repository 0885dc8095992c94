//! The ROS 1 bridge (rosrust): Baxter's messages, the ROS [`robot::RosRobot`] that `simtwin deploy`
//! drives through the twin loop, and the `simtwin emulate` node that stands in for Baxter.

pub mod emulate;
pub mod msgs;
pub mod robot;
pub mod topics;
