//! Seeded procedural household scenes for the six task families, with their ground truth.
//!
//! Each family is built in a local frame attached to the surface that carries the target
//! (x to the right as seen from the robot, y up, z out of the surface towards the robot), then
//! placed in `odom` in front of the wrist camera at the family's start pose, as a navigation
//! step to a pre-grasp pose would leave the robot.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use svm_camera_model::Pinhole;
use svm_kinematics::{StretchJoints, StretchKinematics};

use crate::geometry::{Role, Shape, Solid};
use crate::material::{palette, Material, MaterialKind};
use crate::spec::{
    ButtonShape, Count, Draw, FamilyStart, HandleStyle, KnobShape, MujocoSpec, Orientation,
    SceneSpec, Span,
};

pub use shm_types::{Interaction, TaskFamily, UnknownFamily};

/// Where an interaction counts as a success: a disc or rectangle on a plane, with a depth
/// band along the normal. All in odom.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TargetRegion {
    /// The region's centre.
    pub center: Point3<f64>,
    /// Unit normal, pointing out of the surface towards the robot.
    pub normal: Vector3<f64>,
    /// In-plane unit axes (u is the long axis of bars and books, v completes the frame).
    pub u: Vector3<f64>,
    /// The second in-plane axis.
    pub v: Vector3<f64>,
    /// Half-size along `u` (m; the radius of a disc).
    pub half_u: f64,
    /// Half-size along `v` (m).
    pub half_v: f64,
    /// Disc of radius `half_u` instead of a rectangle.
    pub round: bool,
    /// Accepted offsets along the normal: `[-behind, front]`.
    pub behind: f64,
    /// Accepted offset in front of the surface (m).
    pub front: f64,
}

impl TargetRegion {
    /// Offsets of `p` from the region centre along (u, v, normal).
    pub fn local(&self, p: &Point3<f64>) -> [f64; 3] {
        let d = p - self.center;
        [d.dot(&self.u), d.dot(&self.v), d.dot(&self.normal)]
    }

    /// Whether `p` lies inside the region.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let [a, b, n] = self.local(p);
        let lateral = if self.round {
            (a * a + b * b).sqrt() <= self.half_u
        } else {
            a.abs() <= self.half_u && b.abs() <= self.half_v
        };
        lateral && n >= -self.behind && n <= self.front
    }
}

/// How far the open SG3's fingertips sweep to either side of the grasp centre as they close
/// (m): a handle bar anywhere in that sweep ends up between them.
pub const SG3_SWEEP_HALF_M: f64 = 0.03;

/// How the end of an episode is judged (docs/simulation.md). Each family's rule is built next to
/// its generator, in the frame of the target's [`TargetRegion`], where its tolerances are
/// documented.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum SuccessRule {
    /// A push: the tool axis' hit point on the target object, inside the region (laterally
    /// and within its depth band).
    Push,
    /// A knob: the grasp centre within `0.6 · radius` of the region centre across the
    /// fingers' closing direction and within `radius` along it, and the fingertips at least
    /// `tips_behind_m` behind the knob's front face (past its widest part).
    Knob {
        /// The knob's radius (half its width for a square knob), m.
        radius: f64,
        /// How far behind the front face the fingertips must reach, m.
        tips_behind_m: f64,
    },
    /// A handle: the bar (the region's `u` axis through its centre, within `half_u`) crossed
    /// by the fingertips' sweep (±[`SG3_SWEEP_HALF_M`] along the closing direction), with the
    /// fingertips past the bar's back.
    Handle {
        /// The bar's radius, m.
        bar_radius: f64,
    },
}

/// The gripper as judged for a grasp: where the grasp centre is, which way the fingers close
/// and point, and how far the fingertips reach past the centre (all true, odom).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspPose {
    /// `link_grasp_center`'s origin.
    pub center: Point3<f64>,
    /// Unit vector from the right fingertip to the left one.
    pub closing: Vector3<f64>,
    /// Unit vector along which the fingers point.
    pub pointing: Vector3<f64>,
    /// How far the fingertips reach past the grasp centre along `pointing`, m.
    pub tip_reach_m: f64,
}

/// A success judgement from simulator truth.
#[derive(Clone, Debug, Serialize)]
pub struct Judgement {
    /// Judged a success.
    pub success: bool,
    /// Offsets of the judged point from the target region centre (u, v, normal), m.
    pub offset_m: [f64; 3],
    /// Distance from the judged point to the target point, m.
    pub error_m: f64,
    /// Why, in words.
    pub reason: String,
}

impl TargetTruth {
    /// Judges a push whose tool axis met a surface of `object` at `point` (odom, true).
    pub fn judge_push(&self, point: &Point3<f64>, object: usize, role: Role) -> Judgement {
        let region = &self.region;
        let offset_m = region.local(point);
        let error_m = (point - self.point).norm();
        let (success, reason) = if object != self.object {
            (false, format!("pushed a {role:?} object, not the target"))
        } else if !region.contains(point) {
            (
                false,
                "touched the target outside its success region".into(),
            )
        } else {
            (true, "pushed the target inside its success region".into())
        };
        Judgement {
            success,
            offset_m,
            error_m,
            reason,
        }
    }

    /// Judges a grasp by this target's rule.
    pub fn judge_grasp(&self, grasp: &GraspPose) -> Judgement {
        let region = &self.region;
        let offset_m = region.local(&grasp.center);
        let error_m = (grasp.center - self.point).norm();
        let verdict = |success: bool, reason: &str| Judgement {
            success,
            offset_m,
            error_m,
            reason: reason.to_string(),
        };
        let n = region.normal;
        let in_plane = grasp.closing - n * grasp.closing.dot(&n);
        let Some(closing) = in_plane.try_normalize(1e-6) else {
            return verdict(false, "the fingers close along the surface normal");
        };
        let across = n.cross(&closing);
        let e = grasp.center - region.center;
        let tip = grasp.center + grasp.pointing * grasp.tip_reach_m;
        let tip_depth = -(tip - region.center).dot(&n);
        match self.rule {
            SuccessRule::Push => verdict(false, "a push target cannot be grasped"),
            SuccessRule::Knob {
                radius,
                tips_behind_m,
            } => {
                if e.dot(&across).abs() > 0.6 * radius {
                    verdict(
                        false,
                        "grasp centre beside the knob across the fingers: the pull slips off",
                    )
                } else if e.dot(&closing).abs() > radius {
                    verdict(false, "grasp centre beside the knob along the fingers")
                } else if tip_depth < tips_behind_m {
                    verdict(
                        false,
                        "fingertips close in front of the knob's widest part: the pull slips off",
                    )
                } else {
                    verdict(true, "the fingertips close behind the knob")
                }
            }
            SuccessRule::Handle { bar_radius } => {
                let (u, v) = (region.u, region.v);
                let closing_across_bar = closing.dot(&v);
                if closing_across_bar.abs() < 0.2 {
                    return verdict(false, "the fingers close along the bar");
                }
                // Where the fingertips' sweep line crosses the bar's line.
                let t = -e.dot(&v) / closing_across_bar;
                let along = e.dot(&u) + t * closing.dot(&u);
                if t.abs() > SG3_SWEEP_HALF_M {
                    verdict(false, "the bar is outside the fingertips' sweep")
                } else if along.abs() > region.half_u {
                    verdict(false, "the fingers close beyond the bar's grip")
                } else if tip_depth < bar_radius {
                    verdict(
                        false,
                        "fingertips in front of the bar's back: they close in front of it",
                    )
                } else {
                    verdict(true, "the bar lies between the fingertips")
                }
            }
        }
    }
}

/// What moves when the target is operated, in a world with physics (MuJoCo): the Rust world's
/// targets stay still and it ignores this.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArticulationKind {
    /// A cabinet door on its hinge, opened by pulling its knob or handle.
    Door,
    /// A drawer on its slides, opened by pulling its knob.
    Drawer,
    /// A sprung push-button, pressed.
    Button,
    /// A rocker switch's paddle on its pivot, with a detent at either end.
    Rocker,
    /// A book sticking out of its row, pushed in with friction.
    Book,
}

impl ArticulationKind {
    /// Whether the task is judged by the furthest the part went (a push-button springs back
    /// when released) rather than where it ended (a door, drawer, rocker or book stays).
    pub fn judged_at_peak(self) -> bool {
        self == ArticulationKind::Button
    }

    /// What the joint's position measures, for reports.
    pub fn what(self) -> &'static str {
        match self {
            ArticulationKind::Door => "door opening",
            ArticulationKind::Drawer => "drawer opening",
            ArticulationKind::Button => "button travel",
            ArticulationKind::Rocker => "rocker turn",
            ArticulationKind::Book => "book pushed in",
        }
    }
}

/// How an articulation moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointKind {
    /// A rotation about `axis` through `anchor` (rad).
    Hinge,
    /// A translation along `axis` (m).
    Slide,
}

