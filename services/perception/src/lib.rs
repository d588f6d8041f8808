//! The perception stage's library: `tracker:klt` for clicked targets, `detector:onnx` for semantic ones.

pub mod click;
pub mod detector;
pub mod ego;
pub mod klt;
pub mod node;
pub mod reacquire;
pub mod tracker;
