//! The `reproject` inpainter: the gripper painted out with what earlier frames saw behind it.
//!
//! Recent keyframes are kept with their camera poses (interpolated from robot state at each
//! capture time): a frame is kept when the camera has moved far enough from the newest kept
//! one to see something new behind the fingers ([`KeyframePolicy`]). Their unmasked pixels
//! with valid depth are forward-warped into the current view (z-buffered; the most recent
//! frame first, so newer content wins), filling the mask's pixels and their depth. What no
//! frame saw is filled by push-pull (Gortler et al., "The Lumigraph", 1996): the known pixels
//! around it are averaged down a pyramid, and each hole takes the upsampled coarser level, so
//! it gets a smooth blend of all its surroundings, near ones weighing most.

use std::collections::VecDeque;

use nalgebra::Isometry3;
use svm_camera_model::Pinhole;
use wide::{f32x4, CmpGe, CmpGt, CmpLt};

/// Which frames the [`Reprojector`] keeps. The fingers move with the camera, so a frame seen
/// from the pose of the newest kept one shows nothing new behind them: at 30 fps the ten most
/// recent frames span a third of a second and mostly repeat one view, while keyframes spaced
/// by camera motion span the look-around and the approach (and warping fewer near-duplicates
/// costs less). A frame is kept when the history is empty or the camera moved at least
/// `min_translation_m` or turned at least `min_rotation_rad` since the newest kept frame.
/// Both at 0 keep every frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyframePolicy {
    /// Camera translation since the newest kept frame (m).
    pub min_translation_m: f64,
    /// Camera rotation since the newest kept frame (rad).
    pub min_rotation_rad: f64,
}

impl KeyframePolicy {
    /// Every frame is kept: the ten most recent frames, as the paper.
    pub const EVERY_FRAME: Self = Self {
        min_translation_m: 0.0,
        min_rotation_rad: 0.0,
    };

    /// Whether a frame at `odom_from_current` joins a history whose newest frame is at
    /// `odom_from_newest` (`None`: the history is empty).
    pub fn keeps(
        &self,
        odom_from_newest: Option<&Isometry3<f64>>,
        odom_from_current: &Isometry3<f64>,
    ) -> bool {
        odom_from_newest.is_none_or(|odom_from_newest| {
            let newest_from_current = odom_from_newest.inverse() * odom_from_current;
            newest_from_current.translation.vector.norm() >= self.min_translation_m
                || newest_from_current.rotation.angle() >= self.min_rotation_rad
        })
    }
}

impl Default for KeyframePolicy {
    /// 2 cm or 0.05 rad: either moves the scene 20–25 px past the fingers at 30 cm, a strip
    /// the newer frames did not show (tuned with `svm bench models --views 150`).
    fn default() -> Self {
        Self {
            min_translation_m: 0.02,
            min_rotation_rad: 0.05,
        }
    }
}

/// A frame to paint: borrowed from the received sample, copied only when it is kept.
#[derive(Clone, Copy, Debug)]
pub struct FrameView<'a> {
    /// The camera's frame number.
    pub sequence: u64,
    /// RGB8, `camera.width` per row.
    pub rgb: &'a [u8],
    /// Depth in units of `depth_scale_m` (0 = none).
    pub depth: &'a [u16],
    /// The gripper mask used for it (non-zero = masked).
    pub mask: &'a [u8],
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
    /// The camera pose at capture.
    pub odom_from_camera: Isometry3<f64>,
}

impl FrameView<'_> {
    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.camera.width as usize
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.camera.height as usize
    }
}

/// A kept frame: a [`FrameView`]'s pixels, owned.
#[derive(Clone, Debug)]
pub struct KeptFrame {
    /// The camera's frame number.
    pub sequence: u64,
    /// RGB8, `camera.width` per row.
    pub rgb: Vec<u8>,
    /// Depth in units of `depth_scale_m` (0 = none).
    pub depth: Vec<u16>,
    /// The gripper mask used for it (non-zero = masked).
    pub mask: Vec<u8>,
    /// Metres per depth unit.
    pub depth_scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
    /// The camera pose at capture.
    pub odom_from_camera: Isometry3<f64>,
}

impl KeptFrame {
    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.camera.width as usize
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.camera.height as usize
    }

    /// Borrows the frame.
    pub fn view(&self) -> FrameView<'_> {
        FrameView {
            sequence: self.sequence,
            rgb: &self.rgb,
            depth: &self.depth,
            mask: &self.mask,
            depth_scale_m: self.depth_scale_m,
            camera: self.camera,
            odom_from_camera: self.odom_from_camera,
        }
    }

    /// Becomes a copy of `frame`, reusing this frame's buffers.
    fn copy_from(&mut self, frame: &FrameView<'_>) {
        let n = frame.width() * frame.height();
        self.sequence = frame.sequence;
        self.rgb.clear();
        self.rgb.extend_from_slice(&frame.rgb[..3 * n]);
        self.depth.clear();
        self.depth.extend_from_slice(&frame.depth[..n]);
        self.mask.clear();
        self.mask.extend_from_slice(&frame.mask[..n]);
        self.depth_scale_m = frame.depth_scale_m;
        self.camera = frame.camera;
        self.odom_from_camera = frame.odom_from_camera;
    }
}

/// What an inpainting did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InpaintReport {
    /// Pixels under the mask.
    pub masked: u32,
    /// Whether this frame joined the kept frames ([`KeyframePolicy`]).
    pub kept: bool,
    /// Masked pixels filled from kept frames.
    pub from_sources: u32,
    /// Masked pixels filled by the push-pull fill.
    pub by_fallback: u32,
    /// Kept frames that filled at least one pixel.
    pub sources_used: u32,
}

