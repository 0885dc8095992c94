//! One file per candidate effect.

pub mod actuator_delay;
pub mod cabinet_offset;
pub mod cabinet_yaw;
pub mod drawer_damping;
pub mod drawer_friction;
pub mod force_sensor_bias;
pub mod gravity_compensation_error;
pub mod handle_size;
pub mod joint_coulomb_friction;
pub mod joint_position_offset;
pub mod joint_viscous_damping;
pub mod payload;
pub mod position_gain_error;
pub mod servo_damping_scale;
pub mod servo_velocity_filter;
