//! # tpgp-core
//!
//! Task-Parameterised Gaussian Processes (TPGP): learn a skill that involves several task
//! frames (approach the object, then the shelf) from a handful of demonstrations, and run it
//! for frame configurations never seen in training.
//!
//! The pipeline (paper Fig. 2): [`align`] the demonstrations with LCSS into a common progress
//! variable phi; fit one sparse GP [`gp`] per frame on the frame-local data (the local
//! policies); train the frame-relevance [`classifier`] self-supervised; combine them in
//! [`policy`] (eqs. 16-19). [`train`] runs it all and returns a [`model::Model`];
//! [`policy`] steps a model allocation-free inside a control loop, [`rollout`] repeats the
//! step offline. `docs/ARCHITECTURE.md` maps the modules.
//!
//! # Example: train on recorded demonstrations, then step once
//! ```
//! use std::path::PathBuf;
//!
//! use tpgp_core::mcap::{ReadOptions, read_demonstrations};
//! use tpgp_core::policy::{Policy, StepInput};
//! use tpgp_core::train::{TrainConfig, train};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // Six of the shipped two-frame demonstrations (MCAP files written as ROS 2 messages).
//! let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/two_frame/train");
//! let files: Vec<PathBuf> = (0..6).map(|i| dir.join(format!("demo_{i:03}.mcap"))).collect();
//! let recordings = read_demonstrations(&files, &ReadOptions::default())?;
//! let demos: Vec<_> = recordings.iter().map(|r| r.demo.clone()).collect();
//!
//! let (model, _report) = train(&demos, &recordings[0].frame_names, &TrainConfig::default())?;
//!
//! // The real-time part: built once, then one allocation-free step per control tick.
//! let policy = Policy::new(&model)?;
//! let (mut ws, mut out) = (policy.workspace(), policy.output());
//! let start = &demos[0];
//! let input = StepInput { position: start.positions()[0], frames: start.frames(), phi: 0.0 };
//! policy.step(&mut ws, &input, &mut out)?;
//! assert!(out.phi() > 0.0 && out.displacement().norm() > 0.0);
//! # Ok(())
//! # }
//! ```
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod align;
pub mod attractor;
pub mod classifier;
pub mod demo;
mod error_message;
pub mod file;
pub mod geometry;
pub mod gp;
mod kernel;
pub mod mean;
pub mod metrics;
pub mod model;
pub mod optim;
pub mod parallel;
pub mod policy;
pub mod provenance;
pub mod rollout;
pub mod suggest;
pub mod train;
pub mod tuning;
mod validate;

#[cfg(feature = "testing")]
pub mod testing;

#[cfg(feature = "mcap")]
pub mod mcap;

pub use demo::{DemoError, Demonstration};
pub use error_message::{MAX_WORD, error_message, shorten_words};
pub use geometry::{Pose, PoseError};