/// A pixel rectangle, `x0..x1` × `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelBox {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

impl PixelBox {
    /// The bounding box of the non-zero pixels of a `w`-wide mask; `None` if there are none.
    pub fn of_mask(mask: &[u8], w: usize) -> Option<Self> {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (y, row) in mask.chunks_exact(w.max(1)).enumerate() {
            let Some(first) = row.iter().position(|&m| m > 0) else {
                continue;
            };
            let last = row.iter().rposition(|&m| m > 0).unwrap_or(first);
            x0 = x0.min(first);
            x1 = x1.max(last + 1);
            y0 = y0.min(y);
            y1 = y + 1;
        }
        (x1 > x0 && y1 > y0).then_some(Self { x0, y0, x1, y1 })
    }

    /// The boxes of the groups of masked columns of a `w`-wide `mask` inside `self` (its
    /// box), split where at least `gap` columns in a row hold no masked pixel: the open
    /// gripper's two fingers are two boxes, not one spanning the unmasked middle.
    fn split_at_column_gaps(self, mask: &[u8], w: usize, gap: usize) -> Vec<Self> {
        self.parts(w, gap, |i| mask[i] > 0)
    }

    /// [`PixelBox::split_at_column_gaps`] for the pixels of `self` where `set` holds.
    fn parts(self, w: usize, gap: usize, set: impl Fn(usize) -> bool) -> Vec<Self> {
        let mut occupied = vec![false; self.x1 - self.x0];
        for r in self.rows(w) {
            for (o, i) in occupied.iter_mut().zip(r) {
                *o = *o || set(i);
            }
        }
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for (i, &o) in occupied.iter().enumerate() {
            if !o {
                continue;
            }
            let x = self.x0 + i;
            match runs.last_mut() {
                Some((_, end)) if x < *end + gap => *end = x + 1,
                _ => runs.push((x, x + 1)),
            }
        }
        runs.into_iter()
            .filter_map(|(x0, x1)| {
                let (mut y0, mut y1) = (usize::MAX, 0);
                for y in self.y0..self.y1 {
                    if (y * w + x0..y * w + x1).any(&set) {
                        y0 = y0.min(y);
                        y1 = y + 1;
                    }
                }
                (y1 > y0).then_some(Self { x0, y0, x1, y1 })
            })
            .collect()
    }

    /// The pixel indices of each row in a `w`-wide image.
    fn rows(self, w: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
        (self.y0..self.y1).map(move |y| y * w + self.x0..y * w + self.x1)
    }
}

/// The frame history and the warping, with buffers reused from frame to frame.
pub struct Reprojector {
    history: VecDeque<KeptFrame>,
    capacity: usize,
    keyframes: KeyframePolicy,
    zbuffer: Vec<f32>,
    filled: Vec<bool>,
    /// Which 2×2 splats can still paint a pixel (see [`SplatTargets`]).
    targets: SplatTargets,
    unseen: Vec<u8>,
    fill: PushPull,
    /// The current camera's rays, rebuilt when its intrinsics change.
    rays: Option<RayTables>,
}

/// Normalized image coordinates of each column and row of a camera: a pixel's ray is
/// (columns[x], rows[y], 1).
struct RayTables {
    camera: Pinhole,
    columns: Vec<f32>,
    rows: Vec<f32>,
}

impl RayTables {
    fn of(camera: Pinhole) -> Self {
        let normalized = |x: usize, y: usize| camera.normalized([x as f64, y as f64]);
        Self {
            camera,
            columns: (0..camera.width as usize)
                .map(|x| normalized(x, 0)[0] as f32)
                .collect(),
            rows: (0..camera.height as usize)
                .map(|y| normalized(0, y)[1] as f32)
                .collect(),
        }
    }
}

/// The current camera's projection, four points at a time.
struct Splat {
    fx: f32x4,
    fy: f32x4,
    cx: f32x4,
    cy: f32x4,
    width: f32x4,
    height: f32x4,
}

impl Splat {
    /// `camera`'s intrinsics and image size in every lane.
    fn of(camera: Pinhole) -> Self {
        let k = camera.to_f32();
        Self {
            fx: f32x4::splat(k.fx),
            fy: f32x4::splat(k.fy),
            cx: f32x4::splat(k.cx),
            cy: f32x4::splat(k.cy),
            width: f32x4::splat(camera.width as f32),
            height: f32x4::splat(camera.height as f32),
        }
    }

    /// The points' images (u, v, before flooring) and, as bits per lane, which points are in
    /// front of the camera (z > 1 cm) with a 2×2 splat that touches the image. Flooring keeps
    /// `u ≥ -1` and `u < width` (an integer) as they are, so the test reads the unfloored value.
    #[inline]
    fn project(&self, qx: f32x4, qy: f32x4, qz: f32x4) -> (f32x4, f32x4, u32) {
        let inv_z = f32x4::ONE / qz;
        let u = self.fx * qx * inv_z + self.cx;
        let v = self.fy * qy * inv_z + self.cy;
        let minus_one = f32x4::splat(-1.0);
        let lands = qz.cmp_gt(f32x4::splat(0.01))
            & u.cmp_ge(minus_one)
            & v.cmp_ge(minus_one)
            & u.cmp_lt(self.width)
            & v.cmp_lt(self.height);
        (u, v, lands.move_mask() as u32)
    }
}

impl Reprojector {
    /// Keeps `capacity` frames (the paper: 10).
    pub fn new(capacity: usize) -> Self {
        Self {
            history: VecDeque::with_capacity(capacity),
            capacity: capacity.max(1),
            keyframes: KeyframePolicy::default(),
            zbuffer: Vec::new(),
            filled: Vec::new(),
            targets: SplatTargets::default(),
            unseen: Vec::new(),
            fill: PushPull::default(),
            rays: None,
        }
    }