/// The target's articulation: its moving solids, its joint and the physics drawn for this
/// episode from the scene file's `[mujoco]` table (sources in docs/mujoco.md). The joint's
/// position starts at 0 and grows in the task's direction (opening, pressing, flipping,
/// pushing in).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Articulation {
    /// What it is.
    pub kind: ArticulationKind,
    /// How it moves.
    pub joint: JointKind,
    /// The solids that move with it (indices into [`Scene::solids`]).
    pub solids: Vec<usize>,
    /// A point on the joint's axis (odom).
    pub anchor: Point3<f64>,
    /// The joint's unit axis (odom); positive motion is the task's direction.
    pub axis: Vector3<f64>,
    /// The joint's range (rad or m).
    pub range: [f64; 2],
    /// The task is done once the position passes this (rad or m).
    pub success_at: f64,
    /// The moving part's mass (kg).
    pub mass_kg: f64,
    /// Dry friction of the joint (N, or N m for a hinge).
    pub friction: f64,
    /// A spring pushing it back to 0 (N/m or N m/rad; a button's return spring).
    pub spring_stiffness: f64,
    /// The spring's force (or torque) at 0, holding it against its rest stop.
    pub spring_preload: f64,
    /// The torque (N m) a rocker's detent holds it at either end with: pushed past the
    /// middle of its range it snaps to the other end.
    pub detent_torque_nm: f64,
    /// What a head-camera estimate before the task makes of the axis (odom): the opening
    /// after a grasp follows this, not the truth (the `[mujoco]` table's `opening_*` errors).
    pub estimated_anchor: Point3<f64>,
    /// The estimate of [`Articulation::axis`].
    pub estimated_axis: Vector3<f64>,
}

/// The gripper's physics for an episode in a world that has it (MuJoCo), drawn from the scene
/// file's `[mujoco]` table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GripPhysics {
    /// Sliding friction of the fingertip pads.
    pub finger_friction: f64,
    /// The squeeze at the fingertips (N).
    pub grip_force_n: f64,
}

impl JointKind {
    /// The unit of the joint's position.
    pub fn unit(self) -> &'static str {
        match self {
            JointKind::Hinge => "rad",
            JointKind::Slide => "m",
        }
    }
}

/// The geometry of a family's articulation, in the family's local frame, before its physics
/// is drawn.
struct LocalArticulation {
    kind: ArticulationKind,
    solids: std::ops::Range<usize>,
    anchor: Point3<f64>,
    axis: Vector3<f64>,
    /// The geometric limit of the travel (m or rad).
    limit: f64,
    /// Door: its area (m²); book: its volume (m³); rocker: the lever from pivot to the
    /// paddle's end (m); button: its protrusion (m).
    size: f64,
}

/// Ground truth of the target, for evaluation only: no pipeline stage may read it.
#[derive(Clone, Debug, Serialize)]
pub struct TargetTruth {
    /// The point the robot should reach: the knob's or button's front-face centre, the handle
    /// bar's centre, the book spine's centre, the centre of the paddle half to push.
    pub point: Point3<f64>,
    /// The surface normal there, out of the surface.
    pub normal: Vector3<f64>,
    /// The capture tolerance (m): the smaller half-size of the success region.
    pub tolerance_m: f64,
    /// Grasp or push.
    pub interaction: Interaction,
    /// The target's frame and, for a push, where the contact must end up.
    pub region: TargetRegion,
    /// How the end is judged.
    pub rule: SuccessRule,
    /// Object id of the target (see [`Solid::object`]).
    pub object: usize,
    /// A short description of the instance, e.g. "mushroom knob 32 mm, brass".
    pub description: String,
}

/// A directional light plus ambient term. `direction` points from the scene to the light.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Light {
    /// Unit vector from the scene to the light.
    pub direction: Vector3<f64>,
    /// Directional intensity.
    pub intensity: f64,
    /// Ambient intensity.
    pub ambient: f64,
}

/// A generated scene instance.
#[derive(Clone, Debug, Serialize)]
pub struct Scene {
    /// The task family.
    pub family: TaskFamily,
    /// The scene's seed.
    pub seed: u64,
    /// `family/seed`.
    pub id: String,
    /// Every solid.
    pub solids: Vec<Solid>,
    /// Every material, indexed by the solids.
    pub materials: Vec<Material>,
    /// The light.
    pub light: Light,
    /// The target, for judging.
    pub target: TargetTruth,
    /// The start pose (reported joints) at which the target is in front of the camera.
    pub start: StretchJoints,
    /// Labelled objects (targets and distractors) with their semantic label.
    pub objects: Vec<SceneObject>,
    /// What moves when the target is operated (used by the MuJoCo world only).
    pub articulation: Articulation,
    /// The gripper's physics (used by the MuJoCo world only).
    pub grip: GripPhysics,
}

/// A labelled object of the scene, for datasets and evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct SceneObject {
    /// The object's id (see [`Solid::object`]).
    pub id: usize,
    /// What a detector would call it.
    pub label: &'static str,
    /// Target or distractor.
    pub role: Role,
}

impl Scene {
    /// Signed distance from `p` (odom) to the nearest scene surface, and that solid's index.
    pub fn signed_distance(&self, p: &Point3<f64>) -> (f64, usize) {
        let mut best = (f64::INFINITY, usize::MAX);
        for (i, s) in self.solids.iter().enumerate() {
            let d = s.signed_distance(p);
            if d < best.0 {
                best = (d, i);
            }
        }
        best
    }
}

/// Why a scene could not be generated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum GenerateSceneError {
    #[error("{family} seed {seed}: no start pose within the joint limits puts the target {distance_m:.2} m ahead of the camera at height {height_m:.2} m")]
    Unreachable {
        family: TaskFamily,
        seed: u64,
        distance_m: f64,
        height_m: f64,
    },
}

/// Builds solids in the surface-local frame.
struct Builder {
    solids: Vec<Solid>,
    materials: Vec<Material>,
    objects: Vec<SceneObject>,
    next_object: usize,
}

impl Builder {
    fn new() -> Self {
        Self {
            solids: Vec::new(),
            materials: Vec::new(),
            objects: Vec::new(),
            next_object: 0,
        }
    }

    fn material(&mut self, m: Material) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    fn object(&mut self, label: &'static str, role: Role) -> usize {
        let id = self.next_object;
        self.next_object += 1;
        if role != Role::Static {
            self.objects.push(SceneObject { id, label, role });
        }
        id
    }

    fn add(
        &mut self,
        shape: Shape,
        pose: Isometry3<f64>,
        material: usize,
        role: Role,
        object: usize,
    ) {
        self.solids.push(Solid {
            shape,
            odom_from_solid: pose,
            material,
            role,
            object,
        });
    }

    /// An axis-aligned box from its min and max corners.
    fn cuboid(&mut self, min: [f64; 3], max: [f64; 3], material: usize, role: Role, object: usize) {
        let center = Translation3::new(
            0.5 * (min[0] + max[0]),
            0.5 * (min[1] + max[1]),
            0.5 * (min[2] + max[2]),
        );
        let half = [
            0.5 * (max[0] - min[0]).abs(),
            0.5 * (max[1] - min[1]).abs(),
            0.5 * (max[2] - min[2]).abs(),
        ];
        self.add(
            Shape::Box { half },
            Isometry3::from_parts(center, UnitQuaternion::identity()),
            material,
            role,
            object,
        );
    }

    /// A static panel (furniture) box.
    fn panel(&mut self, min: [f64; 3], max: [f64; 3], material: usize) {
        let object = self.object("furniture", Role::Static);
        self.cuboid(min, max, material, Role::Static, object);
    }

    /// A cylinder along `axis` through `center`.
    fn cylinder(
        &mut self,
        center: Point3<f64>,
        axis: Vector3<f64>,
        radius: f64,
        length: f64,
        part: Part,
    ) {
        let rotation =
            UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        self.add(
            Shape::Cylinder {
                radius,
                half_height: 0.5 * length,
            },
            Isometry3::from_parts(Translation3::from(center.coords), rotation),
            part.material,
            part.role,
            part.object,
        );
    }
}

/// Material, role and object of a solid being built.
#[derive(Clone, Copy)]
struct Part {
    material: usize,
    role: Role,
    object: usize,
}

fn uniform(rng: &mut ChaCha8Rng, s: Span) -> f64 {
    if s.1 > s.0 {
        rng.random_range(s.0..=s.1)
    } else {
        s.0
    }
}

