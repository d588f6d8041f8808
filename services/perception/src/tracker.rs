//! The clicked-target tracker: the click plus N points sampled around it, tracked together
//! by pyramidal LK with a forward–backward check; the target moves by the median motion of
//! the inliers, and is lost when too few points survive.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::ego::{self, EgoMotion, EgoParams, Pinhole};
use crate::klt::{corner_score, track_point_checked, Gray, LkParams, Pyramid};

/// A frame's depth image (units of `scale_m`, 0 = none) and the camera that took it.
#[derive(Clone, Copy, Debug)]
pub struct Depth<'a> {
    /// Depth, row-major (0 = none).
    pub depth: &'a [u16],
    /// Metres per depth unit.
    pub scale_m: f64,
    /// The frame's camera.
    pub camera: Pinhole,
}

impl Depth<'_> {
    /// The median valid depth in the 9×9 pixels around `p` (m).
    pub fn median_at(&self, p: [f32; 2]) -> Option<f64> {
        self.median_around(p, self.camera.width as usize, None)
    }

    fn at(&self, p: [f32; 2], width: usize) -> Option<f64> {
        self.at_index(p[1].round() as usize * width + p[0].round() as usize)
    }

    /// The depth of pixel `i` (row-major), if it has one (m).
    pub fn at_index(&self, i: usize) -> Option<f64> {
        let d = *self.depth.get(i)?;
        (d > 0).then_some(d as f64 * self.scale_m)
    }

    /// Median valid, unmasked depth in a 9×9 window at `p`.
    fn median_around(&self, p: [f32; 2], width: usize, mask: Option<&[u8]>) -> Option<f64> {
        let mut v = Vec::new();
        for dy in -4i32..=4 {
            for dx in -4i32..=4 {
                let q = [p[0] + dx as f32, p[1] + dy as f32];
                if q[0] < 0.0 || q[1] < 0.0 {
                    continue;
                }
                let i = q[1].round() as usize * width + q[0].round() as usize;
                if mask.is_some_and(|m| m.get(i).is_some_and(|&x| x > 0)) {
                    continue;
                }
                if let Some(z) = self.at(q, width) {
                    v.push(z);
                }
            }
        }
        if v.is_empty() {
            return None;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        Some(v[v.len() / 2])
    }
}

/// Tracker parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerParams {
    /// New points must lie within this depth of the target's surface (m).
    pub same_surface_m: f64,
    /// Points sampled around the click (the paper: 40).
    pub points: usize,
    /// Radius of the disc they are sampled in (pixels).
    pub radius_px: f32,
    /// Lost when fewer than this fraction of the points are inliers.
    pub min_inlier_fraction: f32,
    /// A point is an outlier when its motion is further than this from the median (pixels).
    pub outlier_px: f32,
    /// Scene points tracked over the whole unmasked image for the camera's motion (0: off).
    pub scene_points: usize,
    /// The points around the target are trusted over the scene motion when they agree with
    /// it within this (pixels).
    pub agree_px: f32,
    /// Lucas–Kanade parameters.
    pub lk: LkParams,
    /// Camera-motion fit parameters.
    pub ego: EgoParams,
}

impl TrackerParams {
    /// Inliers a track of `points` points needs not to be lost.
    pub fn needed_inliers(&self, points: usize) -> usize {
        ((points as f32 * self.min_inlier_fraction).ceil() as usize).max(5)
    }
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            same_surface_m: 0.015,
            points: 40,
            radius_px: 20.0,
            min_inlier_fraction: 0.25,
            outlier_px: 2.0,
            scene_points: 60,
            agree_px: 3.0,
            lk: LkParams::default(),
            ego: EgoParams::default(),
        }
    }
}

/// Euclidean distance of two pixels.
fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance to the gripper mask within which a failing track counts as occluded, not lost.
pub const NEAR_MASK_PX: f32 = 15.0;

/// Pixel `p` (rounded) of a `width`×`height` mask is set; off the image it is not.
pub fn pixel_in_mask(mask: &[u8], width: usize, height: usize, p: [f32; 2]) -> bool {
    let (x, y) = (p[0].round() as isize, p[1].round() as isize);
    if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
        return false;
    }
    mask.get(y as usize * width + x as usize)
        .is_some_and(|&m| m > 0)
}

