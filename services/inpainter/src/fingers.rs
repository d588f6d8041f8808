//! The fingers measured in the wrist camera's raw depth: the SG3 finger meshes of the URDF,
//! placed by the reported joints, are fitted to the depth the camera sees (trimmed
//! point-to-point ICP), which gives where the fingers really are against where the URDF and
//! the camera mounting say they are. The camera rides on the gripper body with the fingers,
//! so the difference is a fixed rigid motion for an episode (camera extrinsic and finger
//! offsets); a few fits at the start of a goal are enough, and their median is kept.

use std::collections::HashMap;
use std::path::PathBuf;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use shm_types::GripperCorrection;
use svm_camera_model::Pinhole;
use svm_kinematics::{LinkId, StretchJoints, StretchKinematics};

/// The links fitted: the fingers and their pads, which the camera sees in every frame.
pub const FINGER_LINKS: [&str; 4] = [
    "link_gripper_finger_left",
    "link_gripper_finger_right",
    "link_gripper_fingertip_left",
    "link_gripper_fingertip_right",
];

/// A point on a finger's surface with its outward normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Position.
    pub point: Point3<f64>,
    /// Outward unit normal.
    pub normal: Vector3<f64>,
}

/// Why the finger model could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadFingerModelError {
    /// The URDF has no such link.
    #[error("the URDF has no link `{0}` (the finger model needs the SG3 gripper's links)")]
    MissingLink(String),
    /// The link has no visual mesh.
    #[error("URDF link `{0}` has no visual mesh")]
    NoMesh(String),
    /// The mesh file could not be read.
    #[error("cannot read the finger mesh {path}: {source}")]
    Read {
        /// The STL file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
}

/// Points sampled on the finger meshes, each set in its link's frame.
#[derive(Clone, Debug)]
pub struct FingerModel {
    links: Vec<(LinkId, Vec<SurfacePoint>)>,
}

impl FingerModel {
    /// Samples the URDF's finger meshes about every `spacing_m` metres.
    pub fn load(
        kinematics: &StretchKinematics,
        spacing_m: f64,
    ) -> Result<Self, LoadFingerModelError> {
        let model = kinematics.model();
        let mut links = Vec::with_capacity(FINGER_LINKS.len());
        for name in FINGER_LINKS {
            let link = model
                .link_id(name)
                .ok_or_else(|| LoadFingerModelError::MissingLink(name.to_string()))?;
            let visual = model
                .link(link)
                .visuals
                .first()
                .ok_or_else(|| LoadFingerModelError::NoMesh(name.to_string()))?;
            let read = |path: &std::path::Path| -> std::io::Result<Vec<stl_io::Triangle>> {
                let mut file = std::fs::File::open(path)?;
                Ok(stl_io::read_stl(&mut file)?.into_triangle_vec())
            };
            let triangles =
                read(&visual.mesh_path).map_err(|source| LoadFingerModelError::Read {
                    path: visual.mesh_path.clone(),
                    source,
                })?;
            let to_link = |v: &stl_io::Vertex| {
                visual.link_from_mesh
                    * Point3::new(
                        f64::from(v[0]) * visual.scale.x,
                        f64::from(v[1]) * visual.scale.y,
                        f64::from(v[2]) * visual.scale.z,
                    )
            };
            let mut points = Vec::new();
            for t in &triangles {
                let p = t.vertices.each_ref().map(to_link);
                sample_triangle(&p, spacing_m, &mut points);
            }
            links.push((link, points));
        }
        Ok(Self { links })
    }

    /// Sampled points in all.
    pub fn len(&self) -> usize {
        self.links.iter().map(|(_, p)| p.len()).sum()
    }

    /// Whether no point was sampled.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The model's points in the nominal camera optical frame (URDF, `joints`).
    pub fn in_camera(
        &self,
        kinematics: &StretchKinematics,
        joints: &StretchJoints,
    ) -> Vec<SurfacePoint> {
        let mut out = Vec::with_capacity(self.len());
        for (link, points) in &self.links {
            out.extend(moved(points, &camera_from_link(kinematics, joints, *link)));
        }
        out
    }
}

/// The push tool: a rod along the `link_grasp_center` x axis, held between the closed
/// fingertips. The wrist camera sees the part past the fingertips, from above and behind; its
/// end faces away. What a fit of it measures is where the rod lies across its axis and how it
/// tilts — the error a push carries into its contact — and nothing along the axis.
#[derive(Clone, Debug)]
pub struct PushToolModel {
    link: LinkId,
    points: Vec<SurfacePoint>,
}

