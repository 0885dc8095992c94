//! The ROS 1 bridge (rosrust): Baxter's messages.

pub mod msgs;
