//! The perception stage's library: `tracker:klt` or `tracker:onnx` for clicked targets, `detector:onnx` for semantic ones.

pub mod click;
pub mod detector;
pub mod ego;
pub mod klt;
pub mod node;
pub mod onnx_tracker;
pub mod open_vocabulary;
pub mod reacquire;
pub mod tracker;
