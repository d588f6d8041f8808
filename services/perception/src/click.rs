//! Refining a click to the centre of the part it landed on (goal flag
//! [`shm_types::GOAL_FLAG_REFINE_CLICK`], the project's `svm+tool+click`; the paper tracks the
//! click as given).
//!
//! A user's click is a few pixels off what they meant (3 px per axis in the benchmark, about
//! 3–5 mm at the start distances), and the tracker then follows the wrong point faithfully:
//! on a 16 mm light button that alone decides the push. What the user means is the middle of
//! the part under the cursor — a button, a spine, a rocker. The part is the connected region of
//! like colour and continuous depth around the click, off the gripper. A compact part (a
//! button) is replaced by its centroid; an elongated one (a spine, a rocker) is centred across
//! its long axis only, at the click's place along it, since where along a spine to push is the
//! user's choice. A part that is not closed where it matters (cut by the gripper, the image
//! border or a large surface such as a wall) keeps the click: a centre of the visible piece
//! would be a worse guess than the user's.

use std::collections::VecDeque;

use crate::tracker::Depth;

/// How the clicked part is found and when its centre is trusted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClickRefineParams {
    /// A pixel joins the part when its colour is within this of the part's mean (RGB, 8-bit
    /// levels, Euclidean).
    pub colour_to_mean: f32,
    /// ... and within this of the neighbour it is reached from.
    pub colour_step: f32,
    /// ... and its depth within this of that neighbour's, where both have depth (m).
    pub depth_step_m: f64,
    /// Parts smaller than this (pixels) are noise, not a part.
    pub min_area_px: usize,
    /// The search stays in a square of this half-size around the click (pixels); a part that
    /// reaches its edge counts as unbounded there.
    pub window_px: usize,
    /// Below this ratio of its axes (square root of the covariance's eigenvalues) a part is
    /// compact and replaced by its centroid.
    pub compact_aspect: f32,
    /// Half-width of the band across an elongated part, at the click, whose extent centres the
    /// click (pixels).
    pub band_px: f32,
    /// A refined point further than this from the click is refused (pixels): the click names
    /// the part, and no part worth refining to lies that far from where the user pointed.
    pub max_shift_px: f32,
}

impl Default for ClickRefineParams {
    fn default() -> Self {
        Self {
            colour_to_mean: 30.0,
            colour_step: 14.0,
            depth_step_m: 0.015,
            min_area_px: 40,
            window_px: 200,
            compact_aspect: 1.6,
            band_px: 4.0,
            max_shift_px: 12.0,
        }
    }
}

/// Why a click was kept as given.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ClickRefineRefusal {
    /// The click lies off the image or in the gripper mask.
    #[error("the click is off the image or on the gripper")]
    NotOnScene,
    /// The region around the click is too small to be a part.
    #[error("the clicked part is {area_px} px, under {min_px} px")]
    TooSmall {
        /// The region's area (pixels).
        area_px: usize,
        /// The smallest part (pixels).
        min_px: usize,
    },
    /// The part runs into the gripper, the image border or the search window where its centre
    /// is taken: only a piece of it is seen.
    #[error("the clicked part is cut by the gripper or the image where its centre would be taken")]
    NotClosed,
    /// The centre found is further from the click than the click can be off.
    #[error("the centre found is {shift_px:.1} px from the click, over {max_px:.1} px")]
    TooFar {
        /// How far the centre is from the click (pixels).
        shift_px: f32,
        /// The most a click is moved (pixels).
        max_px: f32,
    },
}

/// A refined click.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefinedClick {
    /// The pixel to track.
    pub pixel: [f32; 2],
    /// The part's area (pixels).
    pub area_px: usize,
    /// Its aspect (major over minor axis).
    pub aspect: f32,
    /// Whether it was compact (centroid) or elongated (centred across only).
    pub compact: bool,
    /// How far the click moved (pixels).
    pub shift_px: f32,
}