/// A family's start ranges: camera distance, target height, wrist pitch and the view's draws.
fn family_start(spec: &SceneSpec, family: TaskFamily) -> (Span, Span, Span, &FamilyStart) {
    match family {
        TaskFamily::KnobCabinet => {
            let f = &spec.knob_cabinet;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
        TaskFamily::KnobDrawer => {
            let f = &spec.knob_drawer;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
        TaskFamily::HandleCabinet => {
            let f = &spec.handle_cabinet;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
        TaskFamily::LightButton => {
            let f = &spec.light_button;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
        TaskFamily::BookPush => {
            let f = &spec.book_push;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
        TaskFamily::ToggleSwitch => {
            let f = &spec.toggle_switch;
            (f.distance_m, f.target_height_m, f.wrist_pitch_rad, &f.start)
        }
    }
}

/// The ranges a start view is drawn from, from the family's table.
#[derive(Clone, Copy)]
struct StartSpans {
    /// Camera to target (m), unless a door's stance replaces it.
    distance: Span,
    /// The target's height (m).
    height: Span,
}

/// Where the target lies in the start view, drawn in the order the scenes depend on.
struct StartView {
    /// A door's hinge side, when the start has hinged stances.
    hinge: Option<HingeSide>,
    /// Camera to target along the optical axis (m).
    distance: f64,
    /// The target's wanted height (m).
    want_height: f64,
    /// The target off the optical axis along camera x and y (m).
    lateral: [f64; 2],
    /// The surface normal's yaw against the camera's heading (rad).
    surface_yaw: f64,
}

impl StartView {
    /// Draws the view from `rng`; a door's side comes from `side_seed`'s own stream.
    fn draw(
        rng: &mut ChaCha8Rng,
        start_draws: &FamilyStart,
        spans: StartSpans,
        side_seed: u64,
    ) -> Self {
        // A door's stance follows its hinge (MOSART's goals do): the side comes from a stream
        // of its own, so the scene's other draws are those of a start without stances.
        let stance = start_draws.hinged.map(|hinged| {
            let mut side_rng = ChaCha8Rng::seed_from_u64(side_seed ^ 0x6869_6e67_6500_0001);
            if side_rng.random_bool(0.5) {
                (HingeSide::Left, hinged.left)
            } else {
                (HingeSide::Right, hinged.right)
            }
        });
        let hinge = stance.map(|(side, _)| side);
        let distance = uniform(rng, stance.map_or(spans.distance, |(_, s)| s.distance_m));
        let want_height = uniform(rng, spans.height);
        let lateral = [
            draw(rng, start_draws.lateral_m),
            draw(rng, start_draws.vertical_m),
        ];
        let surface_yaw = match stance {
            // Positive toward the hinge: the camera stands on the hinge's side of the target.
            Some((side, s)) => side.toward_hinge() * draw(rng, s.surface_yaw_deg),
            None => draw(rng, start_draws.surface_yaw_deg),
        }
        .to_radians();
        Self {
            hinge,
            distance,
            want_height,
            lateral,
            surface_yaw,
        }
    }
}

/// Which side of a door its hinge is on, as seen from the room.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HingeSide {
    Left,
    Right,
}

impl HingeSide {
    /// The door builders' knob side (+1: the knob near the door's right edge, in the target's
    /// local frame, whose x is the camera's right); the hinge is at the other edge.
    fn knob_side(self) -> f64 {
        match self {
            HingeSide::Left => 1.0,
            HingeSide::Right => -1.0,
        }
    }

    /// The sign that turns a stance's yaw (positive toward the hinge) into the generator's:
    /// the surface normal is the camera's backward heading turned by the yaw counter-clockwise
    /// seen from above, so a positive yaw puts the camera clockwise of the normal, on the
    /// target's left (-x) as the room sees it.
    fn toward_hinge(self) -> f64 {
        match self {
            HingeSide::Left => 1.0,
            HingeSide::Right => -1.0,
        }
    }
}

/// One draw of a start offset (see [`Draw`]).
fn draw(rng: &mut ChaCha8Rng, d: Draw) -> f64 {
    match d {
        Draw::Uniform(s) => uniform(rng, s),
        Draw::Shaped(shape) => {
            let magnitude = shape.abs_min.zip(shape.abs_max);
            let Some(sigma) = shape.sigma.filter(|s| *s > 0.0) else {
                // Uniform magnitude, random side.
                let (lo, hi) = magnitude.unwrap_or((0.0, 0.0));
                let m = uniform(rng, Span(lo, hi));
                return if rng.random_bool(0.5) { m } else { -m };
            };
            let gauss = |rng: &mut ChaCha8Rng| -> f64 {
                rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, rng)
            };
            match magnitude {
                Some((lo, hi)) => {
                    // Redrawn until the magnitude lands (the spec refuses ranges that rarely do).
                    for _ in 0..10_000 {
                        let x: f64 = sigma * gauss(rng);
                        if (lo..=hi).contains(&x.abs()) {
                            return x;
                        }
                    }
                    lo
                }
                None => {
                    let x: f64 = sigma * gauss(rng);
                    let x = match shape.clip {
                        Some(c) => x.clamp(-c, c),
                        None => x,
                    };
                    shape.mean.unwrap_or(0.0) + x
                }
            }
        }
    }
}

fn count(rng: &mut ChaCha8Rng, c: Count) -> u32 {
    rng.random_range(c.0..=c.1)
}

fn pick<T: Copy>(rng: &mut ChaCha8Rng, list: &[T]) -> T {
    list[rng.random_range(0..list.len())]
}

fn material_of(rng: &mut ChaCha8Rng, kind: MaterialKind) -> Material {
    let seed = rng.random::<u32>();
    match kind {
        MaterialKind::Wood => {
            let (base, accent) = pick(rng, &palette::WOOD);
            Material {
                kind,
                base,
                accent,
                frequency: rng.random_range(6.0..14.0),
                seed,
            }
        }
        MaterialKind::Paint => Material {
            kind,
            base: pick(rng, &palette::PAINT),
            accent: [0.0; 3],
            frequency: 300.0,
            seed,
        },
        MaterialKind::Metal => Material {
            kind,
            base: pick(rng, &palette::METAL),
            accent: [0.0; 3],
            frequency: 1.0,
            seed,
        },
        MaterialKind::Plastic => Material {
            kind,
            base: pick(rng, &palette::PLASTIC),
            accent: [0.0; 3],
            frequency: 1.0,
            seed,
        },
        MaterialKind::Gripper => Material {
            kind,
            base: [0.05, 0.05, 0.055],
            accent: [0.0; 3],
            frequency: 1.0,
            seed,
        },
    }
}

fn pick_material(rng: &mut ChaCha8Rng, kinds: &[MaterialKind]) -> Material {
    let kind = pick(rng, kinds);
    material_of(rng, kind)
}

/// What a family builder returns, in the local frame.
struct LocalTarget {
    point: Point3<f64>,
    region: TargetRegion,
    rule: SuccessRule,
    object: usize,
    description: String,
    articulation: LocalArticulation,
}

/// A knob at (x, y) on the surface z = 0: returns the front-face z, radius and protrusion.
#[allow(clippy::too_many_arguments)]
fn knob(
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
    shape: KnobShape,
    x: f64,
    y: f64,
    radius: f64,
    protrusion: f64,
    material: usize,
    role: Role,
) -> usize {
    let object = b.object("knob", role);
    match shape {
        KnobShape::Cylinder => {
            // A rose (base disc) and the knob body.
            b.cylinder(
                Point3::new(x, y, 0.002),
                Vector3::z(),
                radius * 1.15,
                0.004,
                Part {
                    material,
                    role,
                    object,
                },
            );
            b.cylinder(
                Point3::new(x, y, 0.5 * protrusion),
                Vector3::z(),
                radius,
                protrusion,
                Part {
                    material,
                    role,
                    object,
                },
            );
        }
        KnobShape::Mushroom => {
            b.cylinder(
                Point3::new(x, y, 0.5 * protrusion),
                Vector3::z(),
                radius * rng.random_range(0.35..0.5),
                protrusion,
                Part {
                    material,
                    role,
                    object,
                },
            );
            let center = Translation3::new(x, y, protrusion - radius);
            b.add(
                Shape::Sphere { radius },
                Isometry3::from_parts(center, UnitQuaternion::identity()),
                material,
                role,
                object,
            );
        }
        KnobShape::Square => {
            b.cuboid(
                [x - radius, y - radius, 0.0],
                [x + radius, y + radius, protrusion],
                material,
                role,
                object,
            );
        }
    }
    object
}

/// The knob's success rule: the fingertips must reach 3 mm past the widest part — the front
/// face of a cylinder or square knob, a mushroom cap's equator — or to 3 mm from the surface
/// where that comes first (a cap flush with the door leaves no room behind it).
fn knob_rule(shape: KnobShape, radius: f64, protrusion: f64) -> SuccessRule {
    let widest = match shape {
        KnobShape::Cylinder | KnobShape::Square => 0.0,
        KnobShape::Mushroom => radius.min(protrusion),
    };
    SuccessRule::Knob {
        radius,
        tips_behind_m: (widest + 0.003).min(protrusion - 0.003),
    }
}

/// The frame around a knob whose front face centre is at `front`.
fn knob_region(front: Point3<f64>, radius: f64, protrusion: f64) -> TargetRegion {
    TargetRegion {
        center: front,
        normal: Vector3::z(),
        u: Vector3::x(),
        v: Vector3::y(),
        half_u: radius,
        half_v: radius,
        round: true,
        // The grasp centre may sit anywhere from the door surface to 1.5 cm in front of the
        // knob face: closing there captures the knob between the fingertips.
        behind: protrusion + 0.005,
        front: 0.015,
    }
}

/// A door hinged at its far edge (`hinge_x`, on its back face): the target at x = 0 swings
/// out of the surface (+z) as it opens.
fn door_hinge(solids: std::ops::Range<usize>, hinge_x: f64, area: f64) -> LocalArticulation {
    let arm = Vector3::new(-hinge_x, 0.0, 0.0);
    LocalArticulation {
        kind: ArticulationKind::Door,
        solids,
        anchor: Point3::new(hinge_x, 0.0, -0.019),
        axis: arm.cross(&Vector3::z()).normalize(),
        limit: std::f64::consts::PI,
        size: area,
    }
}

/// The carcass behind a fronts area, from the floor (y = floor) up to `top`.
fn carcass(b: &mut Builder, x0: f64, x1: f64, floor: f64, top: f64, depth: f64, material: usize) {
    b.panel([x0, floor, -depth], [x1, top, -0.019], material);
    // Toe kick shadow line and a top slab (a countertop for low cabinets).
    b.panel(
        [x0 - 0.02, top, -depth - 0.02],
        [x1 + 0.02, top + 0.03, 0.02],
        material,
    );
}

fn room(b: &mut Builder, rng: &mut ChaCha8Rng, floor: f64, wall_z: f64) {
    let wall = material_of(rng, MaterialKind::Paint);
    let wall = b.material(wall);
    let floor_material = material_of(rng, MaterialKind::Wood);
    let floor_material = b.material(floor_material);
    b.panel(
        [-3.0, floor - 0.05, wall_z - 0.1],
        [3.0, floor + 2.6, wall_z],
        wall,
    );
    b.panel(
        [-3.0, floor - 0.05, wall_z - 0.1],
        [3.0, floor, 3.0],
        floor_material,
    );
}

fn knob_cabinet(
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    floor: f64,
    hinge: Option<HingeSide>,
) -> LocalTarget {
    let s = &spec.knob_cabinet;
    let front_kind = pick(rng, &s.front_materials);
    let front = material_of(rng, front_kind);
    let front = b.material(front);
    let knob_m = pick_material(rng, &s.knob_materials);
    let knob_m = b.material(knob_m);
    let shape = pick(rng, &s.knob_shapes);
    let radius = 0.5 * uniform(rng, s.knob_diameter_m);
    let protrusion = uniform(rng, s.knob_protrusion_m).max(radius * 0.8);
    let width = uniform(rng, s.door_width_m);
    let height = uniform(rng, s.door_height_m);
    let edge = uniform(rng, s.edge_offset_m);
    // Knob height on the door: near the top of low doors, near the bottom of high ones.
    let along = rng.random_range(0.12..0.88);
    let y0 = -along * height;
    let y1 = y0 + height;
    // Knob near the door's right (+1) or left (-1) edge; the neighbour door is on that side.
    // The draw is made either way, so that a start without hinged stances keeps its scenes.
    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let side = hinge.map_or(side, HingeSide::knob_side);
    let gap = 0.003;
    let door_near = side * edge;
    let door_far = door_near - side * width;
    let (dx0, dx1) = (door_near.min(door_far), door_near.max(door_far));
    let door = b.solids.len();
    b.panel([dx0, y0, -0.019], [dx1, y1, 0.0], front);
    let target = knob(
        b,
        rng,
        shape,
        0.0,
        0.0,
        radius,
        protrusion,
        knob_m,
        Role::Target,
    );
    let hinge = door_hinge(door..b.solids.len(), door_far, width * height);

    // The neighbour door with a mirrored knob, then more doors outward.
    let neighbour_near = door_near + side * gap;
    let neighbour_far = neighbour_near + side * width;
    let (nx0, nx1) = (
        neighbour_near.min(neighbour_far),
        neighbour_near.max(neighbour_far),
    );
    b.panel([nx0, y0, -0.019], [nx1, y1, 0.0], front);
    let mut x_min = dx0.min(nx0);
    let mut x_max = dx1.max(nx1);
    let distractors = count(rng, s.distractors);
    let mut placed = 0;
    if distractors > 0 {
        knob(
            b,
            rng,
            shape,
            2.0 * side * edge + side * gap,
            0.0,
            radius,
            protrusion,
            knob_m,
            Role::Distractor,
        );
        placed += 1;
    }
    // Further distractors on drawers above the doors.
    let drawer_h = 0.14;
    while placed < distractors {
        let k = placed - 1;
        let dy0 = y1 + gap + k as f64 * (drawer_h + gap);
        let x_center = if k % 2 == 0 {
            0.5 * (dx0 + dx1)
        } else {
            0.5 * (nx0 + nx1)
        };
        let (px0, px1) = if k % 2 == 0 { (dx0, dx1) } else { (nx0, nx1) };
        b.panel([px0, dy0, -0.019], [px1, dy0 + drawer_h, 0.0], front);
        knob(
            b,
            rng,
            shape,
            x_center,
            dy0 + 0.5 * drawer_h,
            radius,
            protrusion,
            knob_m,
            Role::Distractor,
        );
        placed += 1;
        x_min = x_min.min(px0);
        x_max = x_max.max(px1);
    }
    let top = y1 + gap + (distractors.saturating_sub(1) as f64) * (drawer_h + gap) + 0.01;
    let carcass_m = b.material(material_of(rng, front_kind));
    carcass(b, x_min - 0.02, x_max + 0.02, floor, top, 0.45, carcass_m);
    room(b, rng, floor, -0.5);
    LocalTarget {
        point: Point3::new(0.0, 0.0, protrusion),
        region: knob_region(Point3::new(0.0, 0.0, protrusion), radius, protrusion),
        rule: knob_rule(shape, radius, protrusion),
        object: target,
        description: format!(
            "{shape:?} knob {:.0} mm on a {front_kind:?} door",
            2000.0 * radius
        ),
        articulation: hinge,
    }
}

fn knob_drawer(b: &mut Builder, rng: &mut ChaCha8Rng, spec: &SceneSpec, floor: f64) -> LocalTarget {
    let s = &spec.knob_drawer;
    let front_kind = pick(rng, &s.front_materials);
    let front = b.material(material_of(rng, front_kind));
    let knob_m = b.material(pick_material(rng, &s.knob_materials));
    let shape = pick(rng, &s.knob_shapes);
    let radius = 0.5 * uniform(rng, s.knob_diameter_m);
    let protrusion = uniform(rng, s.knob_protrusion_m).max(radius * 0.8);
    let width = uniform(rng, s.drawer_width_m);
    let dh = uniform(rng, s.drawer_height_m);
    let gap = 0.003;
    let distractors = count(rng, s.distractors) as i32;
    // Wide drawers carry two knobs at quarter width; the target is one of them.
    let two_knobs = width > 0.6;
    let target_x_offset = if two_knobs {
        if rng.random_bool(0.5) {
            0.25 * width
        } else {
            -0.25 * width
        }
    } else {
        0.0
    };
    // Drawer rows: the target drawer is row 0; distractor drawers above and below.
    let below = rng
        .random_range(0..=distractors)
        .min(((-floor - 0.5 * dh - 0.1) / (dh + gap)).max(0.0) as i32);
    let above = distractors - below;
    let x0 = -target_x_offset - 0.5 * width;
    let x1 = -target_x_offset + 0.5 * width;
    let mut target = 0;
    let mut drawer = 0..0;
    for row in -below..=above {
        let yc = row as f64 * (dh + gap);
        let first = b.solids.len();
        b.panel([x0, yc - 0.5 * dh, -0.019], [x1, yc + 0.5 * dh, 0.0], front);
        let centers: Vec<f64> = if two_knobs {
            vec![
                -target_x_offset - 0.25 * width,
                -target_x_offset + 0.25 * width,
            ]
        } else {
            vec![0.0]
        };
        for xc in centers {
            let is_target = row == 0 && xc.abs() < 1e-9;
            let role = if is_target {
                Role::Target
            } else {
                Role::Distractor
            };
            let id = knob(b, rng, shape, xc, yc, radius, protrusion, knob_m, role);
            if is_target {
                target = id;
            }
        }
        if row == 0 {
            drawer = first..b.solids.len();
        }
    }
    let top = (above as f64 + 0.5) * (dh + gap);
    let carcass_m = b.material(material_of(rng, front_kind));
    carcass(b, x0 - 0.02, x1 + 0.02, floor, top, 0.45, carcass_m);
    room(b, rng, floor, -0.5);
    LocalTarget {
        point: Point3::new(0.0, 0.0, protrusion),
        region: knob_region(Point3::new(0.0, 0.0, protrusion), radius, protrusion),
        rule: knob_rule(shape, radius, protrusion),
        object: target,
        description: format!(
            "{shape:?} knob {:.0} mm on a {front_kind:?} drawer",
            2000.0 * radius
        ),
        // The drawer's front and its knobs slide out of the carcass (0.45 m deep).
        articulation: LocalArticulation {
            kind: ArticulationKind::Drawer,
            solids: drawer,
            anchor: Point3::origin(),
            axis: Vector3::z(),
            limit: 0.40,
            size: 0.0,
        },
    }
}

/// A handle centred at (x, 0) on the surface; returns its object id.
#[allow(clippy::too_many_arguments)]
fn handle(
    b: &mut Builder,
    style: HandleStyle,
    x: f64,
    y: f64,
    axis: Vector3<f64>,
    length: f64,
    radius: f64,
    standoff: f64,
    material: usize,
    role: Role,
) -> usize {
    let object = b.object("handle", role);
    let post_offset = 0.5 * length - radius * 1.5;
    let c = Point3::new(x, y, standoff);
    match style {
        HandleStyle::Bar => {
            // Bar with overhanging ends on two round posts.
            b.cylinder(
                c,
                axis,
                radius,
                length,
                Part {
                    material,
                    role,
                    object,
                },
            );
            for s in [-1.0, 1.0] {
                let post = Point3::new(x, y, 0.0)
                    + axis * (s * post_offset * 0.8)
                    + Vector3::z() * (0.5 * standoff);
                b.cylinder(
                    post,
                    Vector3::z(),
                    radius * 0.8,
                    standoff,
                    Part {
                        material,
                        role,
                        object,
                    },
                );
            }
        }
        HandleStyle::Loop => {
            // A flat rectangular loop: a grip and two square legs.
            let across = Vector3::z().cross(&axis);
            let half = axis * (0.5 * length) + across * radius + Vector3::z() * radius;
            let lo = c - half;
            let hi = c + half;
            b.cuboid(
                [lo.x, lo.y, lo.z],
                [hi.x, hi.y, hi.z],
                material,
                role,
                object,
            );
            for s in [-1.0, 1.0] {
                let leg = Point3::new(x, y, 0.0) + axis * (s * (0.5 * length - radius));
                let half = axis * radius + across * radius;
                let lo = leg - half;
                let hi = leg + half + Vector3::z() * standoff;
                b.cuboid(
                    [lo.x, lo.y, lo.z],
                    [hi.x, hi.y, hi.z],
                    material,
                    role,
                    object,
                );
            }
        }
    }
    object
}

fn handle_cabinet(
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    floor: f64,
    hinge: Option<HingeSide>,
) -> LocalTarget {
    let s = &spec.handle_cabinet;
    let front_kind = pick(rng, &s.front_materials);
    let front = b.material(material_of(rng, front_kind));
    let handle_m = b.material(pick_material(rng, &s.handle_materials));
    let style = pick(rng, &s.handle_styles);
    let orientation = pick(rng, &s.orientations);
    let length = uniform(rng, s.handle_length_m);
    let radius = uniform(rng, s.bar_radius_m);
    let standoff = uniform(rng, s.standoff_m);
    let width = uniform(rng, s.door_width_m).max(length + 0.1);
    let height = uniform(rng, s.door_height_m).max(length + 0.1);
    let edge = uniform(rng, s.edge_offset_m);
    let axis = match orientation {
        Orientation::Vertical => Vector3::y(),
        Orientation::Horizontal => Vector3::x(),
    };
    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let side = hinge.map_or(side, HingeSide::knob_side);
    // A horizontal handle sits clear of the edge by half its length.
    let edge = match orientation {
        Orientation::Vertical => edge,
        Orientation::Horizontal => edge + 0.5 * length,
    };
    let along = rng.random_range(0.2..0.8);
    let y0 = -along * height;
    let y1 = y0 + height;
    let gap = 0.003;
    let door_near = side * edge;
    let door_far = door_near - side * width;
    let (dx0, dx1) = (door_near.min(door_far), door_near.max(door_far));
    let door = b.solids.len();
    b.panel([dx0, y0, -0.019], [dx1, y1, 0.0], front);
    let target = handle(
        b,
        style,
        0.0,
        0.0,
        axis,
        length,
        radius,
        standoff,
        handle_m,
        Role::Target,
    );
    let hinge = door_hinge(door..b.solids.len(), door_far, width * height);
    let mut x_min = dx0;
    let mut x_max = dx1;
    let distractors = count(rng, s.distractors);
    for k in 0..distractors {
        // Neighbour doors, alternating sides, each with a mirrored handle.
        let dir = if k % 2 == 0 { side } else { -side };
        let near = if dir == side {
            door_near + dir * gap
        } else {
            door_far + dir * gap
        };
        let far = near + dir * width;
        let (px0, px1) = (near.min(far), near.max(far));
        if k >= 2 {
            break;
        }
        b.panel([px0, y0, -0.019], [px1, y1, 0.0], front);
        let hx = if dir == side {
            2.0 * side * edge + side * gap
        } else {
            door_far + dir * (gap + edge)
        };
        handle(
            b,
            style,
            hx,
            0.0,
            axis,
            length,
            radius,
            standoff,
            handle_m,
            Role::Distractor,
        );
        x_min = x_min.min(px0);
        x_max = x_max.max(px1);
    }
    let carcass_m = b.material(material_of(rng, front_kind));
    carcass(
        b,
        x_min - 0.02,
        x_max + 0.02,
        floor,
        y1 + 0.01,
        0.45,
        carcass_m,
    );
    room(b, rng, floor, -0.5);
    let grip_front = standoff + radius;
    let u = axis;
    let v = Vector3::z().cross(&u);
    LocalTarget {
        point: Point3::new(0.0, 0.0, standoff),
        region: TargetRegion {
            center: Point3::new(0.0, 0.0, standoff),
            normal: Vector3::z(),
            u,
            v,
            // The grasp centre must lie on the grip (not past the posts) and within a finger
            // width across it.
            half_u: 0.5 * length - radius,
            half_v: (radius + 0.008).max(0.012),
            round: false,
            behind: standoff,
            front: grip_front - standoff + 0.015,
        },
        // The bar between the fingertips anywhere the open SG3 sweeps, the tips past its back.
        rule: SuccessRule::Handle { bar_radius: radius },
        object: target,
        description: format!("{style:?} handle {:.0} mm {orientation:?}", 1000.0 * length),
        articulation: hinge,
    }
}

fn light_button(
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    floor: f64,
) -> LocalTarget {
    let s = &spec.light_button;
    let wall = b.material(pick_material(rng, &s.wall_materials));
    let plate_kind = pick(rng, &s.plate_materials);
    let plate_m = b.material(material_of(rng, plate_kind));
    let button_m = b.material(material_of(rng, MaterialKind::Plastic));
    let plate = uniform(rng, s.plate_size_m);
    let shape = pick(rng, &s.button_shapes);
    let n = count(rng, s.buttons) as usize;
    let diameter = uniform(rng, s.button_diameter_m).min(0.8 * plate / n as f64);
    let protrusion = uniform(rng, s.button_protrusion_m);
    let target_index = rng.random_range(0..n);
    let pitch = plate / n as f64;
    let plate_t = 0.008;
    // Plate centred so that the target button sits at x = 0.
    let plate_x0 = -(target_index as f64 + 0.5) * pitch;
    b.panel([-3.0, floor - 0.05, -0.1], [3.0, floor + 2.6, 0.0], wall);
    let plate_obj = b.object("plate", Role::Static);
    b.cuboid(
        [plate_x0, -0.5 * plate, 0.0],
        [plate_x0 + plate, 0.5 * plate, plate_t],
        plate_m,
        Role::Static,
        plate_obj,
    );
    let mut target = 0;
    let mut button = 0..0;
    let r = 0.5 * diameter;
    for i in 0..n {
        let x = plate_x0 + (i as f64 + 0.5) * pitch;
        let role = if i == target_index {
            Role::Target
        } else {
            Role::Distractor
        };
        let id = b.object("button", role);
        let first = b.solids.len();
        match shape {
            ButtonShape::Round => b.cylinder(
                Point3::new(x, 0.0, plate_t + 0.5 * protrusion),
                Vector3::z(),
                r,
                protrusion,
                Part {
                    material: button_m,
                    role,
                    object: id,
                },
            ),
            ButtonShape::Square => b.cuboid(
                [x - r, -r, plate_t],
                [x + r, r, plate_t + protrusion],
                button_m,
                role,
                id,
            ),
        }
        if i == target_index {
            target = id;
            button = first..b.solids.len();
        }
    }
    let floor_m = b.material(material_of(rng, MaterialKind::Wood));
    b.panel([-3.0, floor - 0.05, -0.1], [3.0, floor, 3.0], floor_m);
    let face = Point3::new(0.0, 0.0, plate_t + protrusion);
    LocalTarget {
        point: face,
        region: TargetRegion {
            center: face,
            normal: Vector3::z(),
            u: Vector3::x(),
            v: Vector3::y(),
            // Success: the push contact within 0.75 of the button's radius (half its side for
            // a square one) from its centre.
            half_u: 0.75 * r,
            half_v: 0.75 * r,
            round: shape == ButtonShape::Round,
            behind: 0.01,
            front: 0.01,
        },
        rule: SuccessRule::Push,
        object: target,
        description: format!(
            "{shape:?} button {:.0} mm, {n} on a {plate_kind:?} plate",
            1000.0 * diameter
        ),
        // Pressed into the plate, at most down to it.
        articulation: LocalArticulation {
            kind: ArticulationKind::Button,
            solids: button,
            anchor: Point3::origin(),
            axis: -Vector3::z(),
            limit: protrusion,
            size: protrusion,
        },
    }
}

/// How far inside a spine's edges a push must land (m).
pub const BOOK_EDGE_MARGIN_M: f64 = 0.003;

fn book_push(b: &mut Builder, rng: &mut ChaCha8Rng, spec: &SceneSpec, floor: f64) -> LocalTarget {
    let s = &spec.book_push;
    let shelf_kind = pick(rng, &s.shelf_materials);
    let shelf = b.material(material_of(rng, shelf_kind));
    let depth_max = s.book_depth_m.1 + 0.02;
    let protrusion = uniform(rng, s.protrusion_m);
    // Books stand on a board; the target book's spine centre is at the local origin.
    let target_h = uniform(rng, s.book_height_m);
    let board_y = -0.5 * target_h;
    let mut books: Vec<(f64, f64, f64, bool)> = Vec::new(); // width, height, depth, target
    let left = count(rng, s.books_each_side);
    let right = count(rng, s.books_each_side);
    for _ in 0..left {
        books.push((
            uniform(rng, s.book_width_m),
            uniform(rng, s.book_height_m),
            uniform(rng, s.book_depth_m),
            false,
        ));
    }
    let target_w = uniform(rng, s.book_width_m).max(0.02);
    let target_d = uniform(rng, s.book_depth_m);
    books.push((target_w, target_h, target_d, true));
    for _ in 0..right {
        books.push((
            uniform(rng, s.book_width_m),
            uniform(rng, s.book_height_m),
            uniform(rng, s.book_depth_m),
            false,
        ));
    }
    let left_width: f64 = books[..left as usize].iter().map(|b| b.0 + 0.001).sum();
    let mut x = -left_width - 0.5 * target_w;
    let mut target = 0;
    let (mut book, mut book_back, mut book_volume) = (0..0, 0.0, 0.0);
    let mut tallest: f64 = 0.0;
    for &(w, h, d, is_target) in &books {
        let color = pick(rng, &palette::BOOK);
        let m = b.material(Material {
            kind: MaterialKind::Paint,
            base: color,
            accent: [0.0; 3],
            frequency: 120.0,
            seed: rng.random(),
        });
        let role = if is_target {
            Role::Target
        } else {
            Role::Static
        };
        let id = b.object("book", role);
        if is_target {
            book = b.solids.len()..b.solids.len() + 1;
            book_back = protrusion - d;
            book_volume = w * h * d;
        }
        // Books are pushed back to the shelf's back panel, except the target.
        let front = if is_target {
            protrusion
        } else {
            rng.random_range(-0.01..0.0)
        };
        b.cuboid(
            [x, board_y, front - d],
            [x + w, board_y + h, front],
            m,
            role,
            id,
        );
        if is_target {
            target = id;
        }
        tallest = tallest.max(h);
        x += w + 0.001;
    }
    let x0 = -left_width - 0.5 * target_w - 0.02;
    let x1 = x + 0.02;
    let board_t = 0.02;
    let gap_above = rng.random_range(0.03..0.10);
    let top_y = board_y + tallest + gap_above;
    let back_z = -depth_max - 0.01;
    // Board under the books, board above, back panel, side panels, down to the floor.
    b.panel([x0, board_y - board_t, back_z], [x1, board_y, 0.01], shelf);
    b.panel([x0, top_y, back_z], [x1, top_y + board_t, 0.01], shelf);
    b.panel([x0, floor, back_z - 0.01], [x1, top_y + 0.3, back_z], shelf);
    b.panel([x0 - 0.02, floor, back_z], [x0, top_y + 0.3, 0.01], shelf);
    b.panel([x1, floor, back_z], [x1 + 0.02, top_y + 0.3, 0.01], shelf);
    b.panel(
        [x0, board_y - board_t - 0.3, back_z],
        [x1, board_y - board_t - 0.28, 0.01],
        shelf,
    );
    room(b, rng, floor, back_z - 0.05);
    let spine = Point3::new(0.0, 0.0, protrusion);
    LocalTarget {
        point: spine,
        region: TargetRegion {
            center: spine,
            normal: Vector3::z(),
            u: Vector3::y(),
            v: Vector3::x(),
            // Success: on the target spine, at least 3 mm inside its edges.
            half_u: 0.5 * target_h - BOOK_EDGE_MARGIN_M,
            half_v: 0.5 * target_w - BOOK_EDGE_MARGIN_M,
            round: false,
            behind: 0.01,
            front: 0.01,
        },
        rule: SuccessRule::Push,
        object: target,
        description: format!(
            "book {:.0} mm wide, {:.0} mm out of the shelf",
            1000.0 * target_w,
            1000.0 * protrusion
        ),
        // Pushed into the shelf until it is flush with its row (the shelf behind is as deep
        // as the deepest book: a real row rests against its back, which stops the book there),
        // or sooner where its back meets the back panel.
        articulation: LocalArticulation {
            kind: ArticulationKind::Book,
            solids: book,
            anchor: Point3::origin(),
            axis: -Vector3::z(),
            limit: protrusion.min(book_back - back_z),
            size: book_volume,
        },
    }
}

fn toggle_switch(
    b: &mut Builder,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    floor: f64,
) -> LocalTarget {
    let s = &spec.toggle_switch;
    let wall = b.material(pick_material(rng, &s.wall_materials));
    let plate_m = b.material(pick_material(rng, &s.plate_materials));
    let paddle_m = b.material(material_of(rng, MaterialKind::Plastic));
    let gangs = count(rng, s.gangs) as usize;
    let plate_w = uniform(rng, s.plate_width_m);
    let plate_h = uniform(rng, s.plate_height_m);
    let paddle_w = uniform(rng, s.paddle_width_m);
    let paddle_h = uniform(rng, s.paddle_height_m);
    let tilt = uniform(rng, s.paddle_tilt_deg).to_radians();
    let plate_t = 0.006;
    let paddle_t = 0.008;
    let target_gang = rng.random_range(0..gangs);
    // Target paddle half centre at the local origin: compute the paddle centre offset first.
    let top_out = rng.random_bool(0.5);
    let sign = if top_out { 1.0 } else { -1.0 };
    // Paddle frame: rotated about x so that the half to push comes out of the wall (or, with
    // `pushed_half_out = false`, the earlier scenes' mirrored paddle).
    let turn = if s.pushed_half_out { sign } else { -sign };
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), turn * tilt);
    let paddle_center_z = plate_t + 0.5 * paddle_t + 0.25 * paddle_h * tilt.sin();
    let half_center_local = Vector3::new(0.0, sign * 0.25 * paddle_h, 0.5 * paddle_t);
    let half_center = rotation * half_center_local + Vector3::new(0.0, 0.0, paddle_center_z);
    // Shift everything so that the target half's face centre lands at x = 0, y = 0.
    let dy = -half_center.y;
    let pitch_x = plate_w;
    let gang_x0 = -(target_gang as f64) * pitch_x;
    b.panel([-3.0, floor - 0.05, -0.1], [3.0, floor + 2.6, 0.0], wall);
    let plate_obj = b.object("plate", Role::Static);
    b.cuboid(
        [gang_x0 - 0.5 * plate_w, dy - 0.5 * plate_h, 0.0],
        [
            gang_x0 + (gangs as f64 - 0.5) * plate_w,
            dy + 0.5 * plate_h,
            plate_t,
        ],
        plate_m,
        Role::Static,
        plate_obj,
    );
    let mut target = 0;
    let (mut paddle, mut pivot) = (0..0, Point3::origin());
    for g in 0..gangs {
        let role = if g == target_gang {
            Role::Target
        } else {
            Role::Distractor
        };
        let id = b.object("switch", role);
        let x = gang_x0 + g as f64 * pitch_x;
        if g == target_gang {
            paddle = b.solids.len()..b.solids.len() + 1;
            pivot = Point3::new(x, dy, paddle_center_z);
        }
        // Distractor paddles take a random state too.
        let rot = if g == target_gang {
            rotation
        } else {
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let side = if s.pushed_half_out { side } else { -side };
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), side * tilt)
        };
        b.add(
            Shape::Box {
                half: [0.5 * paddle_w, 0.5 * paddle_h, 0.5 * paddle_t],
            },
            Isometry3::from_parts(Translation3::new(x, dy, paddle_center_z), rot),
            paddle_m,
            role,
            id,
        );
        if g == target_gang {
            target = id;
        }
    }
    let floor_m = b.material(material_of(rng, MaterialKind::Wood));
    b.panel([-3.0, floor - 0.05, -0.1], [3.0, floor, 3.0], floor_m);
    let normal = rotation * Vector3::z();
    let v = rotation * Vector3::y();
    let face = Point3::new(0.0, 0.0, half_center.z);
    LocalTarget {
        point: face,
        // Success: on the half to push, at least a quarter of that half away from the pivot:
        // from h/8 to h/2 along the paddle, i.e. centred h/16 beyond the half's centre.
        region: TargetRegion {
            center: face + v * (sign * paddle_h / 16.0),
            normal,
            u: Vector3::x(),
            v,
            half_u: 0.5 * paddle_w,
            half_v: 3.0 / 16.0 * paddle_h,
            round: false,
            behind: 0.01,
            front: 0.01,
        },
        rule: SuccessRule::Push,
        object: target,
        description: format!(
            "rocker {:.0}x{:.0} mm, push the {} half, {gangs} gang(s)",
            1000.0 * paddle_w,
            1000.0 * paddle_h,
            if top_out { "upper" } else { "lower" }
        ),
        // The pushed half goes in: a turn about x through the pivot, from this tilt to the
        // mirrored one.
        articulation: LocalArticulation {
            kind: ArticulationKind::Rocker,
            solids: paddle,
            anchor: pivot,
            axis: -turn * Vector3::x(),
            limit: 2.0 * tilt,
            size: 0.5 * paddle_h,
        },
    }
}