/// In the mask or within [`NEAR_MASK_PX`] of it: the gripper's edge hides the points around
/// the target before the target itself.
pub fn near_mask(mask: &[u8], width: usize, height: usize, p: [f32; 2]) -> bool {
    let d = NEAR_MASK_PX;
    [[0.0, 0.0], [0.0, d], [d, 0.0], [-d, 0.0], [0.0, -d]]
        .iter()
        .any(|o| pixel_in_mask(mask, width, height, [p[0] + o[0], p[1] + o[1]]))
}

/// Where Median Flow puts the target (see [`median_flow`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MedianFlow {
    /// The target's new pixel (the old one when no point was tracked).
    pub target: [f32; 2],
    /// Where the points that agree with it went.
    pub inliers: Vec<[f32; 2]>,
}

/// Median Flow over points tracked from one frame to the next, `(before, after)` each: the
/// points move with the target under a translation and a scale change, so each point votes
/// for where the target went and the median vote wins. During an approach the view expands,
/// and when the gripper hides one side of the target the points all sit on the other, where
/// a plain median translation would drag the target outwards. Votes within `outlier_px` (more
/// under a large scale change) are the inliers.
pub fn median_flow(
    tracked: &[([f32; 2], [f32; 2])],
    target: [f32; 2],
    params: &TrackerParams,
) -> MedianFlow {
    if tracked.is_empty() {
        return MedianFlow {
            target,
            inliers: Vec::new(),
        };
    }
    let median = |mut v: Vec<f32>| -> f32 {
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let mut ratios = Vec::new();
    for (i, (pi, qi)) in tracked.iter().enumerate() {
        for (pj, qj) in tracked.iter().skip(i + 1).step_by(1 + tracked.len() / 16) {
            let before = distance(*pi, *pj);
            if before > 5.0 {
                let after = distance(*qi, *qj);
                ratios.push(after / before);
            }
        }
    }
    let scale = if ratios.is_empty() {
        1.0
    } else {
        median(ratios).clamp(0.8, 1.25)
    };
    let t0 = target;
    let vote =
        |p: &[f32; 2], q: &[f32; 2]| [q[0] + scale * (t0[0] - p[0]), q[1] + scale * (t0[1] - p[1])];
    let mx = median(tracked.iter().map(|(p, q)| vote(p, q)[0]).collect()) - t0[0];
    let my = median(tracked.iter().map(|(p, q)| vote(p, q)[1]).collect()) - t0[1];
    let moved = [t0[0] + mx, t0[1] + my];
    let tolerance = params
        .outlier_px
        .max(0.1 * (scale - 1.0).abs() * params.radius_px);
    let inliers = tracked
        .iter()
        .filter(|(p, q)| distance(vote(p, q), moved) <= tolerance)
        .map(|(_, q)| *q)
        .collect();
    MedianFlow {
        target: moved,
        inliers,
    }
}

/// The result of one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackUpdate {
    /// The target pixel.
    pub target: [f32; 2],
    /// Points that agree with its motion.
    pub inliers: usize,
    /// Too few points survived.
    pub lost: bool,
    /// The target pixel lies in the gripper mask: it moves with the points around it.
    pub occluded: bool,
    /// Scene points that agreed on the camera's motion (0: no motion estimate).
    pub scene_inliers: usize,
    /// The target followed the camera's motion, not the points around it.
    pub from_scene_motion: bool,
}

/// Tracks one clicked target across frames.
pub struct PointTracker {
    params: TrackerParams,
    previous: Pyramid,
    target: [f32; 2],
    points: Vec<[f32; 2]>,
    rng: ChaCha8Rng,
    lost: bool,
    /// Points over the whole image, for the camera's motion.
    scene: Vec<[f32; 2]>,
    previous_depth: Option<(Vec<u16>, f64)>,
    /// The target's depth in the previous frame (m).
    target_z: Option<f64>,
}