    /// Keeps frames by `policy` instead of [`KeyframePolicy::default`].
    pub fn with_keyframes(mut self, policy: KeyframePolicy) -> Self {
        self.keyframes = policy;
        self
    }

    /// Fills the masked pixels of a `w`-wide image by push-pull alone, no kept frame read,
    /// with this reprojector's buffers (the `onnx` backend's depth); returns how many it
    /// filled.
    pub fn fill_holes(&mut self, mask: &[u8], w: usize, rgb: &mut [u8], depth: &mut [u16]) -> u32 {
        self.filled.clear();
        self.filled.resize(mask.len(), false);
        let mask_box = PixelBox::of_mask(mask, w);
        self.fill
            .fill(mask, w, mask_box, &mut self.filled, rgb, depth)
    }

    /// Forgets every kept frame (a new task: see [`crate::GoalWatch`]).
    pub fn clear(&mut self) {
        self.history.clear();
    }

    /// The masked pixels of the last [`Reprojector::inpaint`] that no kept frame saw (255;
    /// the push-pull fill painted them), one byte per pixel.
    pub fn unseen(&self) -> &[u8] {
        &self.unseen
    }

    /// Sequence numbers of the kept frames, most recent first.
    pub fn sources(&self) -> Vec<u64> {
        self.history.iter().rev().map(|f| f.sequence).collect()
    }

    /// Paints the masked pixels of `current` (rgb and depth, in place) from the kept frames,
    /// then keeps a copy of `current` (as received, before painting) for the frames after it
    /// if it is a keyframe ([`KeyframePolicy`]).
    ///
    /// The work is bounded by the mask: only the source pixels that can land in the mask's
    /// box are warped, and only the box is frozen, scanned and filled.
    pub fn inpaint(
        &mut self,
        current: &FrameView<'_>,
        rgb: &mut [u8],
        depth: &mut [u16],
    ) -> InpaintReport {
        let (w, h) = (current.width(), current.height());
        let n = w * h;
        let mask = &current.mask[..n];
        let mask_box = PixelBox::of_mask(mask, w);
        let mut report = InpaintReport {
            masked: mask_box.map_or(0, |b| {
                b.rows(w)
                    .map(|r| mask[r].iter().filter(|&&m| m > 0).count() as u32)
                    .sum()
            }),
            ..InpaintReport::default()
        };
        // Only the mask's box is ever written; the rest stays at its reset value.
        self.zbuffer.clear();
        self.zbuffer.resize(n, f32::INFINITY);
        self.filled.clear();
        self.filled.resize(n, false);
        if self
            .rays
            .as_ref()
            .is_none_or(|r| r.camera != current.camera)
        {
            self.rays = Some(RayTables::of(current.camera));
        }
        let mut filled_count = 0u32;
        if let Some(mask_box) = mask_box {
            filled_count = self.warp_sources(current, mask_box, rgb, depth, &mut report);
        }
        report.from_sources = filled_count;
        // What no kept frame saw: the push-pull fill paints it, and it is kept as
        // `unseen` for a model to paint over (`reproject+onnx`).
        self.unseen.clear();
        self.unseen.resize(n, 0);
        if let Some(b) = mask_box {
            for r in b.rows(w) {
                for ((u, &m), &f) in self.unseen[r.clone()]
                    .iter_mut()
                    .zip(&mask[r.clone()])
                    .zip(&self.filled[r])
                {
                    *u = if m > 0 && !f { 255 } else { 0 };
                }
            }
        }
        report.by_fallback = self
            .fill
            .fill(mask, w, mask_box, &mut self.filled, rgb, depth);

        report.kept = self.keyframes.keeps(
            self.history.back().map(|newest| &newest.odom_from_camera),
            &current.odom_from_camera,
        );
        if !report.kept {
            return report;
        }
        // The oldest frame's buffers become the newest's: no allocation once the history
        // is full.
        let recycled = if self.history.len() >= self.capacity {
            self.history.pop_front()
        } else {
            None
        };
        let mut kept = recycled.unwrap_or_else(|| KeptFrame {
            sequence: 0,
            rgb: Vec::new(),
            depth: Vec::new(),
            mask: Vec::new(),
            depth_scale_m: current.depth_scale_m,
            camera: current.camera,
            odom_from_camera: current.odom_from_camera,
        });
        kept.copy_from(current);
        self.history.push_back(kept);
        report
    }