impl Scene {
    /// Generates the scene of `family` for `seed`: same inputs, same scene.
    ///
    /// A semantic goal names a label, and the paper's localizer takes the detection nearest
    /// the image centre; a navigation step to "the knob" leaves the robot facing that knob
    /// more than any other. So a draw whose start shows another object of the target's label
    /// nearer the image centre is redrawn (a semantic task with two equally valid answers is
    /// not a task); draws that pass are the first attempt's, unchanged.
    pub fn generate(
        spec: &SceneSpec,
        family: TaskFamily,
        seed: u64,
        kinematics: &StretchKinematics,
    ) -> Result<Scene, GenerateSceneError> {
        let mut attempt = 0;
        loop {
            let scene = Self::generate_attempt(spec, family, seed, attempt, kinematics)?;
            if !family.semantic()
                || attempt >= 31
                || scene.target_is_nearest_of_its_label(spec, kinematics)
            {
                return Ok(scene);
            }
            attempt += 1;
        }
    }

    /// Whether, in the start view (nominal camera), no other object of the target's label
    /// projects nearer the image centre than the target.
    pub fn target_is_nearest_of_its_label(
        &self,
        spec: &SceneSpec,
        kinematics: &StretchKinematics,
    ) -> bool {
        let camera_from_odom = kinematics
            .odom_from_link(&self.start, kinematics.links.camera)
            .inverse();
        self.label_margin_px(&camera_from_odom, &crate::render::camera_of(&spec.camera))
            .is_none_or(|margin| margin >= 0.0)
    }