impl PointTracker {
    /// Starts at `click` on `frame`; points are sampled off the gripper `mask` and, given the
    /// frame's depth, on the clicked surface only.
    pub fn new(
        frame: Gray,
        click: [f32; 2],
        params: TrackerParams,
        seed: u64,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> Self {
        let previous = Pyramid::with_mask(frame, mask, params.lk.levels);
        let mut tracker = Self {
            params,
            previous,
            target: click,
            points: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            lost: false,
            scene: Vec::new(),
            previous_depth: depth.map(|d| (d.depth.to_vec(), d.scale_m)),
            target_z: None,
        };
        if !tracker.in_mask(mask, click) {
            tracker.points.push(click);
        }
        tracker.target_z =
            depth.and_then(|d| d.median_around(click, tracker.previous.levels[0].width, mask));
        tracker.refill(mask, depth);
        tracker.refill_scene(mask, depth);
        tracker
    }

    /// Tops the scene points up: the best-textured unmasked pixel with depth of each cell of
    /// a coarse grid, so that they spread over the whole view.
    fn refill_scene(&mut self, mask: Option<&[u8]>, depth: Option<Depth<'_>>) {
        let Some(depth) = depth else { return };
        if self.params.scene_points == 0 || self.scene.len() >= self.params.scene_points * 3 / 4 {
            return;
        }
        let level = &self.previous.levels[0];
        let (w, h) = (level.width, level.height);
        let cell = 40usize;
        let mut candidates: Vec<(f32, [f32; 2])> = Vec::new();
        for cy in 0..h / cell {
            for cx in 0..w / cell {
                let mut best: Option<(f32, [f32; 2])> = None;
                for _ in 0..6 {
                    let p = [
                        (cx * cell) as f32 + self.rng.random::<f32>() * cell as f32,
                        (cy * cell) as f32 + self.rng.random::<f32>() * cell as f32,
                    ];
                    if p[0] < 8.0 || p[1] < 8.0 || p[0] > w as f32 - 9.0 || p[1] > h as f32 - 9.0 {
                        continue;
                    }
                    if self.near_mask(mask, p) || depth.at(p, w).is_none() {
                        continue;
                    }
                    let s = corner_score(level, p, self.params.lk.half_window);
                    if best.is_none_or(|(b, _)| s > b) {
                        best = Some((s, p));
                    }
                }
                candidates.extend(best.filter(|(s, _)| *s > 4.0 * self.params.lk.min_eigen));
            }
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        let wanted = self.params.scene_points.saturating_sub(self.scene.len());
        self.scene
            .extend(candidates.into_iter().take(wanted).map(|(_, p)| p));
    }

    /// Tracks the scene points into `next` and fits the camera's motion to them.
    fn scene_motion(
        &mut self,
        next: &Pyramid,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> Option<EgoMotion> {
        let (Some((previous_depth, scale)), Some(depth)) = (self.previous_depth.as_ref(), depth)
        else {
            self.scene.clear();
            return None;
        };
        let width = self.previous.levels[0].width;
        let previous = Depth {
            depth: previous_depth,
            scale_m: *scale,
            camera: depth.camera,
        };
        let mut from = Vec::new();
        let mut to = Vec::new();
        for &p in &self.scene {
            let Some(z) = previous.at(p, width) else {
                continue;
            };
            let Some(q) = track_point_checked(&self.previous, next, p, &self.params.lk) else {
                continue;
            };
            if self.in_mask(mask, q) {
                continue;
            }
            from.push(depth.camera.backproject([p[0] as f64, p[1] as f64], z));
            to.push(q);
        }
        let observed: Vec<[f64; 2]> = to.iter().map(|q| [q[0] as f64, q[1] as f64]).collect();
        let motion = ego::estimate(&from, &observed, &depth.camera, &self.params.ego);
        // Keep the points that agree with the motion (all of them when there is none).
        self.scene = match motion {
            Some(m) => from
                .iter()
                .zip(&to)
                .filter(|(p, q)| {
                    depth
                        .camera
                        .project(&(m.current_from_previous * **p))
                        .is_some_and(|uv| {
                            ((uv[0] - q[0] as f64).powi(2) + (uv[1] - q[1] as f64).powi(2)).sqrt()
                                <= self.params.ego.inlier_px
                        })
                })
                .map(|(_, q)| *q)
                .collect(),
            None => to,
        };
        motion
    }

    /// Tops the points up to the configured count: random candidates in a disc around the
    /// target (widening while the gripper covers part of it), off the mask, best-textured
    /// first (Shi–Tomasi score), since flat paint and plastic give LK nothing to hold on to.
    fn refill(&mut self, mask: Option<&[u8]>, depth: Option<Depth<'_>>) {
        let level = &self.previous.levels[0];
        let (w, h) = (level.width as f32, level.height as f32);
        let width = level.width;
        // Points on the target's surface only: on a book spine or a switch plate, points on
        // the recessed surroundings move with another parallax and drag the median off.
        let surface = depth.and_then(|d| d.median_around(self.target, width, mask).map(|z| (d, z)));
        let wanted = (self.params.points + 1).saturating_sub(self.points.len());
        if wanted == 0 {
            return;
        }
        let mut candidates: Vec<(f32, [f32; 2])> = Vec::new();
        let mut tries = 0;
        while candidates.len() < 4 * wanted && tries < 40 * wanted {
            tries += 1;
            let radius = self.params.radius_px * (1.0 + tries as f32 / (8.0 * wanted as f32));
            let r = radius * self.rng.random::<f32>().sqrt();
            let a = self.rng.random::<f32>() * std::f32::consts::TAU;
            let p = [self.target[0] + r * a.cos(), self.target[1] + r * a.sin()];
            if !(p[0] > 8.0 && p[1] > 8.0 && p[0] < w - 8.0 && p[1] < h - 8.0) {
                continue;
            }
            if mask.is_some_and(|m| m[p[1] as usize * width + p[0] as usize] > 0) {
                continue;
            }
            // Off-surface points are a last resort: they count for a fifth of their texture,
            // so they are taken only where the clicked surface itself is featureless.
            let mut score = corner_score(level, p, self.params.lk.half_window);
            if let Some((d, z)) = surface {
                let zp = d.at(p, width);
                if zp.is_none_or(|zp| (zp - z).abs() > self.params.same_surface_m) {
                    score *= 0.2;
                }
            }
            candidates.push((score, p));
        }
        candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
        self.points
            .extend(candidates.into_iter().take(wanted).map(|(_, p)| p));
    }

    /// See [`near_mask`].
    fn near_mask(&self, mask: Option<&[u8]>, p: [f32; 2]) -> bool {
        let l = &self.previous.levels[0];
        mask.is_some_and(|m| near_mask(m, l.width, l.height, p))
    }

    fn in_mask(&self, mask: Option<&[u8]>, p: [f32; 2]) -> bool {
        let l = &self.previous.levels[0];
        mask.is_some_and(|m| pixel_in_mask(m, l.width, l.height, p))
    }

    /// Moves the target to `to` (a refined click): the points keep tracking, and vote for
    /// where `to` goes from now on.
    pub fn move_target(&mut self, to: [f32; 2], depth: Option<Depth<'_>>) {
        self.target = to;
        let width = self.previous.levels[0].width;
        if let Some(z) = depth.and_then(|d| d.median_around(to, width, None)) {
            self.target_z = Some(z);
        }
    }

    /// Whether the target pixel lies in the gripper `mask`.
    pub fn target_in_mask(&self, mask: &[u8]) -> bool {
        self.in_mask(Some(mask), self.target)
    }

    /// The target pixel.
    pub fn target(&self) -> [f32; 2] {
        self.target
    }

    /// The tracked points around it.
    pub fn points(&self) -> &[[f32; 2]] {
        &self.points
    }

    /// Tracks into `frame`. Points that land in the gripper `mask` are dropped (they would
    /// follow the gripper, which moves with the camera); the target then moves with the
    /// points around it, as the scene is rigid.
    pub fn update(
        &mut self,
        frame: Gray,
        mask: Option<&[u8]>,
        depth: Option<Depth<'_>>,
    ) -> TrackUpdate {
        let next = Pyramid::with_mask(frame, mask, self.params.lk.levels);
        if self.lost {
            self.previous = next;
            return TrackUpdate {
                target: self.target,
                inliers: 0,
                lost: true,
                occluded: false,
                scene_inliers: 0,
                from_scene_motion: false,
            };
        }
        let motion = self.scene_motion(&next, mask, depth);
        // Where the camera's motion puts the target, from its depth in the previous frame.
        let predicted = match (motion, self.target_z, depth) {
            (Some(m), Some(z), Some(d)) => {
                let p = d
                    .camera
                    .backproject([self.target[0] as f64, self.target[1] as f64], z);
                let q = m.current_from_previous * p;
                d.camera
                    .project(&q)
                    .map(|uv| ([uv[0] as f32, uv[1] as f32], q.z))
            }
            _ => None,
        };
        let scene_inliers = motion.map_or(0, |m| m.inliers);
        let visible: Vec<[f32; 2]> = self
            .points
            .iter()
            .copied()
            .filter(|&p| !self.in_mask(mask, p))
            .collect();
        let tracked: Vec<([f32; 2], [f32; 2])> = visible
            .iter()
            .filter_map(|&p| {
                track_point_checked(&self.previous, &next, p, &self.params.lk).map(|q| (p, q))
            })
            .filter(|(_, q)| !self.in_mask(mask, *q))
            .collect();
        let flow = median_flow(&tracked, self.target, &self.params);
        let inliers = flow.inliers;
        // Lost when too few of the points still off the gripper were tracked.
        let needed = self.params.needed_inliers(visible.len());
        self.previous = next;
        self.previous_depth = depth.map(|d| (d.depth.to_vec(), d.scale_m));
        let local = (inliers.len() >= needed).then_some(flow.target);
        // The points around the target are precise where the target has texture; where they
        // disagree with the whole scene's motion, or are too few, the scene wins.
        let chosen = match (local, predicted) {
            (Some(l), Some((p, _))) if distance(l, p) <= self.params.agree_px => Some((l, false)),
            (_, Some((p, _))) => Some((p, true)),
            (Some(l), None) => Some((l, false)),
            (None, None) => None,
        };
        if let Some((target, from_scene_motion)) = chosen {
            self.target = target;
            let width = self.previous.levels[0].width;
            let measured = depth
                .filter(|_| !self.in_mask(mask, target))
                .and_then(|d| d.median_around(target, width, mask));
            self.target_z = match (measured, predicted) {
                (Some(m), Some((_, z))) if (m - z).abs() > 0.02 => Some(z),
                (Some(m), _) => Some(m),
                (None, Some((_, z))) => Some(z),
                (None, None) => self.target_z,
            };
            let count = inliers.len();
            // Points that did not follow the target are dropped and sampled anew around it.
            self.points = if from_scene_motion {
                Vec::new()
            } else {
                inliers
            };
            if self.points.len() < (self.params.points + 1) * 3 / 4 {
                self.refill(mask, depth);
            }
            self.refill_scene(mask, depth);
            return TrackUpdate {
                target,
                inliers: count,
                lost: false,
                occluded: self.in_mask(mask, target),
                scene_inliers,
                from_scene_motion,
            };
        }
        self.refill_scene(mask, depth);
        {
            if self.near_mask(mask, self.target) {
                // The target went behind the gripper and the scene around it is covered or
                // untextured: its position is unknown but it is not lost.
                return TrackUpdate {
                    target: self.target,
                    inliers: 0,
                    lost: false,
                    occluded: true,
                    scene_inliers,
                    from_scene_motion: false,
                };
            }
            self.lost = true;
            TrackUpdate {
                target: self.target,
                inliers: inliers.len(),
                lost: true,
                occluded: false,
                scene_inliers,
                from_scene_motion: false,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_flow_follows_a_zoom_and_ignores_a_runaway_point() {
        let params = TrackerParams::default();
        // Eight points around the target at (100, 100), spread by 1.2 about it and moved 3 px
        // right; a ninth runs away.
        let mut tracked: Vec<([f32; 2], [f32; 2])> = (0..8)
            .map(|k| {
                let a = k as f32 * std::f32::consts::FRAC_PI_4;
                let p = [100.0 + 10.0 * a.cos(), 100.0 + 10.0 * a.sin()];
                (p, [103.0 + 12.0 * a.cos(), 100.0 + 12.0 * a.sin()])
            })
            .collect();
        tracked.push(([100.0, 110.0], [300.0, -40.0]));
        let flow = median_flow(&tracked, [100.0, 100.0], &params);
        assert!(
            (flow.target[0] - 103.0).abs() < 0.5 && (flow.target[1] - 100.0).abs() < 0.5,
            "{flow:?}"
        );
        assert_eq!(flow.inliers.len(), 8, "the runaway point is no inlier");
        // Nothing tracked: the target stays.
        assert_eq!(median_flow(&[], [5.0, 6.0], &params).target, [5.0, 6.0]);
    }

    #[test]
    fn the_mask_is_read_at_the_rounded_pixel_and_near_it() {
        let (w, h) = (40, 30);
        let mut mask = vec![0u8; w * h];
        mask[10 * w + 20] = 255;
        assert!(pixel_in_mask(&mask, w, h, [19.6, 10.4]));
        assert!(!pixel_in_mask(&mask, w, h, [18.0, 10.0]));
        assert!(!pixel_in_mask(&mask, w, h, [-1.0, 10.0]));
        // Past the right edge is off the image, not the next row.
        assert!(!pixel_in_mask(&mask, w, h, [60.0, 9.0]));
        assert!(near_mask(&mask, w, h, [5.0, 10.0]));
        assert!(!near_mask(&mask, w, h, [2.0, 28.0]));
    }

    /// A smooth random texture (sum of blobs), shifted by (dx, dy) with bilinear resampling.
    fn texture(w: usize, h: usize, dx: f32, dy: f32, seed: u64) -> Gray {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let blobs: Vec<(f32, f32, f32, f32)> = (0..400)
            .map(|_| {
                (
                    rng.random::<f32>() * w as f32,
                    rng.random::<f32>() * h as f32,
                    3.0 + 6.0 * rng.random::<f32>(),
                    40.0 + 80.0 * rng.random::<f32>(),
                )
            })
            .collect();
        let mut data = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (px, py) = (x as f32 - dx, y as f32 - dy);
                let mut v = 60.0;
                for &(bx, by, r, a) in &blobs {
                    let d2 = (px - bx).powi(2) + (py - by).powi(2);
                    if d2 < 9.0 * r * r {
                        v += a * (-d2 / (2.0 * r * r)).exp();
                    }
                }
                data[y * w + x] = v.min(255.0);
            }
        }
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn known_translations_are_tracked_to_subpixel_accuracy() {
        let params = LkParams::default();
        for (dx, dy) in [
            (0.0, 0.0),
            (1.3, -0.7),
            (4.6, 2.2),
            (-9.4, 6.1),
            (15.0, -12.5),
        ] {
            let a = Pyramid::new(texture(320, 240, 0.0, 0.0, 1), params.levels);
            let b = Pyramid::new(texture(320, 240, dx, dy, 1), params.levels);
            let mut errors = Vec::new();
            for p in [
                [100.0, 100.0],
                [160.0, 120.0],
                [220.0, 150.0],
                [140.0, 80.0],
            ] {
                if let Some(q) = track_point_checked(&a, &b, p, &params) {
                    errors.push(((q[0] - p[0] - dx).powi(2) + (q[1] - p[1] - dy).powi(2)).sqrt());
                }
            }
            assert!(errors.len() >= 3, "({dx}, {dy}): tracked {}", errors.len());
            assert!(
                errors.iter().all(|&e| e < 0.2),
                "({dx}, {dy}): errors {errors:?}"
            );
        }
    }

    #[test]
    fn a_window_on_a_straight_edge_is_refused() {
        // A soft vertical edge with a faint horizontal ripple: enough texture for the
        // absolute threshold, but the motion along the edge is not observable.
        let edge = |dx: f32| Gray {
            width: 160,
            height: 160,
            data: (0..160 * 160)
                .map(|i| {
                    let (x, y) = ((i % 160) as f32 - dx, (i / 160) as f32);
                    40.0 + 160.0 / (1.0 + (-(x - 80.0) / 2.0).exp()) + 2.0 * (y / 3.0).sin()
                })
                .collect(),
        };
        let params = LkParams::default();
        let (a, b) = (
            Pyramid::new(edge(0.0), params.levels),
            Pyramid::new(edge(2.0), params.levels),
        );
        assert_eq!(track_point_checked(&a, &b, [80.0, 80.0], &params), None);
        let permissive = LkParams {
            min_eigen_ratio: 0.0,
            ..params
        };
        assert!(track_point_checked(&a, &b, [80.0, 80.0], &permissive).is_some());
    }

    #[test]
    fn a_static_gripper_beside_the_points_does_not_drag_them() {
        // The scene moves by (6, -4) px; a dark gripper blob stays put below the points, and
        // appears only in the second frame (the first was inpainted), as when the
        // inpainter has no pose for a frame. Its mask keeps it out of every pyramid level.
        let params = LkParams::default();
        let (dx, dy) = (6.0, -4.0);
        let mut mask = vec![0u8; 320 * 240];
        let mut second = texture(320, 240, dx, dy, 8);
        for y in 150..240 {
            for x in 110..210 {
                mask[y * 320 + x] = 255;
                second.data[y * 320 + x] = 15.0;
            }
        }
        let a = Pyramid::with_mask(texture(320, 240, 0.0, 0.0, 8), Some(&mask), params.levels);
        let b = Pyramid::with_mask(second, Some(&mask), params.levels);
        let mut errors = Vec::new();
        for p in [
            [150.0, 130.0],
            [170.0, 125.0],
            [130.0, 135.0],
            [160.0, 110.0],
        ] {
            if let Some(q) = track_point_checked(&a, &b, p, &params) {
                errors.push(((q[0] - p[0] - dx).powi(2) + (q[1] - p[1] - dy).powi(2)).sqrt());
            }
        }
        assert!(errors.len() >= 3, "tracked {}", errors.len());
        assert!(errors.iter().all(|&e| e < 0.3), "errors {errors:?}");
    }

    #[test]
    fn a_masked_target_moves_with_the_points_around_it() {
        // The gripper mask covers the target and the half below it.
        let mut mask = vec![0u8; 320 * 240];
        for y in 112..240 {
            for x in 140..180 {
                mask[y * 320 + x] = 255;
            }
        }
        let mut tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 3),
            [160.0, 120.0],
            TrackerParams::default(),
            9,
            Some(&mask),
            None,
        );
        let mut shift = [0.0f32, 0.0];
        for step in 1..=6 {
            shift = [step as f32 * -1.5, step as f32 * 2.0];
            let u = tracker.update(texture(320, 240, shift[0], shift[1], 3), Some(&mask), None);
            assert!(!u.lost && u.occluded, "step {step}: {u:?}");
        }
        let t = tracker.target();
        assert!(
            (t[0] - 160.0 - shift[0]).abs() < 0.5 && (t[1] - 120.0 - shift[1]).abs() < 0.5,
            "{t:?}"
        );
        assert!(tracker
            .points()
            .iter()
            .all(|p| mask[p[1].round() as usize * 320 + p[0].round() as usize] == 0));
    }

    #[test]
    fn points_are_sampled_on_the_clicked_surface_only() {
        // Left of x = 160 the surface is at 0.30 m, right of it at 0.36 m (a recessed shelf).
        let depth: Vec<u16> = (0..320 * 240)
            .map(|i| if i % 320 < 160 { 3000 } else { 3600 })
            .collect();
        let tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 4),
            [150.0, 120.0],
            TrackerParams::default(),
            5,
            None,
            Some(Depth {
                depth: &depth,
                scale_m: 1e-4,
                camera: TEST_CAMERA,
            }),
        );
        assert!(tracker.points().len() > 20);
        let on_surface = tracker
            .points()
            .iter()
            .filter(|p| p[0].round() < 160.0)
            .count();
        assert!(
            on_surface * 10 >= tracker.points().len() * 9,
            "{:?}",
            tracker.points()
        );
    }

    const TEST_CAMERA: Pinhole = Pinhole {
        width: 320,
        height: 240,
        fx: 383.0,
        fy: 383.0,
        cx: 160.0,
        cy: 120.0,
    };

    /// `texture` with a uniform square of half size 35 px at `centre` (moving with the scene).
    fn featureless_target(dx: f32, dy: f32, centre: [f32; 2]) -> Gray {
        let mut g = texture(320, 240, dx, dy, 6);
        for y in 0..240 {
            for x in 0..320 {
                if (x as f32 - centre[0] - dx).abs() < 35.0
                    && (y as f32 - centre[1] - dy).abs() < 35.0
                {
                    g.data[y * 320 + x] = 128.0;
                }
            }
        }
        g
    }

    #[test]
    fn a_zoom_does_not_drag_a_target_whose_points_are_on_one_side() {
        // The view expands by 3 % a frame about the image centre (an approach); the target
        // sits 40 px below the centre and the mask hides everything below it, so every
        // point lies above the target.
        let (w, h) = (320usize, 240usize);
        let centre = [160.0f32, 120.0];
        let zoomed = |s: f32| {
            let base = texture(w, h, 0.0, 0.0, 12);
            let mut out = base.clone();
            for y in 0..h {
                for x in 0..w {
                    let sx = centre[0] + (x as f32 - centre[0]) / s;
                    let sy = centre[1] + (y as f32 - centre[1]) / s;
                    out.data[y * w + x] = base.sample(sx, sy);
                }
            }
            out
        };
        let click = [160.0f32, 160.0];
        let mut mask = vec![0u8; w * h];
        for y in 163..h {
            for x in 0..w {
                mask[y * w + x] = 255;
            }
        }
        let params = TrackerParams {
            scene_points: 0,
            ..TrackerParams::default()
        };
        let mut tracker = PointTracker::new(zoomed(1.0), click, params, 4, Some(&mask), None);
        let mut s = 1.0f32;
        for _ in 0..5 {
            s *= 1.03;
            tracker.update(zoomed(s), Some(&mask), None);
        }
        let expected = [
            centre[0] + (click[0] - centre[0]) * s,
            centre[1] + (click[1] - centre[1]) * s,
        ];
        let t = tracker.target();
        let error = ((t[0] - expected[0]).powi(2) + (t[1] - expected[1]).powi(2)).sqrt();
        assert!(
            error < 1.0,
            "target {t:?}, expected {expected:?}: {error} px off"
        );
    }

    #[test]
    fn a_featureless_target_follows_the_scene_motion() {
        let depth = vec![4000u16; 320 * 240];
        let frame_depth = Depth {
            depth: &depth,
            scale_m: 1e-4,
            camera: TEST_CAMERA,
        };
        let click = [160.0f32, 120.0];
        let run = |scene_points: usize| {
            let params = TrackerParams {
                scene_points,
                ..TrackerParams::default()
            };
            let mut tracker = PointTracker::new(
                featureless_target(0.0, 0.0, click),
                click,
                params,
                3,
                None,
                Some(frame_depth),
            );
            let mut last = None;
            for step in 1..=6 {
                let shift = (step as f32 * 2.0, step as f32 * -1.5);
                last = Some(tracker.update(
                    featureless_target(shift.0, shift.1, click),
                    None,
                    Some(frame_depth),
                ));
            }
            last
        };
        // The points around the click find no texture on the plain square.
        let alone = run(0).expect("update");
        assert!(alone.lost, "{alone:?}");
        let with_scene = run(60).expect("update");
        assert!(
            !with_scene.lost && with_scene.from_scene_motion,
            "{with_scene:?}"
        );
        let (ex, ey) = (click[0] + 12.0, click[1] - 9.0);
        let error =
            ((with_scene.target[0] - ex).powi(2) + (with_scene.target[1] - ey).powi(2)).sqrt();
        assert!(error < 0.5, "{with_scene:?}: {error} px off");
    }

    #[test]
    fn the_tracker_follows_a_moving_target_and_detects_occlusion() {
        let mut tracker = PointTracker::new(
            texture(320, 240, 0.0, 0.0, 2),
            [160.0, 120.0],
            TrackerParams::default(),
            7,
            None,
            None,
        );
        let mut shift = [0.0f32, 0.0];
        for step in 1..=8 {
            shift = [step as f32 * 2.5, step as f32 * -1.5];
            let u = tracker.update(texture(320, 240, shift[0], shift[1], 2), None, None);
            assert!(!u.lost, "step {step}");
            assert!(u.inliers >= 20, "step {step}: {} inliers", u.inliers);
        }
        let t = tracker.target();
        assert!(
            (t[0] - 160.0 - shift[0]).abs() < 0.5 && (t[1] - 120.0 - shift[1]).abs() < 0.5,
            "{t:?}"
        );
        // A flat occluder over the target region: the points fail and the track is lost.
        let mut occluded = texture(320, 240, shift[0], shift[1], 2);
        for y in 60..200 {
            for x in 110..260 {
                occluded.data[y * 320 + x] = 20.0;
            }
        }
        let u = tracker.update(occluded, None, None);
        assert!(u.lost, "{u:?}");
    }
}