/// The push tool's shape: a rod of `radius_m` from `from_m` to its tip at `reach_m` along the
/// `link_grasp_center` x axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RodShape {
    /// Radius (m).
    pub radius_m: f64,
    /// Where the rod's visible part starts along the axis (m, past `link_grasp_center`).
    pub from_m: f64,
    /// Its tip (m, past `link_grasp_center`).
    pub reach_m: f64,
}

impl RodShape {
    /// The project's push tool (the simulator's and the servo's): a 5 mm rod reaching 6 cm
    /// past the grasp centre, seen from 3 cm on (the fingertips hide the rest).
    pub const SHIPPED: Self = Self {
        radius_m: 0.005,
        from_m: 0.03,
        reach_m: 0.06,
    };
}

impl PushToolModel {
    /// The rod's side, sampled about every `spacing_m` metres.
    pub fn rod(kinematics: &StretchKinematics, shape: RodShape, spacing_m: f64) -> Self {
        let RodShape {
            radius_m,
            from_m,
            reach_m,
        } = shape;
        let around = ((std::f64::consts::TAU * radius_m / spacing_m).ceil() as usize).max(8);
        let along = (((reach_m - from_m) / spacing_m).ceil() as usize).max(1);
        let mut points = Vec::with_capacity(around * (along + 1));
        for i in 0..=along {
            let x = from_m + (reach_m - from_m) * i as f64 / along as f64;
            for k in 0..around {
                let (sin, cos) = (std::f64::consts::TAU * k as f64 / around as f64).sin_cos();
                points.push(SurfacePoint {
                    point: Point3::new(x, radius_m * cos, radius_m * sin),
                    normal: Vector3::new(0.0, cos, sin),
                });
            }
        }
        Self {
            link: kinematics.links.grasp_center,
            points,
        }
    }

    /// The rod's points in the nominal camera optical frame (URDF, `joints`).
    pub fn in_camera(
        &self,
        kinematics: &StretchKinematics,
        joints: &StretchJoints,
    ) -> Vec<SurfacePoint> {
        moved(
            &self.points,
            &camera_from_link(kinematics, joints, self.link),
        )
    }
}

/// `camera_from_link` of the nominal robot (URDF, `joints`).
fn camera_from_link(
    kinematics: &StretchKinematics,
    joints: &StretchJoints,
    link: LinkId,
) -> Isometry3<f64> {
    kinematics
        .odom_from_link(joints, kinematics.links.camera)
        .inverse()
        * kinematics.odom_from_link(joints, link)
}

/// Surface points moved by `x`.
pub fn moved(points: &[SurfacePoint], x: &Isometry3<f64>) -> Vec<SurfacePoint> {
    points
        .iter()
        .map(|s| SurfacePoint {
            point: x * s.point,
            normal: x.rotation * s.normal,
        })
        .collect()
}

/// The pixel box `(u0, u1, v0, v1)` around the points' projections, widened by `margin_px`
/// and clamped to the image, and the farthest point's depth.
fn projected_box(
    points: &[SurfacePoint],
    camera: &Pinhole,
    margin_px: f64,
) -> ((usize, usize, usize, usize), f64) {
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let mut z_far = 0.0f64;
    for s in points {
        if let Some([u, v]) = camera.project(&s.point) {
            (u0, v0, u1, v1) = (u0.min(u), v0.min(v), u1.max(u), v1.max(v));
            z_far = z_far.max(s.point.z);
        }
    }
    let (w, h) = (camera.width as f64, camera.height as f64);
    let clamp = |x: f64, size: f64| x.clamp(0.0, size - 1.0) as usize;
    (
        (
            clamp(u0 - margin_px, w),
            clamp(u1 + margin_px, w),
            clamp(v0 - margin_px, h),
            clamp(v1 + margin_px, h),
        ),
        z_far,
    )
}

/// The ICP of `model` onto `observed`, refused when it matched too few points or too loosely.
fn checked_icp(
    model: &[SurfacePoint],
    observed: &[Point3<f64>],
    params: &FitParams,
) -> Result<FingerFit, FitError> {
    let fit = icp(model, observed, params);
    let inlier_fraction = fit.inliers as f64 / observed.len() as f64;
    if fit.inliers < params.min_points
        || inlier_fraction < params.min_inlier_fraction
        || fit.residual_m > params.max_residual_m
    {
        return Err(FitError::Poor {
            inlier_percent: 100.0 * inlier_fraction,
            residual_mm: 1e3 * fit.residual_m,
        });
    }
    Ok(fit)
}

/// How the push tool is fitted once the fingers are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RodFitParams {
    /// Pixels around the rod's projection searched.
    pub margin_px: f64,
    /// Depth pixels within this of the fitted fingers are theirs, not the rod's (m).
    pub finger_clearance_m: f64,
    /// Depth pixels farther than this from the rod's prior surface are not taken (m).
    pub gate_m: f64,
    /// The ICP: search distances, iterations, and the fewest points and inliers of a fit.
    pub icp: FitParams,
}