    /// How much nearer the image centre the target projects than the nearest other object
    /// of its label (px; each object at the mean of its solids), seen from `camera_from_odom`:
    /// negative when the paper's nearest-to-centre rule picks that neighbour. `None` without
    /// such a neighbour. [`Scene::generate`] checks it in the nominal start view; the
    /// evaluator reports it in the true one, where the camera's and the joints' errors can
    /// turn a near tie around.
    pub fn label_margin_px(
        &self,
        camera_from_odom: &Isometry3<f64>,
        camera: &Pinhole,
    ) -> Option<f64> {
        let off_centre = |object: usize| {
            let (sum, n) = self
                .solids
                .iter()
                .filter(|s| s.object == object)
                .fold((Vector3::zeros(), 0.0), |(sum, n), s| {
                    (sum + s.odom_from_solid.translation.vector, n + 1.0)
                });
            if n == 0.0 {
                return f64::INFINITY;
            }
            camera
                .project(&(camera_from_odom * Point3::from(sum / n)))
                .map_or(f64::INFINITY, |[u, v]| (u - camera.cx).hypot(v - camera.cy))
        };
        let label = self
            .objects
            .iter()
            .find(|o| o.id == self.target.object)
            .map(|o| o.label)?;
        let target = off_centre(self.target.object);
        let nearest_other = self
            .objects
            .iter()
            .filter(|o| o.id != self.target.object && o.label == label)
            .map(|o| off_centre(o.id))
            .reduce(f64::min)?;
        // Both off the image (infinite): no neighbour is nearer.
        Some(if nearest_other == target {
            0.0
        } else {
            nearest_other - target
        })
    }