    /// Warps the kept frames into the mask of `current`, newest first; returns how many masked
    /// pixels they filled.
    fn warp_sources(
        &mut self,
        current: &FrameView<'_>,
        mask_box: PixelBox,
        rgb: &mut [u8],
        depth: &mut [u16],
        report: &mut InpaintReport,
    ) -> u32 {
        let (w, h) = (current.width(), current.height());
        let mask = current.mask;
        let camera_from_odom = current.odom_from_camera.inverse();
        let splat = Splat::of(current.camera);
        let depth_range = depth_range(current);
        let units_per_m = 1.0 / current.depth_scale_m as f32;
        let mut parts = mask_box.split_at_column_gaps(mask, w, 16);
        self.targets.rebuild(mask, &self.filled, w, h, mask_box);
        let mut filled_count = 0u32;
        for source in self.history.iter().rev() {
            if source.width() != w || source.height() != h {
                continue;
            }
            if filled_count >= report.masked {
                break;
            }
            let source = source.view();
            // Only the source pixels that can land in the mask: each part's bounding box seen
            // from the source at the nearest and farthest depth of the scene, plus a margin.
            // Windows that overlap warp the overlap twice; the second splat of a pixel never
            // passes the z-test, so that costs time only.
            let windows: Vec<PixelBox> = parts
                .iter()
                .filter_map(|&part| {
                    source_window(part, depth_range, current, &source, &camera_from_odom)
                })
                .collect();
            if windows.is_empty() {
                continue;
            }
            let current_from_source = (camera_from_odom * source.odom_from_camera).cast::<f32>();
            let rotation = current_from_source.rotation.to_rotation_matrix();
            let r = rotation.matrix();
            let t = current_from_source.translation.vector;
            // A source pixel's point is z · (x_n, y_n, 1): its image is z · ray + t with
            // ray = R (x_n, y_n, 1), a row term plus a column term.
            let (r0, r1, r2) = (r.column(0), r.column(1), r.column(2));
            let scale = source.depth_scale_m as f32;
            // The tables are the current camera's; a source with other intrinsics gets its own.
            let own_rays;
            let rays = match self.rays.as_ref().filter(|r| r.camera == source.camera) {
                Some(rays) => rays,
                None => {
                    own_rays = RayTables::of(source.camera);
                    &own_rays
                }
            };
            let (columns, rows) = (&rays.columns, &rays.rows);
            let mut used = false;
            // Pixels of this frame that land in the mask are z-buffered among themselves;
            // pixels already filled by a newer frame (z frozen at -inf) are kept.
            for window in windows {
                let window_rows = (window.y0..window.y1).zip(&rows[window.y0..window.y1]);
                for (y, &row_n) in window_rows {
                    let row_ray = r1 * row_n + r2;
                    let base = y * w;
                    // Four source pixels at a time: their points and images in SIMD (the same
                    // operations in the same order as one at a time), the splat per pixel.
                    for x in (window.x0..window.x1).step_by(4) {
                        let lanes = (window.x1 - x).min(4);
                        let mut z = [0.0f32; 4];
                        let mut column_n = [0.0f32; 4];
                        let mut valid = 0u32;
                        for lane in 0..lanes {
                            let i = base + x + lane;
                            let d = source.depth[i];
                            if d != 0 && source.mask[i] == 0 {
                                z[lane] = d as f32 * scale;
                                valid |= 1 << lane;
                            }
                            column_n[lane] = columns[x + lane];
                        }
                        if valid == 0 {
                            continue;
                        }
                        let column_n = f32x4::from(column_n);
                        let z = f32x4::from(z);
                        let qx = (f32x4::splat(r0.x) * column_n + row_ray.x) * z + t.x;
                        let qy = (f32x4::splat(r0.y) * column_n + row_ray.y) * z + t.y;
                        let qz = (f32x4::splat(r0.z) * column_n + row_ray.z) * z + t.z;
                        let (u, v, landed) = splat.project(qx, qy, qz);
                        let mut lands = valid & landed;
                        if lands == 0 {
                            continue;
                        }
                        let (u, v, qz) = (u.to_array(), v.to_array(), qz.to_array());
                        while lands != 0 {
                            let lane = lands.trailing_zeros() as usize;
                            lands &= lands - 1;
                            let i = base + x + lane;
                            let q_z = qz[lane];
                            // A 2×2 splat: the view moves closer during an approach, and
                            // single-pixel splats would leave cracks when the surface is
                            // magnified.
                            let (u0, v0) = (u[lane].floor() as isize, v[lane].floor() as isize);
                            if !self.targets.reachable(u0, v0) {
                                continue;
                            }
                            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                                let (uu, vv) = (u0 + du, v0 + dv);
                                if uu < 0 || vv < 0 || uu >= w as isize || vv >= h as isize {
                                    continue;
                                }
                                let j = vv as usize * w + uu as usize;
                                if mask[j] == 0 || q_z >= self.zbuffer[j] {
                                    continue;
                                }
                                self.zbuffer[j] = q_z;
                                rgb[3 * j..3 * j + 3]
                                    .copy_from_slice(&source.rgb[3 * i..3 * i + 3]);
                                depth[j] =
                                    (q_z * units_per_m).round().clamp(1.0, u16::MAX as f32) as u16;
                                if !self.filled[j] {
                                    self.filled[j] = true;
                                    filled_count += 1;
                                }
                                used = true;
                            }
                        }
                    }
                }
            }
            // Freeze what this frame filled: older frames only fill what is still empty.
            // Frozen pixels are -inf, so no depth is ever nearer.
            for r in mask_box.rows(w) {
                for (z, &f) in self.zbuffer[r.clone()].iter_mut().zip(&self.filled[r]) {
                    if f {
                        *z = f32::NEG_INFINITY;
                    }
                }
            }
            if used {
                report.sources_used += 1;
                // The older frames only need to reach what is still empty: their windows
                // shrink with it.
                let filled = &self.filled;
                parts = mask_box.parts(w, 16, |i| mask[i] > 0 && !filled[i]);
                self.targets.rebuild(mask, filled, w, h, mask_box);
            }
        }
        filled_count
    }
}

/// For each 2×2 splat of a `w`×`h` image, whether it covers a pixel that a source can still
/// paint (masked, and not filled by a newer source): one load instead of four bounds, mask
/// and z tests for the many warped pixels that land outside the mask. The splat whose
/// top-left pixel is (u0, v0), u0 ∈ [-1, w), v0 ∈ [-1, h), is entry (v0 + 1)·(w + 1) + u0 + 1.
#[derive(Default)]
struct SplatTargets {
    reachable: Vec<bool>,
    /// Scratch rows of the rebuild.
    paintable: Vec<bool>,
    previous: Vec<bool>,
    current: Vec<bool>,
    stride: usize,
    /// The rows of `reachable` that may hold a `true`: one per row of the mask box, and one
    /// more.
    rows: std::ops::Range<usize>,
}