/// An RGB frame with its gripper mask and depth.
pub struct ClickView<'a> {
    /// Interleaved RGB, row-major.
    pub rgb: &'a [u8],
    /// Gripper mask, nonzero on the gripper.
    pub mask: &'a [u8],
    /// Depth of the same pixels; its camera gives the frame's size.
    pub depth: Depth<'a>,
}

impl ClickView<'_> {
    fn size(&self) -> (usize, usize) {
        let c = &self.depth.camera;
        (c.width as usize, c.height as usize)
    }

    fn colour(&self, i: usize) -> [f32; 3] {
        let c = &self.rgb[3 * i..3 * i + 3];
        [c[0] as f32, c[1] as f32, c[2] as f32]
    }
}

fn colour_distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The clicked part: its pixels and those of its edge that border something that is not the
/// scene (the gripper, the image border or the search window).
struct Part {
    pixels: Vec<[f32; 2]>,
    open_edge: Vec<[f32; 2]>,
}

fn grow(view: &ClickView<'_>, seed: usize, params: &ClickRefineParams) -> Part {
    let (w, h) = view.size();
    let (sx, sy) = (seed % w, seed / w);
    let x0 = sx.saturating_sub(params.window_px);
    let y0 = sy.saturating_sub(params.window_px);
    let x1 = (sx + params.window_px).min(w - 1);
    let y1 = (sy + params.window_px).min(h - 1);
    let mut visited = vec![false; w * h];
    let mut queue = VecDeque::from([seed]);
    visited[seed] = true;
    let mut sum = view.colour(seed);
    let mut count = 1.0f32;
    let mut part = Part {
        pixels: Vec::new(),
        open_edge: Vec::new(),
    };
    while let Some(i) = queue.pop_front() {
        let (x, y) = (i % w, i / w);
        part.pixels.push([x as f32, y as f32]);
        let here = view.colour(i);
        let mean = [sum[0] / count, sum[1] / count, sum[2] / count];
        let mut open = false;
        let neighbours = [
            (x > x0).then(|| i - 1),
            (x < x1).then(|| i + 1),
            (y > y0).then(|| i - w),
            (y < y1).then(|| i + w),
        ];
        for n in neighbours {
            let Some(n) = n else {
                // The image border or the search window: the part may go on beyond it.
                open = true;
                continue;
            };
            if view.mask[n] > 0 {
                open = true;
                continue;
            }
            if visited[n] {
                continue;
            }
            let c = view.colour(n);
            if colour_distance(c, here) > params.colour_step
                || colour_distance(c, mean) > params.colour_to_mean
            {
                continue;
            }
            if let (Some(a), Some(b)) = (view.depth.at_index(i), view.depth.at_index(n)) {
                if (a - b).abs() > params.depth_step_m {
                    continue;
                }
            }
            visited[n] = true;
            for k in 0..3 {
                sum[k] += c[k];
            }
            count += 1.0;
            queue.push_back(n);
        }
        if open {
            part.open_edge.push([x as f32, y as f32]);
        }
    }
    part
}