    fn generate_attempt(
        spec: &SceneSpec,
        family: TaskFamily,
        seed: u64,
        attempt: u64,
        kinematics: &StretchKinematics,
    ) -> Result<Scene, GenerateSceneError> {
        // Distinct streams per family so that seed N of two families are unrelated.
        let stream = u64::from(family.code());
        let mut rng = ChaCha8Rng::seed_from_u64(
            seed ^ (stream.wrapping_mul(0x9e37_79b9_7f4a_7c15))
                ^ attempt.wrapping_mul(0xd1b5_4a32_d192_ed03),
        );

        let (distance_span, height_span, pitch_span, start_draws) = family_start(spec, family);
        let StartView {
            hinge,
            distance,
            want_height,
            lateral,
            surface_yaw,
        } = StartView::draw(
            &mut rng,
            start_draws,
            StartSpans {
                distance: distance_span,
                height: height_span,
            },
            seed ^ attempt.wrapping_mul(0x9e37_79b9),
        );
        let arm = uniform(&mut rng, start_draws.arm_m.unwrap_or(spec.start.arm_m));
        let pitch = uniform(&mut rng, pitch_span);
        let gripper = match family.interaction() {
            Interaction::Grasp => rng.random_range(0.35..0.5),
            // Push tasks use the closed fingertips as the push tool.
            Interaction::Push => svm_kinematics::stretch::GRIPPER_CLOSED,
        };

        // Start pose: solve the lift so that the point `distance` ahead of the camera is at the
        // wanted height; clamp into the lift range and accept the height that results.
        let mut start = StretchJoints {
            lift: 0.0,
            arm,
            wrist_pitch: pitch,
            gripper,
            ..StretchJoints::default()
        };
        let target_at = |joints: &StretchJoints| {
            let cam = kinematics.odom_from_link(joints, kinematics.links.camera);
            cam * Point3::new(lateral[0], lateral[1], distance)
        };
        let limits = kinematics.limits();
        // A start the arm can reach from: the extension still needed to bring the tool to the
        // target (along the arm, base −y) must fit under the arm's limit, with 5 cm to spare.
        let grasp = kinematics.odom_from_link(&start, kinematics.links.grasp_center);
        let tool = match family.interaction() {
            Interaction::Grasp => grasp * Point3::origin(),
            Interaction::Push => grasp * Point3::new(crate::world::PUSH_TOOL_REACH_M, 0.0, 0.0),
        };
        let still_needed = (target_at(&start) - tool).dot(&-Vector3::y());
        start.arm = start
            .arm
            .min(limits.arm.max - 0.05 - still_needed)
            .max(limits.arm.min);
        let at_zero = target_at(&start);
        let lift = want_height - at_zero.z;
        if !(lift >= limits.lift.min + 0.02 && lift <= limits.lift.max - 0.02) {
            let clamped = lift.clamp(limits.lift.min + 0.02, limits.lift.max - 0.02);
            if (clamped - lift).abs() > 0.25 {
                return Err(GenerateSceneError::Unreachable {
                    family,
                    seed,
                    distance_m: distance,
                    height_m: want_height,
                });
            }
        }
        start.lift = lift.clamp(limits.lift.min + 0.02, limits.lift.max - 0.02);
        let target_world = target_at(&start);
        let camera = kinematics.odom_from_link(&start, kinematics.links.camera);
        let view = camera.rotation * Vector3::z();
        let horizontal = Vector3::new(view.x, view.y, 0.0).normalize();
        let normal = Rotation3::from_axis_angle(&Vector3::z_axis(), surface_yaw) * -horizontal;
        let up = Vector3::z();
        let x_axis = up.cross(&normal);
        let odom_rotation =
            UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x_axis, up, normal]));

        let floor = -target_world.z;
        let mut builder = Builder::new();
        let local = match family {
            TaskFamily::KnobCabinet => knob_cabinet(&mut builder, &mut rng, spec, floor, hinge),
            TaskFamily::KnobDrawer => knob_drawer(&mut builder, &mut rng, spec, floor),
            TaskFamily::HandleCabinet => handle_cabinet(&mut builder, &mut rng, spec, floor, hinge),
            TaskFamily::LightButton => light_button(&mut builder, &mut rng, spec, floor),
            TaskFamily::BookPush => book_push(&mut builder, &mut rng, spec, floor),
            TaskFamily::ToggleSwitch => toggle_switch(&mut builder, &mut rng, spec, floor),
        };
        let odom_from_local = Isometry3::from_parts(
            Translation3::from(target_world.coords - odom_rotation * local.point.coords),
            odom_rotation,
        );
        for solid in &mut builder.solids {
            solid.odom_from_solid = odom_from_local * solid.odom_from_solid;
        }
        let r = &local.region;
        let region = TargetRegion {
            center: odom_from_local * r.center,
            normal: odom_from_local * r.normal,
            u: odom_from_local * r.u,
            v: odom_from_local * r.v,
            ..*r
        };

        let elevation = uniform(&mut rng, spec.lighting.elevation_deg).to_radians();
        let azimuth = uniform(&mut rng, spec.lighting.azimuth_deg).to_radians();
        let light_local = Vector3::new(
            azimuth.sin() * elevation.cos(),
            elevation.sin(),
            azimuth.cos() * elevation.cos(),
        );
        let light = Light {
            direction: odom_rotation * light_local,
            intensity: uniform(&mut rng, spec.lighting.intensity),
            ambient: uniform(&mut rng, spec.lighting.ambient),
        };

        let (articulation, grip) =
            local
                .articulation
                .draw(&spec.mujoco, &odom_from_local, seed, family);
        Ok(Scene {
            family,
            seed,
            id: format!("{family}/{seed}"),
            solids: builder.solids,
            materials: builder.materials,
            light,
            target: TargetTruth {
                point: odom_from_local * local.point,
                normal: region.normal,
                tolerance_m: region.half_u.min(region.half_v),
                interaction: family.interaction(),
                region,
                rule: local.rule,
                object: local.object,
                description: local.description,
            },
            start,
            objects: builder.objects,
            articulation,
            grip,
        })
    }
}

