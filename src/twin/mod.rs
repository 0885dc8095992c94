//! The twin loop, independent of ROS: the policy runs in a twin simulator, a [`robot::Robot`] (the
//! real arm over ROS, or an emulated one) follows the simulated arm at 100 Hz, and observers see every
//! measured sample beside the simulated one.
//!
//! - [`robot`]: the `Robot` trait and the feedback it returns;
//! - [`sim`]: the twin simulator (the task at 60 Hz, interpolated to the loop's ticks);
//! - [`policy`]: the policy trait and the scripted demonstration;
//! - [`looper`]: the loop, its configuration and report;
//! - [`safety`]: command clamps, feedback checks and the stops they make;
//! - [`observer`]: the observer trait and the session log;
//! - [`emulator`]: the emulated Baxter (hidden parameters, Baxter's position-mode behaviour);
//! - [`metrics`]: loop rate, jitter and latency;
//! - [`condensed`]: the Twin-Net's condensed observation, made the same from simulator and robot;
//! - [`dataset`]: the Twin-Net's dataset from the batched simulator;
//! - [`net`]: the Twin-Net, its training, confusion matrix and file;
//! - [`module`]: the Twin module, the observer that corrects the twin, and its corrections;
//! - [`training`]: dataset, training and evaluation of the Twin-Net into a run folder;
//! - [`transfer`]: the sweep of hidden cabinet offsets with the module on and off;
//! - [`config`]: the `[twin]` table.

pub mod condensed;
pub mod config;
pub mod dataset;
pub mod emulator;
pub mod looper;
pub mod metrics;
pub mod module;
pub mod net;
pub mod observer;
pub mod policy;
pub mod robot;
pub mod safety;
pub mod sim;
pub mod training;
pub mod transfer;
pub mod view;

pub use looper::{play_script, run_loop, LoopConfig, LoopReport, Script};
pub use robot::Robot;