impl Default for RodFitParams {
    fn default() -> Self {
        Self {
            margin_px: 25.0,
            finger_clearance_m: 0.003,
            gate_m: 0.015,
            icp: FitParams {
                stride: 1,
                search_m: (0.015, 0.0015),
                iterations: 16,
                min_points: 40,
                min_inlier_fraction: 0.2,
                max_residual_m: 0.0015,
                damping: 1e-4,
                ..FitParams::default()
            },
        }
    }
}

/// Fits the push tool's rod to a raw depth image, starting from `prior` (`observed_from_nominal`
/// of the fingers: the rod sits in them), with the fitted fingers' points `fingers` (camera
/// frame, already moved by `prior`) excluded. Returns the rod's own `observed_from_nominal`.
pub fn fit_push_tool(
    rod: &[SurfacePoint],
    fingers: &[SurfacePoint],
    prior: &Isometry3<f64>,
    depth: &[u16],
    depth_scale_m: f64,
    camera: &Pinhole,
    params: &RodFitParams,
) -> Result<FingerFit, FitError> {
    let visible = visible_points(&moved(rod, prior), camera);
    if visible.is_empty() {
        return Err(FitError::NotInView);
    }
    let ((u0, u1, v0, v1), _) = projected_box(&visible, camera, params.margin_px);
    let w = camera.width as usize;
    let rod_points: Vec<Point3<f64>> = visible.iter().map(|s| s.point).collect();
    let rod_grid = PointGrid::new(&rod_points, params.gate_m);
    let finger_points: Vec<Point3<f64>> = fingers.iter().map(|s| s.point).collect();
    let finger_grid = PointGrid::new(&finger_points, params.finger_clearance_m);
    let mut observed = Vec::new();
    for y in (v0..=v1).step_by(params.icp.stride.max(1)) {
        for x in (u0..=u1).step_by(params.icp.stride.max(1)) {
            let raw = depth[y * w + x];
            if raw == 0 {
                continue;
            }
            let q = camera.backproject([x as f64, y as f64], f64::from(raw) * depth_scale_m);
            if rod_grid.nearest(&rod_points, &q, params.gate_m).is_some()
                && finger_grid
                    .nearest(&finger_points, &q, params.finger_clearance_m)
                    .is_none()
            {
                observed.push(q);
            }
        }
    }
    if observed.len() < params.icp.min_points {
        return Err(FitError::TooFewPoints(observed.len()));
    }
    let fit = checked_icp(&visible, &observed, &params.icp)?;
    Ok(FingerFit {
        observed_from_nominal: fit.observed_from_nominal * prior,
        ..fit
    })
}

/// Centroids of a regular subdivision of a triangle, about `spacing` apart.
fn sample_triangle(p: &[Point3<f64>; 3], spacing: f64, out: &mut Vec<SurfacePoint>) {
    let Some(normal) = (p[1] - p[0]).cross(&(p[2] - p[0])).try_normalize(1e-18) else {
        return;
    };
    let longest = (p[1] - p[0])
        .norm()
        .max((p[2] - p[1]).norm())
        .max((p[0] - p[2]).norm());
    let k = (longest / spacing).ceil().max(1.0) as usize;
    let (e1, e2) = ((p[1] - p[0]) / k as f64, (p[2] - p[0]) / k as f64);
    for i in 0..k {
        for j in 0..k - i {
            // The upward sub-triangle (i, j), and the downward one beside it.
            let base = p[0] + e1 * i as f64 + e2 * j as f64;
            out.push(SurfacePoint {
                point: base + (e1 + e2) / 3.0,
                normal,
            });
            if i + j + 1 < k {
                out.push(SurfacePoint {
                    point: base + (e1 + e2) * (2.0 / 3.0),
                    normal,
                });
            }
        }
    }
}

/// How the fingers are fitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitParams {
    /// Depth pixels taken: every `stride`-th row and column.
    pub stride: usize,
    /// Pixels around the model's projection searched for the fingers.
    pub margin_px: f64,
    /// Depth beyond the model's farthest visible point still taken as finger (m).
    pub depth_margin_m: f64,
    /// Scene depth closer than this behind the fingers makes them unseparable (m): the fit is
    /// only made while the scene is farther.
    pub clearance_m: f64,
    /// The largest fraction of the searched pixels the scene may fill within the clearance.
    pub max_scene_fraction: f64,
    /// Correspondence distance of the first and the last iterations (m).
    pub search_m: (f64, f64),
    /// ICP iterations.
    pub iterations: usize,
    /// Fewest matched points for a fit.
    pub min_points: usize,
    /// A fit matching fewer of its points than this is refused.
    pub min_inlier_fraction: f64,
    /// A fit whose RMS residual is larger is refused (m).
    pub max_residual_m: f64,
    /// Damping of the ICP's normal equations, per matched point: it holds the motions the
    /// surface does not constrain (along and about a rod's axis) where they are.
    pub damping: f64,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            stride: 4,
            margin_px: 25.0,
            depth_margin_m: 0.015,
            clearance_m: 0.05,
            max_scene_fraction: 0.05,
            search_m: (0.015, 0.004),
            iterations: 16,
            min_points: 200,
            min_inlier_fraction: 0.8,
            max_residual_m: 0.002,
            damping: 1e-9,
        }
    }
}