/// Gravity (m/s²), for friction forces from masses.
const GRAVITY: f64 = 9.81;
/// A push-button's and a rocker paddle's own mass (kg): a few grams of plastic.
const SWITCH_PART_MASS_KG: f64 = 0.005;

impl LocalArticulation {
    /// The articulation in odom with this episode's physics, drawn from `[mujoco]` on a
    /// stream of its own, so the Rust world's scenes stay as they were.
    fn draw(
        self,
        m: &MujocoSpec,
        odom_from_local: &Isometry3<f64>,
        seed: u64,
        family: TaskFamily,
    ) -> (Articulation, GripPhysics) {
        let mut rng = ChaCha8Rng::seed_from_u64(
            seed ^ 0x6d75_6a6f_636f_0001 ^ u64::from(family.code()).wrapping_mul(0x9e37_79b9),
        );
        let mut articulation = Articulation {
            kind: self.kind,
            joint: JointKind::Slide,
            solids: self.solids.clone().collect(),
            anchor: odom_from_local * self.anchor,
            axis: odom_from_local * self.axis,
            range: [0.0, self.limit],
            success_at: 0.0,
            mass_kg: SWITCH_PART_MASS_KG,
            friction: 0.0,
            spring_stiffness: 0.0,
            spring_preload: 0.0,
            detent_torque_nm: 0.0,
            estimated_anchor: Point3::origin(),
            estimated_axis: Vector3::zeros(),
        };
        let a = &mut articulation;
        match self.kind {
            ArticulationKind::Door => {
                a.joint = JointKind::Hinge;
                a.range = [0.0, m.door_open_limit_deg.to_radians().min(self.limit)];
                a.success_at = m.door_open_deg.to_radians();
                a.mass_kg = uniform(&mut rng, m.door_areal_mass_kg_m2) * self.size;
                a.friction = uniform(&mut rng, m.hinge_friction_nm);
            }
            ArticulationKind::Drawer => {
                a.success_at = m.drawer_open_m;
                a.mass_kg = uniform(&mut rng, m.drawer_mass_kg);
                a.friction = uniform(&mut rng, m.slide_friction) * a.mass_kg * GRAVITY;
            }
            ArticulationKind::Button => {
                let travel = uniform(&mut rng, m.button_travel_m).min(self.limit);
                let force = uniform(&mut rng, m.button_force_n);
                a.range = [0.0, travel];
                a.success_at = m.button_switch_fraction * travel;
                // Half the operating force at rest (the preload), all of it at the bottom.
                a.spring_preload = 0.5 * force;
                a.spring_stiffness = 0.5 * force / travel.max(1e-4);
            }
            ArticulationKind::Rocker => {
                a.joint = JointKind::Hinge;
                a.success_at = 0.5 * self.limit;
                a.detent_torque_nm = uniform(&mut rng, m.rocker_force_n) * self.size;
            }
            ArticulationKind::Book => {
                a.success_at = m.book_push_in_m.min(self.limit);
                a.mass_kg = uniform(&mut rng, m.book_density_kg_m3) * self.size;
                a.friction = uniform(&mut rng, m.book_friction) * a.mass_kg * GRAVITY;
            }
        }
        let grip = GripPhysics {
            finger_friction: uniform(&mut rng, m.finger_friction),
            grip_force_n: uniform(&mut rng, m.grip_force_n),
        };
        let (anchor, axis) = self.estimate(m, &mut rng);
        articulation.estimated_anchor = odom_from_local * anchor;
        articulation.estimated_axis = odom_from_local * axis;
        (articulation, grip)
    }

