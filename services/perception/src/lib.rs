//! The perception stage's library: the `tracker:klt` backend for clicked targets.

pub mod ego;
pub mod klt;
pub mod tracker;