/// A fit of the fingers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerFit {
    /// Takes the nominal finger points onto the observed ones (camera optical frame).
    pub observed_from_nominal: Isometry3<f64>,
    /// RMS distance of the matched points (m).
    pub residual_m: f64,
    /// Observed points matched in the last iteration.
    pub inliers: usize,
    /// Observed points taken.
    pub observed: usize,
}

/// Why a frame gave no fit.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The model falls outside the image.
    #[error("the fingers' model is not in the image")]
    NotInView,
    /// Too few finger pixels with depth.
    #[error("{0} depth pixels on the part fitted, too few")]
    TooFewPoints(usize),
    /// The scene is too close behind the fingers to tell them apart.
    #[error(
        "the scene is within {clearance_m} m behind the fingers in {percent:.0} % of the pixels"
    )]
    SceneTooClose {
        /// [`FitParams::clearance_m`].
        clearance_m: f64,
        /// Percentage of the searched pixels.
        percent: f64,
    },
    /// The fit did not match the fingers well.
    #[error("poor fit: {inlier_percent:.0} % of the points matched, RMS {residual_mm:.2} mm")]
    Poor {
        /// Matched points (%).
        inlier_percent: f64,
        /// RMS residual (mm).
        residual_mm: f64,
    },
}

/// Fits the nominal finger model (camera frame) to a raw depth image.
pub fn fit_fingers(
    model: &[SurfacePoint],
    depth: &[u16],
    depth_scale_m: f64,
    camera: &Pinhole,
    params: &FitParams,
) -> Result<FingerFit, FitError> {
    let visible = visible_points(model, camera);
    if visible.is_empty() {
        return Err(FitError::NotInView);
    }
    // The pixels around the model's projection, and the depths the fingers can have.
    let ((u0, u1, v0, v1), z_far) = projected_box(&visible, camera, params.margin_px);
    let w = camera.width as usize;
    let z_max = z_far + params.depth_margin_m;
    let mut observed = Vec::new();
    let mut scene_close = 0usize;
    let mut searched = 0usize;
    for y in (v0..=v1).step_by(params.stride) {
        for x in (u0..=u1).step_by(params.stride) {
            let raw = depth[y * w + x];
            if raw == 0 {
                continue;
            }
            searched += 1;
            let z = f64::from(raw) * depth_scale_m;
            if z <= z_max {
                observed.push(camera.backproject([x as f64, y as f64], z));
            } else if z <= z_max + params.clearance_m {
                scene_close += 1;
            }
        }
    }
    if observed.len() < params.min_points {
        return Err(FitError::TooFewPoints(observed.len()));
    }
    let fraction = scene_close as f64 / searched.max(1) as f64;
    if fraction > params.max_scene_fraction {
        return Err(FitError::SceneTooClose {
            clearance_m: params.clearance_m,
            percent: 100.0 * fraction,
        });
    }
    checked_icp(&visible, &observed, params)
}

/// The model points the camera sees: facing it, and nearest in their patch of the image.
fn visible_points(model: &[SurfacePoint], camera: &Pinhole) -> Vec<SurfacePoint> {
    const CELL_PX: f64 = 3.0;
    const BEHIND_M: f64 = 0.003;
    let facing: Vec<(SurfacePoint, [f64; 2])> = model
        .iter()
        .filter(|s| s.point.z > 0.0 && s.normal.dot(&s.point.coords) < 0.0)
        .filter_map(|s| camera.project(&s.point).map(|px| (*s, px)))
        .filter(|(_, px)| camera.contains(*px))
        .collect();
    let cell = |[u, v]: [f64; 2]| ((u / CELL_PX) as i32, (v / CELL_PX) as i32);
    let mut nearest: HashMap<(i32, i32), f64> = HashMap::new();
    for (s, px) in &facing {
        let z = nearest.entry(cell(*px)).or_insert(f64::MAX);
        *z = z.min(s.point.z);
    }
    facing
        .into_iter()
        .filter(|(s, px)| {
            nearest
                .get(&cell(*px))
                .is_some_and(|z| s.point.z <= z + BEHIND_M)
        })
        .map(|(s, _)| s)
        .collect()
}

