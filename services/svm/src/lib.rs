//! The supervisor and evaluator behind the `svm` CLI.

pub mod bench_detector;
pub mod bench_pipeline;
pub mod bench_swap;
pub mod bench_transport;
pub mod episode;
pub mod eval;
pub mod faults;
pub mod picture;
pub mod pipeline;
pub mod plots;
pub mod status;
pub mod supervisor;
