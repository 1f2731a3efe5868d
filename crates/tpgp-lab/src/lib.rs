//! # tpgp-lab
//!
//! What tpgp is measured with, beside the method crate [`tpgp_core`] (what a controller runs):
//!
//! - [`synth`]: seeded synthetic demonstration sets of the paper's tasks, with held-out and
//!   out-of-distribution configurations;
//! - [`approach`]: a second generator, written apart from `synth` with another motion model
//!   (goals approached along a direction and dwelt on, grasp and place, tilted frames, mm);
//! - [`human`]: human demonstrations (the LASA shapes scripts/lasa.py exports) placed into
//!   two-frame tasks at any configuration;
//! - [`baseline`]: the paper's comparison method, TP-GMM with GMR tracked by an LQR
//!   (TPGMM-LQR), and its model file;
//! - [`evaluation`]: scoring a reproduction against a configuration, summaries and
//!   significance tests;
//! - [`paper`]: the paper's section V experiments as `tpgp bench paper` runs them;
//! - [`seeds`]: which generator seeds are dev, check and report seeds.
//!
//! The CLI and the Python wheel depend on this crate; a controller embedding `tpgp-core` does
//! not need it.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod approach;
pub mod baseline;
pub mod evaluation;
pub mod human;
pub mod paper;
pub mod seeds;
pub mod synth;