/// The centre of the part under `click` in `view`, or why the click should be kept.
pub fn refine_click(
    view: &ClickView<'_>,
    click: [f32; 2],
    params: &ClickRefineParams,
) -> Result<RefinedClick, ClickRefineRefusal> {
    let (w, h) = view.size();
    let (cx, cy) = (click[0].round(), click[1].round());
    if !(cx >= 0.0 && cy >= 0.0 && (cx as usize) < w && (cy as usize) < h) {
        return Err(ClickRefineRefusal::NotOnScene);
    }
    let seed = cy as usize * w + cx as usize;
    if view.mask[seed] > 0 {
        return Err(ClickRefineRefusal::NotOnScene);
    }
    let part = grow(view, seed, params);
    let n = part.pixels.len();
    if n < params.min_area_px {
        return Err(ClickRefineRefusal::TooSmall {
            area_px: n,
            min_px: params.min_area_px,
        });
    }
    // Moments: centroid and the axes of the covariance.
    let (mut mx, mut my) = (0.0f64, 0.0f64);
    for p in &part.pixels {
        mx += p[0] as f64;
        my += p[1] as f64;
    }
    mx /= n as f64;
    my /= n as f64;
    let (mut sxx, mut syy, mut sxy) = (0.0f64, 0.0f64, 0.0f64);
    for p in &part.pixels {
        let (dx, dy) = (p[0] as f64 - mx, p[1] as f64 - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    let (sxx, syy, sxy) = (sxx / n as f64, syy / n as f64, sxy / n as f64);
    let mean = 0.5 * (sxx + syy);
    let spread = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (major, minor) = (mean + spread, (mean - spread).max(1e-9));
    let aspect = (major / minor).sqrt() as f32;
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let along = [angle.cos() as f32, angle.sin() as f32];
    let across = [-along[1], along[0]];
    let dot = |a: [f32; 2], b: [f32; 2]| a[0] * b[0] + a[1] * b[1];
    let compact = aspect < params.compact_aspect;
    let pixel = if compact {
        if !part.open_edge.is_empty() {
            return Err(ClickRefineRefusal::NotClosed);
        }
        [mx as f32, my as f32]
    } else {
        // The band across the part at the click: its two ends must be the part's own edges.
        let in_band =
            |p: &[f32; 2]| dot([p[0] - click[0], p[1] - click[1]], along).abs() <= params.band_px;
        let offsets: Vec<f32> = part
            .pixels
            .iter()
            .filter(|p| in_band(p))
            .map(|p| dot([p[0] - click[0], p[1] - click[1]], across))
            .collect();
        let (lo, hi) = offsets
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &o| {
                (lo.min(o), hi.max(o))
            });
        if !lo.is_finite() || !hi.is_finite() {
            return Err(ClickRefineRefusal::NotClosed);
        }
        let cut = part.open_edge.iter().filter(|p| in_band(p)).any(|p| {
            let o = dot([p[0] - click[0], p[1] - click[1]], across);
            o <= lo + 1.5 || o >= hi - 1.5
        });
        if cut {
            return Err(ClickRefineRefusal::NotClosed);
        }
        let mid = 0.5 * (lo + hi);
        [click[0] + mid * across[0], click[1] + mid * across[1]]
    };
    let shift_px = (pixel[0] - click[0]).hypot(pixel[1] - click[1]);
    if shift_px > params.max_shift_px {
        return Err(ClickRefineRefusal::TooFar {
            shift_px,
            max_px: params.max_shift_px,
        });
    }
    Ok(RefinedClick {
        pixel,
        area_px: n,
        aspect,
        compact,
        shift_px,
    })
}

/// Frames (at 15 Hz) on which a click whose part was not whole at first is tried again.
pub const RETRY_FRAMES: u32 = 45;

/// What a later frame did to a click waiting for its part to be seen whole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Retry {
    /// No click is waiting.
    Idle,
    /// Refined: the tracked target moves here.
    Refined(RefinedClick),
    /// Not yet.
    Waiting,
    /// [`RETRY_FRAMES`] went by: the click stays as given.
    GaveUp,
}

/// One goal's click refinement: on the clicked frame, and if its part was not whole there
/// (the gripper over it, a target starting behind the fingers), once on a later tracked frame
/// that shows it whole. Only once: re-centring on every frame walked the target along a
/// rocker, whose halves' shading changes with the view, to the centre of the whole part
/// (toggle-switch seeds 9407 and 9409, 17–19 mm off).
#[derive(Clone, Debug)]
pub struct ClickRefiner {
    params: ClickRefineParams,
    /// The target's depth on the clicked frame (m), and the frames left to try on.
    pending: Option<(Option<f64>, u32)>,
}

impl ClickRefiner {
    /// A refiner with nothing pending.
    pub fn new(params: ClickRefineParams) -> Self {
        Self {
            params,
            pending: None,
        }
    }

