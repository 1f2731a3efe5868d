//! # tpgp-core
//!
//! Task-Parameterised Gaussian Processes (TPGP): learn a skill that involves several task
//! frames (approach the object, then the shelf) from a handful of demonstrations, and run it
//! for frame configurations never seen in training.
//!
//! The pipeline (paper Fig. 2): [`align`] the demonstrations with LCSS into a common progress
//! variable phi; fit one sparse GP [`gp`] per frame on the frame-local data (the local
//! policies); train the frame-relevance [`classifier`] self-supervised; combine them in
//! [`rollout`] (eqs. 16-19). [`train`] runs it all and returns a [`model::Model`];
//! [`policy`] steps a model allocation-free inside a control loop.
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
pub mod policy;
pub mod provenance;
pub mod rollout;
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
