//! The inpainter stage's library: the coarse, hand-made gripper mask (as in the paper, never
//! simulator truth) and the inpainting backends.

pub mod mask;
pub mod reproject;
