//! # tpgp-lab
//!
//! What tpgp is measured with, beside the method crate [`tpgp_core`] (what a controller runs):
//!
//! - [`synth`]: seeded synthetic demonstration sets of the paper's tasks, with held-out and
//!   out-of-distribution configurations;
//! - [`baseline`]: the paper's comparison method, TP-GMM with GMR tracked by an LQR
//!   (TPGMM-LQR), and its model file;
//! - [`evaluation`]: scoring a reproduction against a configuration, summaries and
//!   significance tests;
//! - [`paper`]: the paper's section V experiments as `tpgp bench paper` runs them.
//!
//! The CLI and the Python wheel depend on this crate; a controller embedding `tpgp-core` does
//! not need it.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod baseline;
pub mod evaluation;
pub mod paper;
pub mod synth;