/// Trimmed point-to-plane ICP: `Y` takes observed points onto the model's surface, re-matched
/// each iteration within a search distance that shrinks from the first to the last (point to
/// plane converges in a few iterations where point to point slides along the fingers); the
/// result is `Y⁻¹`.
fn icp(model: &[SurfacePoint], observed: &[Point3<f64>], params: &FitParams) -> FingerFit {
    let (first, last) = params.search_m;
    let mut model_from_observed = Isometry3::identity();
    let mut inliers = 0;
    let mut residual = f64::INFINITY;
    let n = params.iterations.max(3);
    // Three search distances, from the first to the last geometrically; at each the model is
    // thinned to a third of it, which is as precise as that distance allows and keeps the
    // neighbour search to a few hundred points.
    let levels = [first, (first * last).sqrt(), last];
    let mut level = usize::MAX;
    let mut thinned: Vec<SurfacePoint> = Vec::new();
    let mut points: Vec<Point3<f64>> = Vec::new();
    let mut grid = PointGrid::new(&[], 1.0);
    for k in 0..n {
        let at = (3 * k / n).min(2);
        let search = levels[at];
        if at != level {
            level = at;
            thinned = thin(model, search / 3.0);
            points = thinned.iter().map(|s| s.point).collect();
            grid = PointGrid::new(&points, search);
        }
        let model = &thinned;
        // Normal equations of the linearised residual (q − m)·n + ω·(q × n) + t·n.
        let mut ata = nalgebra::Matrix6::<f64>::zeros();
        let mut atb = nalgebra::Vector6::<f64>::zeros();
        let mut squared = 0.0;
        inliers = 0;
        for o in observed {
            let q = model_from_observed * o;
            let Some((i, d2)) = grid.nearest(&points, &q, search) else {
                continue;
            };
            let s = &model[i];
            let c = q.coords.cross(&s.normal);
            let row = nalgebra::Vector6::new(c.x, c.y, c.z, s.normal.x, s.normal.y, s.normal.z);
            let r = (q - s.point).dot(&s.normal);
            ata += row * row.transpose();
            atb -= row * r;
            squared += d2;
            inliers += 1;
        }
        residual = (squared / inliers.max(1) as f64).sqrt();
        if inliers < 6 {
            break;
        }
        // A little damping keeps directions the fingers do not constrain where they are.
        ata += nalgebra::Matrix6::identity() * params.damping * inliers as f64;
        let Some(x) = ata.cholesky().map(|c| c.solve(&atb)) else {
            break;
        };
        let step = Isometry3::from_parts(
            Translation3::new(x[3], x[4], x[5]),
            UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2])),
        );
        model_from_observed = step * model_from_observed;
    }
    FingerFit {
        observed_from_nominal: model_from_observed.inverse(),
        residual_m: residual,
        inliers,
        observed: observed.len(),
    }
}

/// One point per `cell`-sized voxel.
fn thin(model: &[SurfacePoint], cell: f64) -> Vec<SurfacePoint> {
    let mut seen = std::collections::HashSet::new();
    model
        .iter()
        .filter(|s| seen.insert(PointGrid::key(&s.point, cell)))
        .copied()
        .collect()
}

/// A uniform grid over points for nearest-neighbour queries within one cell.
struct PointGrid {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<u32>>,
}

impl PointGrid {
    fn new(points: &[Point3<f64>], cell: f64) -> Self {
        let mut cells: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            cells.entry(Self::key(p, cell)).or_default().push(i as u32);
        }
        Self { cell, cells }
    }

    fn key(p: &Point3<f64>, cell: f64) -> (i64, i64, i64) {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    }

    /// The nearest point within `radius` (≤ the cell size) and its squared distance.
    fn nearest(
        &self,
        points: &[Point3<f64>],
        q: &Point3<f64>,
        radius: f64,
    ) -> Option<(usize, f64)> {
        let (kx, ky, kz) = Self::key(q, self.cell);
        let mut best: Option<(usize, f64)> = None;
        let r2 = radius * radius;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(ids) = self.cells.get(&(kx + dx, ky + dy, kz + dz)) else {
                        continue;
                    };
                    for &i in ids {
                        let p = points[i as usize];
                        let d2 = (p - q).norm_squared();
                        if d2 <= r2 && best.is_none_or(|(_, b)| d2 < b) {
                            best = Some((i as usize, d2));
                        }
                    }
                }
            }
        }
        best
    }
}

/// Which part of the gripper a goal's tool is: the grasp centre between the fingers, or the
/// push tool held in them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ToolPart {
    /// A grasp: the fingers are fitted.
    Fingers,
    /// A push: the fingers, then the rod in them.
    PushTool,
}

