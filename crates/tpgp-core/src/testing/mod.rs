//! Test support, behind the `testing` feature: models with random but valid parameters and
//! the straightforward reference step the real-time one is checked against. Benchmarks and
//! tests use them; a controller never does.

mod alloc;
mod naive;
mod random;

pub use alloc::{CountingAlloc, allocations};
pub use naive::{NaiveStep, step_naive, step_naive_with};
pub use random::{random_frames, random_model, random_training_positions};
