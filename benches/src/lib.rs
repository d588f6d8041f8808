//! The benchmarks of `svm bench`: each prints a table of numbers and ratios and, with
//! `--out`, writes JSON (and plots) — never a timed assertion, since these machines are noisy.
//!
//! - [`render`]: the simulated wrist camera's render time per frame.
//! - [`transport`]: one frame from one process to another, iceoryx2 against a Unix socket and
//!   TCP (the receiving side is the `svm-bench-transport-peer` binary).
//! - [`pipeline`]: the running pipeline — per-stage time, capture → command latency, servo
//!   jitter, drops, CPU.
//! - [`detector`]: the shipped (or any) detector on raw, inpainted and robot-free views.
//! - [`models`]: the inpainting backends (classical and learned) side by side on the same
//!   views: PSNR against the gripper-free render, the detector's hit rate, time per frame.
//! - [`swap`]: what a hot swap and a restart cost the running pipeline.

mod approach;
pub mod bridge;
pub mod detector;
pub mod models;
pub mod pipeline;
pub mod plots;
pub mod render;
pub mod swap;
pub mod trackers;
pub mod transport;