    /// A head-camera estimate of the anchor and axis (local frame): the axis tilted about
    /// the two directions across it, the anchor moved in the surface's plane across the axis
    /// and out of the surface.
    fn estimate(&self, m: &MujocoSpec, rng: &mut ChaCha8Rng) -> (Point3<f64>, Vector3<f64>) {
        let mut gauss = |sigma: f64| -> f64 {
            if sigma > 0.0 {
                sigma * rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, rng)
            } else {
                0.0
            }
        };
        let axis = self.axis;
        let across = if axis.z.abs() > 0.9 {
            Vector3::x()
        } else {
            axis.cross(&Vector3::z()).normalize()
        };
        let other = axis.cross(&across);
        let tilt = m.opening_axis_error_deg.to_radians();
        let rotation = UnitQuaternion::from_scaled_axis(across * gauss(tilt) + other * gauss(tilt));
        let shift =
            across * gauss(m.opening_hinge_error_m) + Vector3::z() * gauss(m.opening_hinge_error_m);
        (self.anchor + shift, rotation * axis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(center: Point3<f64>, half_u: f64, half_v: f64, round: bool) -> TargetRegion {
        TargetRegion {
            center,
            normal: Vector3::z(),
            u: Vector3::x(),
            v: Vector3::y(),
            half_u,
            half_v,
            round,
            behind: 0.01,
            front: 0.01,
        }
    }

    fn truth(region: TargetRegion, rule: SuccessRule, interaction: Interaction) -> TargetTruth {
        TargetTruth {
            point: region.center,
            normal: region.normal,
            tolerance_m: region.half_u.min(region.half_v),
            interaction,
            region,
            rule,
            object: 7,
            description: String::new(),
        }
    }

    const EPS: f64 = 0.0005;

    fn pushed(t: &TargetTruth, p: Point3<f64>) -> bool {
        t.judge_push(&p, 7, Role::Target).success
    }

    #[test]
    fn light_button_rule_is_three_quarters_of_its_radius() {
        let r = 0.01;
        let t = truth(
            frame(Point3::origin(), 0.75 * r, 0.75 * r, true),
            SuccessRule::Push,
            Interaction::Push,
        );
        let diagonal = Vector3::new(1.0, 1.0, 0.0).normalize();
        assert!(pushed(&t, Point3::from(diagonal * (0.75 * r - EPS))));
        assert!(!pushed(&t, Point3::from(diagonal * (0.75 * r + EPS))));
        // On the button but on another object id (a neighbour button): not the target.
        assert!(!t.judge_push(&Point3::origin(), 8, Role::Distractor).success);
    }

    #[test]
    fn toggle_rule_is_the_outer_three_quarters_of_the_half() {
        // A paddle 60 mm tall, upper half to push: its face centre (the target point) at
        // h/4 above the pivot; the rule spans h/8 .. h/2 above the pivot.
        let h = 0.06;
        let pivot = Point3::new(0.0, -0.25 * h, 0.0);
        let face = Point3::origin();
        let v = Vector3::y();
        let region = TargetRegion {
            center: face + v * (h / 16.0),
            half_v: 3.0 / 16.0 * h,
            ..frame(face, 0.015, 0.0, false)
        };
        let t = truth(region, SuccessRule::Push, Interaction::Push);
        let at = |from_pivot: f64| pivot + v * from_pivot;
        assert!(pushed(&t, at(h / 8.0 + EPS)));
        assert!(!pushed(&t, at(h / 8.0 - EPS)), "too near the pivot");
        assert!(pushed(&t, at(h / 2.0 - EPS)));
        assert!(!pushed(&t, at(h / 2.0 + EPS)), "off the paddle");
        assert!(!pushed(&t, at(-h / 4.0)), "the other half");
    }

    #[test]
    fn book_rule_keeps_three_millimetres_inside_the_spine() {
        let (w, h) = (0.03, 0.2);
        let t = truth(
            TargetRegion {
                u: Vector3::y(),
                v: Vector3::x(),
                ..frame(
                    Point3::origin(),
                    0.5 * h - BOOK_EDGE_MARGIN_M,
                    0.5 * w - BOOK_EDGE_MARGIN_M,
                    false,
                )
            },
            SuccessRule::Push,
            Interaction::Push,
        );
        let edge = 0.5 * w;
        assert!(pushed(&t, Point3::new(edge - 0.003 - EPS, 0.0, 0.0)));
        assert!(!pushed(&t, Point3::new(edge - 0.003 + EPS, 0.0, 0.0)));
        assert!(!pushed(&t, Point3::new(0.0, 0.5 * h - 0.003 + EPS, 0.0)));
        assert!(pushed(&t, Point3::new(0.0, 0.5 * h - 0.003 - EPS, 0.0)));
    }

    /// A grasp pose with the fingers closing along x, pointing into the surface (−z), the
    /// tips `reach` past the centre, the centre at `center`.
    fn grasp(center: Point3<f64>) -> GraspPose {
        GraspPose {
            center,
            closing: Vector3::x(),
            pointing: -Vector3::z(),
            tip_reach_m: 0.02,
        }
    }

    #[test]
    fn knob_rule_is_tighter_across_the_fingers_and_wants_the_tips_behind() {
        let (r, protrusion) = (0.015, 0.03);
        let rule = knob_rule(KnobShape::Cylinder, r, protrusion);
        let SuccessRule::Knob { tips_behind_m, .. } = rule else {
            panic!("{rule:?}")
        };
        assert_eq!(tips_behind_m, 0.003, "3 mm past a cylinder's face");
        let t = truth(
            frame(Point3::origin(), r, r, true),
            rule,
            Interaction::Grasp,
        );
        // Tips 3 mm + EPS behind the face: the centre 20 mm − 3 mm in front of it.
        let depth = 0.02 - tips_behind_m - EPS;
        let ok = |x: f64, y: f64, z: f64| t.judge_grasp(&grasp(Point3::new(x, y, z))).success;
        assert!(ok(0.0, 0.0, depth));
        assert!(
            !ok(0.0, 0.0, depth + 2.0 * EPS),
            "tips in front of the widest part"
        );
        assert!(ok(0.0, 0.6 * r - EPS, depth), "across the fingers: 0.6 r");
        assert!(!ok(0.0, 0.6 * r + EPS, depth));
        assert!(ok(r - EPS, 0.0, depth), "along the fingers: r");
        assert!(!ok(r + EPS, 0.0, depth));
        // A mushroom knob: the tips must pass the cap's equator, r behind its face.
        let rule = knob_rule(KnobShape::Mushroom, 0.01, 0.03);
        let SuccessRule::Knob { tips_behind_m, .. } = rule else {
            panic!("{rule:?}")
        };
        assert!((tips_behind_m - 0.013).abs() < 1e-12, "{tips_behind_m}");
        // A cap flush with the door: the tips must get to 3 mm from the surface.
        let rule = knob_rule(KnobShape::Mushroom, 0.02, 0.02);
        let SuccessRule::Knob { tips_behind_m, .. } = rule else {
            panic!("{rule:?}")
        };
        assert!((tips_behind_m - 0.017).abs() < 1e-12);
    }

    #[test]
    fn handle_rule_takes_the_bar_anywhere_in_the_fingers_sweep() {
        // A vertical bar (u = y) of radius 8 mm, 10 cm of grip; fingers closing along x.
        let bar = 0.008;
        let t = truth(
            TargetRegion {
                u: Vector3::y(),
                v: Vector3::x(),
                ..frame(Point3::origin(), 0.05, 0.01, false)
            },
            SuccessRule::Handle { bar_radius: bar },
            Interaction::Grasp,
        );
        let depth = 0.02 - bar - EPS;
        let ok = |g: GraspPose| t.judge_grasp(&g).success;
        assert!(ok(grasp(Point3::new(0.0, 0.0, depth))));
        assert!(ok(grasp(Point3::new(SG3_SWEEP_HALF_M - EPS, 0.0, depth))));
        assert!(!ok(grasp(Point3::new(SG3_SWEEP_HALF_M + EPS, 0.0, depth))));
        assert!(ok(grasp(Point3::new(0.0, 0.05 - EPS, depth))));
        assert!(
            !ok(grasp(Point3::new(0.0, 0.05 + EPS, depth))),
            "past the grip"
        );
        assert!(
            !ok(grasp(Point3::new(0.0, 0.0, depth + 2.0 * EPS))),
            "tips in front of the bar's back"
        );
        let along_bar = GraspPose {
            closing: Vector3::y(),
            ..grasp(Point3::new(0.0, 0.0, depth))
        };
        assert!(!ok(along_bar), "fingers closing along the bar");
    }

    #[test]
    fn a_family_index_is_its_place_in_all() {
        for (i, family) in TaskFamily::ALL.iter().enumerate() {
            assert_eq!(family.code() as usize, i);
            assert_eq!(TaskFamily::try_from(family.code()).ok(), Some(*family));
        }
        assert_eq!(TaskFamily::try_from(6).ok(), None);
    }
}
