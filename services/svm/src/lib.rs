//! The supervisor and evaluator behind the `svm` CLI.

pub mod episode;
pub mod picture;
pub mod pipeline;
pub mod status;