    /// On the clicked frame: the click's part centre, or why not (then it is tried again on
    /// the next [`RETRY_FRAMES`] tracked frames).
    pub fn start(
        &mut self,
        view: &ClickView<'_>,
        click: [f32; 2],
    ) -> Result<RefinedClick, ClickRefineRefusal> {
        let r = refine_click(view, click, &self.params);
        self.pending = r
            .is_err()
            .then(|| (view.depth.median_at(click), RETRY_FRAMES));
        r
    }

    /// On a later frame in which the click's target is tracked at `target` (visible): the
    /// limit on the shift grows with the depth ratio, as the click's error does in pixels when
    /// the camera closes in.
    pub fn retry(&mut self, view: &ClickView<'_>, target: [f32; 2]) -> Retry {
        let Some((click_depth_m, frames_left)) = self.pending.as_mut() else {
            return Retry::Idle;
        };
        *frames_left = frames_left.saturating_sub(1);
        let give_up = *frames_left == 0;
        let scale = match (*click_depth_m, view.depth.median_at(target)) {
            (Some(then), Some(now)) if now > 0.0 => (then / now).clamp(0.5, 4.0) as f32,
            _ => 1.0,
        };
        let params = ClickRefineParams {
            max_shift_px: self.params.max_shift_px * scale,
            ..self.params
        };
        match refine_click(view, target, &params) {
            Ok(r) => {
                self.pending = None;
                Retry::Refined(r)
            }
            Err(_) if give_up => {
                self.pending = None;
                Retry::GaveUp
            }
            Err(_) => Retry::Waiting,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use svm_camera_model::Pinhole;

    const W: usize = 160;
    const H: usize = 120;

    /// A flat grey wall at 0.4 m with `parts` (axis-aligned boxes: x0, y0, x1, y1, colour,
    /// standing off by this much) painted on, and a gripper mask over `mask_box`.
    struct Scene {
        rgb: Vec<u8>,
        depth: Vec<u16>,
        mask: Vec<u8>,
    }

    impl Scene {
        fn new() -> Self {
            let mut rgb = vec![0u8; 3 * W * H];
            for (i, c) in rgb.chunks_mut(3).enumerate() {
                // A little deterministic noise, as a sensor has.
                let n = ((i * 7919) % 5) as u8;
                c.copy_from_slice(&[120 + n, 125 + n, 118 + n]);
            }
            Self {
                rgb,
                depth: vec![4000; W * H],
                mask: vec![0; W * H],
            }
        }

        fn paint(&mut self, b: [usize; 4], colour: [u8; 3], stand_off_m: f64) {
            for y in b[1]..b[3] {
                for x in b[0]..b[2] {
                    let i = y * W + x;
                    self.rgb[3 * i..3 * i + 3].copy_from_slice(&colour);
                    self.depth[i] = (4000.0 - stand_off_m * 1e4) as u16;
                }
            }
        }

        fn mask(&mut self, b: [usize; 4]) {
            for y in b[1]..b[3] {
                for x in b[0]..b[2] {
                    self.mask[y * W + x] = 255;
                }
            }
        }

        fn refine(&self, click: [f32; 2]) -> Result<RefinedClick, ClickRefineRefusal> {
            refine_click(&self.view(), click, &ClickRefineParams::default())
        }

        fn view(&self) -> ClickView<'_> {
            ClickView {
                rgb: &self.rgb,
                mask: &self.mask,
                depth: Depth {
                    depth: &self.depth,
                    scale_m: 1e-4,
                    camera: Pinhole {
                        width: W as u32,
                        height: H as u32,
                        fx: 100.0,
                        fy: 100.0,
                        cx: 80.0,
                        cy: 60.0,
                    },
                },
            }
        }
    }

    #[test]
    fn a_click_off_a_button_moves_to_its_centre() {
        let mut s = Scene::new();
        s.paint([60, 40, 80, 60], [200, 40, 40], 0.006);
        let r = s.refine([74.0, 43.0]).expect("a closed compact part");
        assert!(r.compact);
        assert!(
            (r.pixel[0] - 69.5).abs() < 0.3 && (r.pixel[1] - 49.5).abs() < 0.3,
            "{r:?}"
        );
    }

    #[test]
    fn a_click_on_a_spine_is_centred_across_it_and_kept_along_it() {
        let mut s = Scene::new();
        // A tall narrow spine, 12 px wide, running off the top of the image.
        s.paint([70, 0, 82, 100], [40, 60, 200], 0.05);
        let r = s.refine([79.0, 70.0]).expect("the band across is closed");
        assert!(!r.compact);
        assert!((r.pixel[0] - 75.5).abs() < 0.3, "{r:?}");
        assert!(
            (r.pixel[1] - 70.0).abs() < 0.3,
            "kept along the spine: {r:?}"
        );
    }

    #[test]
    fn a_button_cut_by_the_gripper_keeps_the_click() {
        let mut s = Scene::new();
        s.paint([60, 40, 80, 60], [200, 40, 40], 0.006);
        s.mask([72, 50, 100, 120]);
        assert_eq!(s.refine([65.0, 45.0]), Err(ClickRefineRefusal::NotClosed));
    }

    #[test]
    fn a_click_on_the_wall_keeps_the_click() {
        let s = Scene::new();
        let r = s.refine([40.0, 40.0]);
        assert!(r.is_err(), "the wall is not a part: {r:?}");
    }

    #[test]
    fn a_part_of_the_walls_colour_standing_off_is_still_a_part() {
        let mut s = Scene::new();
        // Same colour as the wall, 5 cm in front of it (a book among like-coloured ones).
        s.paint([60, 40, 76, 56], [121, 126, 119], 0.05);
        let r = s.refine([70.0, 50.0]).expect("depth closes it");
        assert!(
            (r.pixel[0] - 67.5).abs() < 0.3 && (r.pixel[1] - 47.5).abs() < 0.3,
            "{r:?}"
        );
    }

    #[test]
    fn a_centre_further_than_a_click_can_be_off_is_refused() {
        let mut s = Scene::new();
        s.paint([20, 20, 80, 80], [200, 40, 40], 0.006);
        assert!(matches!(
            s.refine([25.0, 25.0]),
            Err(ClickRefineRefusal::TooFar { .. })
        ));
    }

    #[test]
    fn a_click_refused_at_first_is_refined_once_its_part_is_whole() {
        let mut cut = Scene::new();
        cut.paint([60, 40, 80, 60], [200, 40, 40], 0.006);
        cut.mask([72, 50, 100, 120]);
        let mut whole = Scene::new();
        whole.paint([60, 40, 80, 60], [200, 40, 40], 0.006);
        let mut refiner = ClickRefiner::new(ClickRefineParams::default());
        assert!(refiner.start(&cut.view(), [65.0, 45.0]).is_err());
        assert_eq!(refiner.retry(&cut.view(), [65.0, 45.0]), Retry::Waiting);
        let Retry::Refined(r) = refiner.retry(&whole.view(), [65.0, 45.0]) else {
            panic!("refined once whole")
        };
        assert!((r.pixel[0] - 69.5).abs() < 0.3 && (r.pixel[1] - 49.5).abs() < 0.3);
        assert_eq!(
            refiner.retry(&whole.view(), r.pixel),
            Retry::Idle,
            "only once"
        );
        // A part never seen whole is given up after the retries.
        let mut refiner = ClickRefiner::new(ClickRefineParams::default());
        assert!(refiner.start(&cut.view(), [65.0, 45.0]).is_err());
        let outcomes: Vec<Retry> = (0..RETRY_FRAMES)
            .map(|_| refiner.retry(&cut.view(), [65.0, 45.0]))
            .collect();
        assert_eq!(outcomes.last(), Some(&Retry::GaveUp));
        assert_eq!(refiner.retry(&whole.view(), [65.0, 45.0]), Retry::Idle);
    }

    #[test]
    fn a_click_on_the_gripper_is_refused() {
        let mut s = Scene::new();
        s.mask([0, 0, 50, 50]);
        assert_eq!(s.refine([10.0, 10.0]), Err(ClickRefineRefusal::NotOnScene));
    }
}