/// What one frame's fits gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The fingers' fit (none once their estimate is fixed).
    pub fingers: Option<Result<FingerFit, FitError>>,
    /// The push tool's fit (push goals only; none once its estimate is fixed).
    pub rod: Option<Result<FingerFit, FitError>>,
}

/// The fits of one goal and the correction they give: the median of each component over the
/// frames fitted so far, fixed once [`FingerObserver::FRAMES`] are in (the camera and the
/// fingers do not move against each other within an episode). For a push, the push tool's
/// fits — each started from the fingers' — give the correction once one is in; a rod the
/// camera does not see (hidden behind the fingertips) leaves the fingers' correction.
pub struct FingerObserver {
    model: FingerModel,
    params: FitParams,
    rod: Option<(PushToolModel, RodFitParams)>,
    fits: Vec<([f64; 6], f64)>,
    rod_fits: Vec<([f64; 6], f64)>,
    rod_tries: usize,
    /// The medians of `fits` and `rod_fits`, recomputed when one is added (not on every frame
    /// that carries them).
    fingers_correction: GripperCorrection,
    rod_correction: GripperCorrection,
    frames_seen: u64,
}

impl FingerObserver {
    /// Fits kept for the estimate.
    pub const FRAMES: usize = 7;
    /// A fit is tried on every this many frames (the others pass straight through).
    pub const EVERY: u64 = 2;
    /// Frames on which the push tool is tried before its estimate is given up.
    pub const ROD_TRIES: usize = 14;

    /// An observer of `model`.
    pub fn new(model: FingerModel, params: FitParams) -> Self {
        Self {
            model,
            params,
            rod: None,
            fits: Vec::with_capacity(Self::FRAMES),
            rod_fits: Vec::with_capacity(Self::FRAMES),
            rod_tries: 0,
            fingers_correction: GripperCorrection::default(),
            rod_correction: GripperCorrection::default(),
            frames_seen: 0,
        }
    }

    /// Also fits the push tool `rod` on push goals.
    pub fn with_push_tool(mut self, rod: PushToolModel, params: RodFitParams) -> Self {
        self.rod = Some((rod, params));
        self
    }

    /// Forgets the fits (a new goal).
    pub fn reset(&mut self) {
        self.fits.clear();
        self.rod_fits.clear();
        self.rod_tries = 0;
        self.fingers_correction = GripperCorrection::default();
        self.rod_correction = GripperCorrection::default();
        self.frames_seen = 0;
    }

    fn fingers_settled(&self) -> bool {
        self.fits.len() >= Self::FRAMES
    }

    fn rod_settled(&self) -> bool {
        self.rod.is_none()
            || self.rod_fits.len() >= Self::FRAMES
            || self.rod_tries >= Self::ROD_TRIES
    }

    /// Whether the estimate of `part` is fixed.
    pub fn settled(&self, part: ToolPart) -> bool {
        self.fingers_settled() && (part == ToolPart::Fingers || self.rod_settled())
    }

    /// Fits the fingers (and for a push the rod) in a raw depth frame, unless the estimate is
    /// fixed or this frame is skipped, with the reported `joints` at its capture.
    pub fn observe(
        &mut self,
        kinematics: &StretchKinematics,
        joints: &StretchJoints,
        depth: &[u16],
        depth_scale_m: f64,
        camera: &Pinhole,
        part: ToolPart,
    ) -> Option<Observation> {
        self.frames_seen += 1;
        if self.settled(part) || !(self.frames_seen - 1).is_multiple_of(Self::EVERY) {
            return None;
        }
        let model = self.model.in_camera(kinematics, joints);
        let mut observation = Observation {
            fingers: None,
            rod: None,
        };
        // The fingers' fit of this frame, or their fixed estimate, is where the rod starts.
        let prior = if self.fingers_settled() {
            Some(observed_from_nominal(&self.fingers_correction))
        } else {
            let result = fit_fingers(&model, depth, depth_scale_m, camera, &self.params);
            let fitted = result.as_ref().ok().map(|fit| fit.observed_from_nominal);
            if let Ok(fit) = &result {
                self.fits
                    .push((components(&fit.observed_from_nominal), fit.residual_m));
                self.fingers_correction = median_of(&self.fits);
            }
            observation.fingers = Some(result);
            fitted
        };
        if let (ToolPart::PushTool, false, Some(prior), Some((rod, params))) =
            (part, self.rod_settled(), prior, self.rod.as_ref())
        {
            self.rod_tries += 1;
            let result = fit_push_tool(
                &rod.in_camera(kinematics, joints),
                &moved(&model, &prior),
                &prior,
                depth,
                depth_scale_m,
                camera,
                params,
            );
            if let Ok(fit) = &result {
                self.rod_fits
                    .push((components(&fit.observed_from_nominal), fit.residual_m));
                self.rod_correction = median_of(&self.rod_fits);
            }
            observation.rod = Some(result);
        }
        Some(observation)
    }

