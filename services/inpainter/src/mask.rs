//! The gripper mask: hand-drawn polygons in image coordinates, one set for the open gripper
//! (two fingers at the sides) and one for the closed gripper (the fingertips meet in the
//! middle), chosen by the reported gripper joint.

use serde::Deserialize;

/// Mask polygons as configured (`[inpainter.mask]` in the pipeline config).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaskConfig {
    /// Polygons covering the open gripper's fingers, as lists of [x, y] pixels.
    pub open: Vec<Vec<[f32; 2]>>,
    /// Polygons covering the closed gripper's fingers.
    pub closed: Vec<Vec<[f32; 2]>>,
    /// Gripper joint (rad) above which the gripper counts as open.
    pub open_above_rad: f64,
}

impl Default for MaskConfig {
    /// Drawn over the SG3 as the D405 sees it at 640×480, with a margin of about 15 px.
    fn default() -> Self {
        Self {
            open: vec![
                vec![
                    [0.0, 480.0],
                    [0.0, 355.0],
                    [40.0, 315.0],
                    [90.0, 258.0],
                    [150.0, 240.0],
                    [210.0, 262.0],
                    [222.0, 480.0],
                ],
                vec![
                    [492.0, 480.0],
                    [490.0, 250.0],
                    [560.0, 244.0],
                    [622.0, 285.0],
                    [640.0, 310.0],
                    [640.0, 480.0],
                ],
            ],
            closed: vec![vec![
                [165.0, 480.0],
                [245.0, 318.0],
                [298.0, 246.0],
                [372.0, 246.0],
                [432.0, 305.0],
                [535.0, 480.0],
            ]],
            open_above_rad: 0.15,
        }
    }
}

/// Rasterizes polygons into a `width × height` mask (255 inside, even-odd rule at pixel centres).
pub fn rasterize(polygons: &[Vec<[f32; 2]>], width: usize, height: usize) -> Vec<u8> {
    let mut mask = vec![0u8; width * height];
    for poly in polygons {
        if poly.len() < 3 {
            continue;
        }
        for y in 0..height {
            let py = y as f32;
            let mut xs: Vec<f32> = Vec::new();
            for i in 0..poly.len() {
                let a = poly[i];
                let b = poly[(i + 1) % poly.len()];
                if (a[1] <= py) != (b[1] <= py) {
                    xs.push(a[0] + (py - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                }
            }
            xs.sort_by(|p, q| p.total_cmp(q));
            for pair in xs.chunks_exact(2) {
                let x0 = pair[0].ceil().max(0.0) as usize;
                let x1 = (pair[1].floor() as i64).min(width as i64 - 1);
                if x1 >= x0 as i64 {
                    for x in x0..=x1 as usize {
                        mask[y * width + x] = 255;
                    }
                }
            }
        }
    }
    mask
}

/// The two rasterized masks, chosen by gripper state.
pub struct GripperMask {
    open: Vec<u8>,
    closed: Vec<u8>,
    open_above_rad: f64,
}

impl GripperMask {
    /// The masks of `config` rasterized at `width × height`.
    pub fn new(config: &MaskConfig, width: usize, height: usize) -> Self {
        Self {
            open: rasterize(&config.open, width, height),
            closed: rasterize(&config.closed, width, height),
            open_above_rad: config.open_above_rad,
        }
    }

    /// The mask for a gripper joint value.
    pub fn for_gripper(&self, gripper_rad: f64) -> &[u8] {
        if gripper_rad > self.open_above_rad {
            &self.open
        } else {
            &self.closed
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_polygon_fills_its_pixels() {
        let m = rasterize(
            &[vec![[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]]],
            10,
            10,
        );
        let inside = m.iter().filter(|&&v| v == 255).count();
        assert_eq!(inside, 4 * 5, "rows 2..=5, columns 2..=6");
        assert_eq!(m[3 * 10 + 4], 255);
        assert_eq!(m[8 * 10 + 8], 0);
    }

    #[test]
    fn default_masks_cover_the_bottom_not_the_centre() {
        let m = GripperMask::new(&MaskConfig::default(), 640, 480);
        for g in [0.4, 0.0] {
            let mask = m.for_gripper(g);
            assert_eq!(
                mask[240 * 640 + 320],
                0,
                "image centre unmasked (gripper {g})"
            );
            assert!(mask[200 * 640..].iter().take(640 * 40).all(|&v| v == 0));
            let bottom = mask[400 * 640..].iter().filter(|&&v| v > 0).count();
            assert!(
                bottom > 640 * 80 / 4,
                "gripper {g}: bottom covered {bottom}"
            );
        }
        assert_eq!(m.for_gripper(0.4)[460 * 640 + 20], 255, "open: left finger");
        assert_eq!(
            m.for_gripper(0.0)[460 * 640 + 340],
            255,
            "closed: fingertips in the middle"
        );
    }
}
