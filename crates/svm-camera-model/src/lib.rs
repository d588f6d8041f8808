//! The one camera model of the project: a pinhole with the OpenCV pixel convention (pixel
//! centres at integer coordinates, x right, y down, z forward in the optical frame). The
//! lifter, the inpainter, perception and the simulator's renderer all project and
//! back-project through [`Pinhole`]; its intrinsics come from a frame's header
//! ([`Pinhole::from_header`]) or the simulated camera's spec.

use nalgebra::{Point3, Vector3};
use serde::Serialize;
use shm_types::{FrameHeader, Intrinsics};

/// Nearest depth (m) at which a point counts as in front of the camera: 1 mm, far inside
/// any depth camera's minimum range (the D405's is 7 cm), and far enough from zero that a
/// projection's derivatives (1/z²) stay finite in a fit.
pub const MIN_DEPTH_M: f64 = 1e-3;

/// A pinhole camera: image size and intrinsics (pixels).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pinhole {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point, x (pixels).
    pub cx: f64,
    /// Principal point, y (pixels).
    pub cy: f64,
}

impl Pinhole {
    /// The camera of a frame: its size and intrinsics.
    pub fn from_header(header: &FrameHeader) -> Self {
        Self::from_intrinsics(header.width, header.height, &header.intrinsics)
    }

    /// A `width × height` camera with the intrinsics of a message.
    pub fn from_intrinsics(width: u32, height: u32, k: &Intrinsics) -> Self {
        Self {
            width,
            height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }

    /// The intrinsics as a message carries them.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        }
    }

    /// The pixel (u, v) of a point in the optical frame; `None` unless it lies in front of
    /// the camera (z > [`MIN_DEPTH_M`]). The pixel may lie outside the image
    /// ([`Pinhole::contains`]).
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        (p.z > MIN_DEPTH_M).then(|| [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    /// The ray through `pixel` at unit depth: ((u − cx) / fx, (v − cy) / fy).
    #[inline]
    pub fn normalized(&self, [u, v]: [f64; 2]) -> [f64; 2] {
        [(u - self.cx) / self.fx, (v - self.cy) / self.fy]
    }

    /// The point at depth `z` (m, along the optical axis) seen at `pixel`.
    #[inline]
    pub fn backproject(&self, pixel: [f64; 2], z: f64) -> Point3<f64> {
        let [x, y] = self.normalized(pixel);
        Point3::new(x * z, y * z, z)
    }

    /// Whether a pixel position lies on the image (within half a pixel of its border
    /// pixels' centres).
    #[inline]
    pub fn contains(&self, [u, v]: [f64; 2]) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }

    /// The single-precision copy the per-pixel loops use (renderer, reprojection).
    pub fn to_f32(&self) -> PinholeF32 {
        PinholeF32 {
            fx: self.fx as f32,
            fy: self.fy as f32,
            cx: self.cx as f32,
            cy: self.cy as f32,
        }
    }
}

/// A [`Pinhole`]'s intrinsics in `f32`, for loops over every pixel or vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeF32 {
    /// Focal length along x (pixels).
    pub fx: f32,
    /// Focal length along y (pixels).
    pub fy: f32,
    /// Principal point, x (pixels).
    pub cx: f32,
    /// Principal point, y (pixels).
    pub cy: f32,
}

impl PinholeF32 {
    /// The pixel of a point in the optical frame; the caller checks that `p.z > 0`.
    #[inline]
    pub fn project(&self, p: &Vector3<f32>) -> [f32; 2] {
        [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAMERA: Pinhole = Pinhole {
        width: 640,
        height: 480,
        fx: 383.0,
        fy: 383.0,
        cx: 319.5,
        cy: 239.5,
    };

    #[test]
    fn projection_and_back_projection_are_inverse() {
        let p = Point3::new(0.03, -0.02, 0.4);
        let Some(px) = CAMERA.project(&p) else {
            panic!("in front of the camera")
        };
        let back = CAMERA.backproject(px, p.z);
        assert!((back - p).norm() < 1e-12, "{back}");
        let f = CAMERA.to_f32().project(&p.coords.cast::<f32>());
        assert!((f[0] as f64 - px[0]).abs() < 1e-3 && (f[1] as f64 - px[1]).abs() < 1e-3);
    }

    #[test]
    fn points_behind_the_camera_do_not_project_and_the_border_is_half_a_pixel_out() {
        assert_eq!(CAMERA.project(&Point3::new(0.0, 0.0, -0.1)), None);
        assert_eq!(CAMERA.project(&Point3::new(0.0, 0.0, 0.0)), None);
        assert_eq!(
            CAMERA.project(&Point3::new(0.0, 0.0, 1.0)),
            Some([319.5, 239.5])
        );
        assert!(CAMERA.contains([-0.5, -0.5]) && CAMERA.contains([639.4, 479.4]));
        assert!(!CAMERA.contains([639.5, 0.0]) && !CAMERA.contains([0.0, -0.6]));
    }

    #[test]
    fn a_frame_header_gives_its_camera() {
        let header = FrameHeader {
            width: 320,
            height: 240,
            intrinsics: CAMERA.intrinsics(),
            ..FrameHeader::default()
        };
        let camera = Pinhole::from_header(&header);
        assert_eq!((camera.width, camera.height, camera.fx), (320, 240, 383.0));
        assert_eq!(camera.intrinsics(), header.intrinsics);
    }
}