    /// The correction so far (`frames` = 0 while there is none): the push tool's once one of
    /// its fits is in, the fingers' before and for a grasp. A new goal starts with `reset`, so
    /// only a push goal ever has rod fits.
    pub fn correction(&self) -> GripperCorrection {
        if self.rod_measured() {
            self.rod_correction
        } else {
            self.fingers_correction
        }
    }

    /// Whether the correction in use is the push tool's own.
    pub fn rod_measured(&self) -> bool {
        !self.rod_fits.is_empty()
    }
}

/// Translation then rotation vector.
fn components(x: &Isometry3<f64>) -> [f64; 6] {
    let r = x.rotation.scaled_axis();
    let t = x.translation.vector;
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// The component-wise median of fits (at least one) and their RMS residual.
fn median_of(fits: &[([f64; 6], f64)]) -> GripperCorrection {
    let median = |k: usize| {
        let mut v: Vec<f64> = fits.iter().map(|(c, _)| c[k]).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let rms = (fits.iter().map(|(_, r)| r * r).sum::<f64>() / fits.len() as f64).sqrt();
    GripperCorrection {
        translation_m: [median(0), median(1), median(2)],
        rotation_rad: [median(3), median(4), median(5)],
        frames: fits.len() as u32,
        residual_mm: (1e3 * rms) as f32,
    }
}

/// `observed_from_nominal` of a correction (identity when it has none).
pub fn observed_from_nominal(c: &GripperCorrection) -> Isometry3<f64> {
    if !c.is_measured() {
        return Isometry3::identity();
    }
    Isometry3::from_parts(
        Translation3::from(Vector3::from(c.translation_m)),
        UnitQuaternion::from_scaled_axis(Vector3::from(c.rotation_rad)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinematics() -> StretchKinematics {
        match StretchKinematics::load_default() {
            Ok(k) => k,
            Err(e) => panic!("shipped URDF: {e}"),
        }
    }

    /// Depth of the model's points moved by `x`, splatted (z-buffered) into an image over a far
    /// background, as a camera would see fingers that sit off the nominal ones by `x`.
    fn depth_of(
        model: &[SurfacePoint],
        x: &Isometry3<f64>,
        camera: &Pinhole,
        background_m: f64,
    ) -> Vec<u16> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut depth = vec![(background_m / 1e-4) as u16; w * h];
        for s in model {
            let p = x * s.point;
            let Some([u, v]) = camera.project(&p) else {
                continue;
            };
            for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                let (u, v) = ((u + du - 0.5).round(), (v + dv - 0.5).round());
                if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
                    continue;
                }
                let i = v as usize * w + u as usize;
                depth[i] = depth[i].min((p.z / 1e-4) as u16);
            }
        }
        depth
    }

    fn camera() -> Pinhole {
        Pinhole {
            width: 640,
            height: 480,
            fx: 383.0,
            fy: 383.0,
            cx: 320.0,
            cy: 240.0,
        }
    }

    #[test]
    fn triangles_are_sampled_at_the_spacing() {
        let tri = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.01, 0.0, 0.0),
            Point3::new(0.0, 0.01, 0.0),
        ];
        let mut out = Vec::new();
        sample_triangle(&tri, 0.001, &mut out);
        assert_eq!(out.len(), 225, "k² sub-triangles for k = ⌈√2 · 10⌉ = 15");
        assert!(out
            .iter()
            .all(|s| s.point.x + s.point.y < 0.01 && s.normal.z == 1.0));
    }

    #[test]
    fn the_fit_finds_fingers_that_sit_off_the_urdf() {
        let k = kinematics();
        let model = FingerModel::load(&k, 0.0007).expect("finger meshes");
        assert!(model.len() > 1000, "{} points", model.len());
        let joints = StretchJoints::default();
        let nominal = model.in_camera(&k, &joints);
        // 3 mm and 1° of camera error and 2 mm of finger offset, about what v2 draws.
        let x = Isometry3::from_parts(
            Translation3::new(0.003, -0.004, 0.002),
            UnitQuaternion::from_euler_angles(0.012, -0.015, 0.01),
        );
        let depth = depth_of(&nominal, &x, &camera(), 0.6);
        let coarse = FingerModel::load(&k, 0.0015).expect("finger meshes");
        let fit = fit_fingers(
            &coarse.in_camera(&k, &joints),
            &depth,
            1e-4,
            &camera(),
            &FitParams::default(),
        )
        .expect("a fit");
        // What matters is the tool: the grasp centre, and the push-tool tip 6 cm on.
        let camera_from_odom = k.odom_from_link(&joints, k.links.camera).inverse();
        let grasp = camera_from_odom * k.odom_from_link(&joints, k.links.grasp_center);
        for tool in [Point3::origin(), Point3::new(0.06, 0.0, 0.0)] {
            let p = grasp * tool;
            let error = (fit.observed_from_nominal * p - x * p).norm();
            assert!(error < 0.0008, "tool {tool:?}: {:.2} mm off", 1e3 * error);
            assert!((x * p - p).norm() > 0.004, "the offset itself is larger");
        }
    }

    #[test]
    fn no_fit_when_the_scene_is_at_the_fingers() {
        let k = kinematics();
        let model = FingerModel::load(&k, 0.0015).expect("finger meshes");
        let joints = StretchJoints::default();
        let nominal = model.in_camera(&k, &joints);
        let far = nominal.iter().map(|s| s.point.z).fold(0.0, f64::max);
        let depth = depth_of(&nominal, &Isometry3::identity(), &camera(), far + 0.03);
        let fit = fit_fingers(&nominal, &depth, 1e-4, &camera(), &FitParams::default());
        assert!(
            matches!(fit, Err(FitError::SceneTooClose { .. })),
            "{fit:?}"
        );
    }

    #[test]
    fn the_observer_keeps_the_median_and_settles() {
        let k = kinematics();
        let model = FingerModel::load(&k, 0.0015).expect("finger meshes");
        let joints = StretchJoints::default();
        let nominal = model.in_camera(&k, &joints);
        let x = Isometry3::translation(0.002, 0.001, -0.003);
        let depth = depth_of(&nominal, &x, &camera(), 0.6);
        let mut observer = FingerObserver::new(model, FitParams::default());
        assert!(!observer.correction().is_measured());
        let mut tried = 0;
        while !observer.settled(ToolPart::Fingers) {
            if let Some(o) =
                observer.observe(&k, &joints, &depth, 1e-4, &camera(), ToolPart::Fingers)
            {
                assert!(o.rod.is_none(), "a grasp fits no rod");
                o.fingers.expect("the fingers tried").expect("a fit");
                tried += 1;
            }
            assert!(tried <= FingerObserver::FRAMES);
        }
        let c = observer.correction();
        assert_eq!(c.frames as usize, FingerObserver::FRAMES);
        let t = Vector3::from(c.translation_m);
        let p = nominal[0].point;
        let error = (observed_from_nominal(&c) * p - x * p).norm();
        assert!(error < 0.0008, "{:.2} mm off (t = {t:?})", 1e3 * error);
        observer.reset();
        assert!(!observer.correction().is_measured());
    }

    #[test]
    fn a_push_measures_the_rod_in_the_fingers_and_falls_back_to_the_fingers_without_it() {
        let k = kinematics();
        let fingers = FingerModel::load(&k, 0.0015).expect("finger meshes");
        let rod = PushToolModel::rod(&k, RodShape::SHIPPED, 0.001);
        let joints = StretchJoints::default();
        let nominal = fingers.in_camera(&k, &joints);
        let x_fingers = Isometry3::translation(0.002, 0.001, -0.003);
        // The rod 3 mm up and 2 mm aside in the fingers, tilted 2 degrees.
        let x_rod = Isometry3::from_parts(
            Translation3::new(0.004, -0.002, -0.003),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.035, 0.0, 0.0)),
        );
        let rod_nominal = rod.in_camera(&k, &joints);
        let mut scene = nominal.clone();
        scene.extend(moved(&rod_nominal, &(x_fingers.inverse() * x_rod)));
        let with_rod = depth_of(&scene, &x_fingers, &camera(), 0.6);
        let without_rod = depth_of(&nominal, &x_fingers, &camera(), 0.6);
        let tip = k.odom_from_link(&joints, k.links.camera).inverse()
            * k.odom_from_link(&joints, k.links.grasp_center)
            * Point3::new(RodShape::SHIPPED.reach_m, 0.0, 0.0);
        for (depth, seen) in [(&with_rod, true), (&without_rod, false)] {
            let mut observer = FingerObserver::new(fingers.clone(), FitParams::default())
                .with_push_tool(rod.clone(), RodFitParams::default());
            let mut frames = 0;
            while !observer.settled(ToolPart::PushTool) {
                observer.observe(&k, &joints, depth, 1e-4, &camera(), ToolPart::PushTool);
                frames += 1;
                assert!(frames < 100, "the observer settles");
            }
            assert_eq!(observer.rod_measured(), seen);
            let c = observer.correction();
            let truth = if seen { x_rod } else { x_fingers };
            let error = (observed_from_nominal(&c) * tip - truth * tip).norm();
            assert!(
                error < 0.001,
                "rod seen: {seen}: the tip {:.2} mm off",
                1e3 * error
            );
        }
    }
}