impl SplatTargets {
    /// The splats that reach a pixel of `mask_box` that is masked and not yet `filled`.
    fn rebuild(&mut self, mask: &[u8], filled: &[bool], w: usize, h: usize, mask_box: PixelBox) {
        let stride = w + 1;
        if self.stride != stride || self.reachable.len() != stride * (h + 1) {
            self.stride = stride;
            self.reachable.clear();
            self.reachable.resize(stride * (h + 1), false);
        } else {
            self.reachable[self.rows.start * stride..self.rows.end * stride].fill(false);
        }
        // Pixel (x, y) is painted by the splats at (x - 1 ..= x, y - 1 ..= y): entry column e
        // covers pixel columns e - 1 and e, entry row r pixel rows r - 1 and r. Row by row, as
        // ORs of neighbours (no scatter, so the loops vectorize): the paintable pixels of a
        // row, their pairs along the row, then the pairs of those rows.
        let PixelBox { x0, y0, x1, y1 } = mask_box;
        let columns = x1 - x0 + 1;
        let (paintable, previous, current) =
            (&mut self.paintable, &mut self.previous, &mut self.current);
        paintable.resize(x1 - x0, false);
        previous.clear();
        previous.resize(columns, false);
        current.resize(columns, false);
        for r in y0..=y1 {
            if r < y1 {
                let row = r * w + x0..r * w + x1;
                for ((p, &m), &f) in paintable
                    .iter_mut()
                    .zip(&mask[row.clone()])
                    .zip(&filled[row])
                {
                    *p = m > 0 && !f;
                }
                current[0] = paintable[0];
                for k in 1..columns - 1 {
                    current[k] = paintable[k - 1] | paintable[k];
                }
                current[columns - 1] = paintable[columns - 2];
            } else {
                current.fill(false);
            }
            let entries = &mut self.reachable[r * stride + x0..r * stride + x0 + columns];
            for ((e, &a), &b) in entries.iter_mut().zip(previous.iter()).zip(current.iter()) {
                *e = a | b;
            }
            std::mem::swap(previous, current);
        }
        self.rows = y0..y1 + 1;
    }

    /// Whether the splat with top-left pixel (u0, v0) can paint; u0 ∈ [-1, w), v0 ∈ [-1, h).
    #[inline]
    fn reachable(&self, u0: isize, v0: isize) -> bool {
        self.reachable[(v0 + 1) as usize * self.stride + (u0 + 1) as usize]
    }
}

/// The nearest and farthest valid depth (m) of a frame's unmasked pixels.
fn depth_range(frame: &FrameView<'_>) -> (f64, f64) {
    // In depth units: integer min/max over the frame, one conversion at the end.
    let (mut lo, mut hi) = (u16::MAX, 0u16);
    for (&d, &m) in frame.depth.iter().zip(frame.mask) {
        if d > 0 && m == 0 {
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    if hi == 0 {
        (0.07, 1.0)
    } else {
        (
            lo as f64 * frame.depth_scale_m,
            hi as f64 * frame.depth_scale_m,
        )
    }
}

/// The window of `source` whose pixels can warp into the `mask_box` of `current`: the box's
/// corners back-projected at both ends of the depth range, seen from the source, plus 8 px.
fn source_window(
    mask_box: PixelBox,
    (near, far): (f64, f64),
    current: &FrameView<'_>,
    source: &FrameView<'_>,
    camera_from_odom: &Isometry3<f64>,
) -> Option<PixelBox> {
    let source_from_current = source.odom_from_camera.inverse() * camera_from_odom.inverse();
    let (k, ks) = (current.camera, source.camera);
    let PixelBox {
        x0: bx0,
        y0: by0,
        x1: bx1,
        y1: by1,
    } = mask_box;
    let (mut u0, mut v0, mut u1, mut v1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in [(bx0, by0), (bx1, by0), (bx0, by1), (bx1, by1)] {
        for z in [near, far] {
            let q = source_from_current * k.backproject([x as f64, y as f64], z);
            let projected = ks.project(&q).filter(|_| q.z > 0.01);
            let Some([u, v]) = projected else {
                // Behind the source camera: no bound from this corner, use the whole frame.
                return Some(PixelBox {
                    x0: 0,
                    y0: 0,
                    x1: source.width(),
                    y1: source.height(),
                });
            };
            u0 = u0.min(u);
            v0 = v0.min(v);
            u1 = u1.max(u);
            v1 = v1.max(v);
        }
    }
    let clamp = |a: f64, n: usize| (a.max(0.0) as usize).min(n);
    let (x0, y0) = (
        clamp(u0 - 8.0, source.width()),
        clamp(v0 - 8.0, source.height()),
    );
    let (x1, y1) = (
        clamp(u1 + 9.0, source.width()),
        clamp(v1 + 9.0, source.height()),
    );
    (x1 > x0 && y1 > y0).then_some(PixelBox { x0, y0, x1, y1 })
}

/// Fills the pixels of `mask` (non-zero) not yet `filled` in a `w`-wide image, rgb and
/// depth, by push-pull from the known pixels around them; returns how many it filled.
pub fn fill_holes(
    mask: &[u8],
    w: usize,
    filled: &mut [bool],
    rgb: &mut [u8],
    depth: &mut [u16],
) -> u32 {
    let mask_box = PixelBox::of_mask(mask, w);
    PushPull::default().fill(mask, w, mask_box, filled, rgb, depth)
}

/// Known pixels around the mask's box that the push-pull fill reads (px).
const PUSH_PULL_MARGIN: usize = 16;

/// The push-pull fill (Gortler et al., "The Lumigraph", 1996) with its buffers, kept across
/// frames: the known pixels are averaged down a pyramid (pull), and each level's holes take
/// the bilinearly upsampled coarser level (push). Colour and depth are lanes of one `f32x4`
/// (r, g, b, depth) with their own weights: a known pixel without depth adds colour only.
#[derive(Default)]
struct PushPull {
    /// Finest first: the region around the mask's box, then halved until one cell.
    levels: Vec<PyramidLevel>,
}

#[derive(Default)]
struct PyramidLevel {
    w: usize,
    h: usize,
    /// The mean of the known pixels a cell covers, per lane.
    value: Vec<f32x4>,
    /// How much of the cell is known, per lane, at most 1.
    weight: Vec<f32x4>,
}

impl PyramidLevel {
    /// `w`×`h` cells; their contents are stale until the pull writes every one.
    fn resize(&mut self, w: usize, h: usize) {
        self.w = w;
        self.h = h;
        self.value.resize(w * h, f32x4::ZERO);
        self.weight.resize(w * h, f32x4::ZERO);
    }
}

impl PushPull {
    /// [`fill_holes`] over the pixels of `mask_box` (every masked pixel lies in it).
    fn fill(
        &mut self,
        mask: &[u8],
        w: usize,
        mask_box: Option<PixelBox>,
        filled: &mut [bool],
        rgb: &mut [u8],
        depth: &mut [u16],
    ) -> u32 {
        let Some(b) = mask_box else {
            return 0;
        };
        let h = filled.len() / w.max(1);
        let region = PixelBox {
            x0: b.x0.saturating_sub(PUSH_PULL_MARGIN),
            y0: b.y0.saturating_sub(PUSH_PULL_MARGIN),
            x1: (b.x1 + PUSH_PULL_MARGIN).min(w),
            y1: (b.y1 + PUSH_PULL_MARGIN).min(h),
        };
        let (rw, rh) = (region.x1 - region.x0, region.y1 - region.y0);
        // The pyramid's sizes: halved (rounded up) until one cell.
        let mut sizes = vec![(rw, rh)];
        while let Some(&(lw, lh)) = sizes.last().filter(|&&(lw, lh)| lw > 1 || lh > 1) {
            sizes.push((lw.div_ceil(2), lh.div_ceil(2)));
        }
        self.levels.resize_with(sizes.len(), PyramidLevel::default);
        for (level, &(lw, lh)) in self.levels.iter_mut().zip(&sizes) {
            level.resize(lw, lh);
        }
        // Level 0: the known pixels, the holes at weight 0.
        let one = f32x4::ONE;
        let colour_only = f32x4::from([1.0, 1.0, 1.0, 0.0]);
        {
            let level = &mut self.levels[0];
            for y in 0..rh {
                let row = (region.y0 + y) * w + region.x0;
                for x in 0..rw {
                    let i = row + x;
                    let (value, weight) = if mask[i] > 0 && !filled[i] {
                        (f32x4::ZERO, f32x4::ZERO)
                    } else {
                        let d = depth[i];
                        let value = f32x4::from([
                            rgb[3 * i] as f32,
                            rgb[3 * i + 1] as f32,
                            rgb[3 * i + 2] as f32,
                            d as f32,
                        ]);
                        (value, if d > 0 { one } else { colour_only })
                    };
                    level.value[y * rw + x] = value;
                    level.weight[y * rw + x] = weight;
                }
            }
        }
        // Pull: each cell the weighted mean of its (up to) four children, its weight their sum
        // clamped to 1.
        for k in 1..self.levels.len() {
            let (fine, coarse) = self.levels.split_at_mut(k);
            let (fine, coarse) = (&fine[k - 1], &mut coarse[0]);
            for y in 0..coarse.h {
                for x in 0..coarse.w {
                    let (mut sum, mut total) = (f32x4::ZERO, f32x4::ZERO);
                    for cy in 2 * y..(2 * y + 2).min(fine.h) {
                        for cx in 2 * x..(2 * x + 2).min(fine.w) {
                            let j = cy * fine.w + cx;
                            sum += fine.value[j] * fine.weight[j];
                            total += fine.weight[j];
                        }
                    }
                    let known = total.cmp_gt(f32x4::ZERO);
                    let i = y * coarse.w + x;
                    coarse.value[i] = known.blend(sum / total.max(f32x4::splat(1e-6)), f32x4::ZERO);
                    coarse.weight[i] = total.min(one);
                }
            }
        }
        // Push: from the coarsest level down, each cell blends in the coarser level's
        // bilinear value by how much of it is unknown.
        for k in (0..self.levels.len() - 1).rev() {
            let (fine, coarse) = self.levels.split_at_mut(k + 1);
            let (fine, coarse) = (&mut fine[k], &coarse[0]);
            // A fine cell's centre in coarse cells: x / 2 - 0.25; its two coarse neighbours
            // and the weight of the nearer (0.75).
            let taps = |x: usize, n: usize| {
                let near = x / 2;
                let far = if x.is_multiple_of(2) {
                    near.saturating_sub(1)
                } else {
                    (near + 1).min(n - 1)
                };
                (near, far)
            };
            for y in 0..fine.h {
                let (ny, fy) = taps(y, coarse.h);
                for x in 0..fine.w {
                    let i = y * fine.w + x;
                    let wgt = fine.weight[i];
                    if wgt.cmp_ge(one).move_mask() == 0b1111 {
                        continue;
                    }
                    let (nx, fx) = taps(x, coarse.w);
                    let at = |cx: usize, cy: usize| coarse.value[cy * coarse.w + cx];
                    let up = (at(nx, ny) * f32x4::splat(0.5625)
                        + at(fx, ny) * f32x4::splat(0.1875))
                        + (at(nx, fy) * f32x4::splat(0.1875) + at(fx, fy) * f32x4::splat(0.0625));
                    fine.value[i] = fine.value[i] * wgt + up * (one - wgt);
                    fine.weight[i] = one;
                }
            }
        }
        let level = &self.levels[0];
        let mut count = 0;
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                let i = y * w + x;
                if mask[i] == 0 || filled[i] {
                    continue;
                }
                let v = level.value[(y - region.y0) * rw + (x - region.x0)].to_array();
                for c in 0..3 {
                    rgb[3 * i + c] = v[c].round().clamp(0.0, 255.0) as u8;
                }
                depth[i] = v[3].round().clamp(0.0, u16::MAX as f32) as u16;
                filled[i] = true;
                count += 1;
            }
        }
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

    const W: usize = 160;
    const H: usize = 120;

    #[test]
    fn four_points_project_as_one_at_a_time() {
        let (fx, fy, cx, cy) = (100.0f32, 90.0f32, 80.0f32, 60.0f32);
        let splat = Splat::of(Pinhole {
            fy: fy as f64,
            ..camera()
        });
        // In view, behind the camera, just left of the image (a splat still touches column 0),
        // past the right edge, below the bottom edge, too near, on the border rows.
        let points = [
            [0.01f32, -0.02, 0.5],
            [0.1, 0.1, -0.3],
            [-0.8099, 0.0, 1.0],
            [0.81, 0.0, 1.0],
            [0.0, 0.67, 1.0],
            [0.0, 0.0, 0.009],
            [-0.8, -0.6, 1.0],
            [0.79, 0.66, 1.0],
        ];
        for chunk in points.chunks(4) {
            let lane = |c: usize| f32x4::from([chunk[0][c], chunk[1][c], chunk[2][c], chunk[3][c]]);
            let (u, v, lands) = splat.project(lane(0), lane(1), lane(2));
            let (u, v) = (u.to_array(), v.to_array());
            for (l, q) in chunk.iter().enumerate() {
                // The scalar warp's test: floored image, then the splat's bounds.
                let inv_z = 1.0 / q[2];
                let su = (fx * q[0] * inv_z + cx).floor();
                let sv = (fy * q[1] * inv_z + cy).floor();
                let scalar_lands =
                    q[2] > 0.01 && su >= -1.0 && sv >= -1.0 && su < W as f32 && sv < H as f32;
                assert_eq!(lands & (1 << l) != 0, scalar_lands, "point {q:?}");
                if scalar_lands {
                    assert_eq!((u[l].floor(), v[l].floor()), (su, sv), "point {q:?}");
                }
            }
        }
    }

    fn camera() -> Pinhole {
        Pinhole {
            width: W as u32,
            height: H as u32,
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
        }
    }

    /// A textured wall at z = 0.5 m in odom, seen from `odom_from_camera`.
    fn render(odom_from_camera: Isometry3<f64>) -> (Vec<u8>, Vec<u16>) {
        let k = camera();
        let mut rgb = vec![0u8; 3 * W * H];
        let mut depth = vec![0u16; W * H];
        for y in 0..H {
            for x in 0..W {
                let [nx, ny] = k.normalized([x as f64, y as f64]);
                let dir = odom_from_camera.rotation * Vector3::new(nx, ny, 1.0);
                let o = odom_from_camera.translation.vector;
                let t = (0.5 - o.z) / dir.z;
                let p = o + dir * t;
                let c = (((p.x * 60.0).sin() + (p.y * 45.0).cos()) * 60.0 + 128.0) as u8;
                let i = y * W + x;
                rgb[3 * i..3 * i + 3].copy_from_slice(&[c, c / 2, 255 - c]);
                let z_cam = (odom_from_camera.inverse() * Point3::from(p)).z;
                depth[i] = (z_cam / 1e-4).round() as u16;
            }
        }
        (rgb, depth)
    }

    fn frame(seq: u64, pose: Isometry3<f64>, mask: Vec<u8>) -> KeptFrame {
        let (rgb, depth) = render(pose);
        KeptFrame {
            sequence: seq,
            rgb,
            depth,
            mask,
            depth_scale_m: 1e-4,
            camera: camera(),
            odom_from_camera: pose,
        }
    }

    #[test]
    fn a_known_pose_change_is_reconstructed_inside_the_mask() {
        let mut r = Reprojector::new(10);
        let no_mask = vec![0u8; W * H];
        let a = Isometry3::identity();
        let b = Isometry3::from_parts(
            Translation3::new(0.02, -0.015, 0.03),
            UnitQuaternion::from_euler_angles(0.02, -0.03, 0.01),
        );
        r.inpaint(
            &frame(1, a, no_mask.clone()).view(),
            &mut vec![0; 3 * W * H],
            &mut vec![0; W * H],
        );
        // The gripper covers the bottom middle of the second view.
        let mut mask = vec![0u8; W * H];
        for y in 70..H {
            for x in 50..110 {
                mask[y * W + x] = 255;
            }
        }
        let current = frame(2, b, mask.clone());
        let (truth_rgb, truth_depth) = (current.rgb.clone(), current.depth.clone());
        let mut rgb = current.rgb.clone();
        let mut depth = current.depth.clone();
        for i in 0..W * H {
            if mask[i] > 0 {
                rgb[3 * i..3 * i + 3].copy_from_slice(&[0, 0, 0]);
                depth[i] = 0;
            }
        }
        let report = r.inpaint(&current.view(), &mut rgb, &mut depth);
        assert_eq!(report.masked, 60 * 50);
        assert!(
            report.from_sources as f64 > 0.9 * report.masked as f64,
            "{report:?}"
        );
        assert_eq!(report.sources_used, 1);
        assert_eq!(
            report.from_sources + report.by_fallback,
            report.masked,
            "every masked pixel is filled"
        );
        let (mut err, mut derr) = (0.0, 0.0);
        for i in 0..W * H {
            if mask[i] > 0 {
                err += (rgb[3 * i] as f64 - truth_rgb[3 * i] as f64).abs();
                derr += (depth[i] as f64 - truth_depth[i] as f64).abs() * 1e-4;
            }
        }
        let n = report.masked as f64;
        // Nearest-pixel forward warping of a texture with ~25 px periods: a few levels.
        assert!(err / n < 12.0, "mean colour error {} levels", err / n);
        assert!(derr / n < 0.002, "mean depth error {} m", derr / n);
    }

    #[test]
    fn a_frame_joins_the_history_only_when_the_camera_moved() {
        let pose = |x: f64, yaw: f64| {
            Isometry3::from_parts(
                Translation3::new(x, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            )
        };
        let paint = |r: &mut Reprojector, sequence: u64, pose: Isometry3<f64>| {
            let f = frame(sequence, pose, vec![0u8; W * H]);
            let (mut rgb, mut depth) = (f.rgb.clone(), f.depth.clone());
            r.inpaint(&f.view(), &mut rgb, &mut depth).kept
        };
        let mut r = Reprojector::new(10);
        assert!(paint(&mut r, 1, pose(0.0, 0.0)), "the first frame is kept");
        assert!(!paint(&mut r, 2, pose(0.019, 0.0)), "moved under 2 cm");
        assert!(!paint(&mut r, 3, pose(0.0, 0.049)), "turned under 0.05 rad");
        assert!(paint(&mut r, 4, pose(0.021, 0.0)));
        assert!(
            !paint(&mut r, 5, pose(0.03, 0.0)),
            "measured from the newest kept frame, not the first"
        );
        assert!(paint(&mut r, 6, pose(0.021, 0.051)));
        assert_eq!(r.sources(), vec![6, 4, 1]);

        let mut every = Reprojector::new(2).with_keyframes(KeyframePolicy::EVERY_FRAME);
        for sequence in 1..=3 {
            assert!(paint(&mut every, sequence, pose(0.0, 0.0)));
        }
        assert_eq!(every.sources(), vec![3, 2], "the two most recent");
    }

    #[test]
    fn what_no_frame_saw_is_filled_from_its_surroundings() {
        let mut r = Reprojector::new(10);
        let mut mask = vec![0u8; W * H];
        for y in 40..80 {
            for x in 60..100 {
                mask[y * W + x] = 255;
            }
        }
        let current = frame(1, Isometry3::identity(), mask.clone());
        let mut rgb = current.rgb.clone();
        let mut depth = current.depth.clone();
        let report = r.inpaint(&current.view(), &mut rgb, &mut depth);
        assert_eq!(report.from_sources, 0);
        assert_eq!(report.by_fallback, report.masked);
        // Depth of a flat wall is filled close to the truth.
        let i = 60 * W + 80;
        assert!((depth[i] as f64 * 1e-4 - 0.5).abs() < 0.01, "{}", depth[i]);
    }

    #[test]
    fn push_pull_blends_the_surroundings_nearest_first() {
        let (w, h) = (64, 48);
        // Red on the left, blue on the right; the left half's top rows have no depth.
        let mut rgb = vec![0u8; 3 * w * h];
        let mut depth = vec![5000u16; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                rgb[3 * i..3 * i + 3].copy_from_slice(if x < 32 {
                    &[200, 0, 0]
                } else {
                    &[0, 0, 200]
                });
                if x < 32 && y < 20 {
                    depth[i] = 0;
                }
            }
        }
        let mut mask = vec![0u8; w * h];
        for y in 16..32 {
            for x in 12..52 {
                mask[y * w + x] = 255;
            }
        }
        let (before_rgb, before_depth) = (rgb.clone(), depth.clone());
        let mut filled = vec![false; w * h];
        let count = fill_holes(&mask, w, &mut filled, &mut rgb, &mut depth);
        assert_eq!(count, 40 * 16);
        for i in 0..w * h {
            if mask[i] == 0 {
                assert_eq!(rgb[3 * i..3 * i + 3], before_rgb[3 * i..3 * i + 3]);
                assert_eq!(depth[i], before_depth[i]);
            } else {
                assert!(filled[i]);
                // Pixels without depth add colour only: the filled depth stays the wall's.
                assert!(depth[i].abs_diff(5000) <= 1, "depth {}", depth[i]);
            }
        }
        let at = |x: usize, y: usize| &rgb[3 * (y * w + x)..3 * (y * w + x) + 3];
        let (left, right, middle) = (at(13, 24), at(50, 24), at(31, 24));
        assert!(left[0] > 150 && left[2] < 50, "left edge {left:?}");
        assert!(right[2] > 150 && right[0] < 50, "right edge {right:?}");
        assert!(
            middle[0] > 50 && middle[2] > 50,
            "a blend in the middle {middle:?}"
        );
    }

    #[test]
    fn the_open_grippers_fingers_are_two_boxes_and_the_closed_one_is_one() {
        let masks = crate::mask::GripperMask::new(&crate::mask::MaskConfig::default(), 640, 480);
        for (gripper, parts) in [(0.5, 2), (0.0, 1)] {
            let mask = masks.for_gripper(gripper);
            let whole = PixelBox::of_mask(mask, 640).expect("a mask");
            let boxes = whole.split_at_column_gaps(mask, 640, 16);
            assert_eq!(boxes.len(), parts, "gripper {gripper}: {boxes:?}");
            // Every masked pixel lies in one of the boxes.
            for (i, &m) in mask.iter().enumerate() {
                let (x, y) = (i % 640, i / 640);
                let inside = boxes
                    .iter()
                    .any(|b| (b.x0..b.x1).contains(&x) && (b.y0..b.y1).contains(&y));
                assert!(m == 0 || inside, "({x}, {y}) outside every box");
            }
        }
    }
}
