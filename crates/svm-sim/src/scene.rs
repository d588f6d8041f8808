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
use svm_kinematics::{StretchJoints, StretchKinematics};

use crate::geometry::{Role, Shape, Solid};
use crate::material::{palette, Material, MaterialKind};
use crate::spec::{ButtonShape, Count, HandleStyle, KnobShape, Orientation, SceneSpec, Span};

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
    /// Where a push contact (push tasks) or the grasp centre (grasp tasks) must end up.
    pub region: TargetRegion,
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
    object: usize,
    description: String,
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

/// Grasp region around a knob whose front face centre is at `front`.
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
    let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let gap = 0.003;
    let door_near = side * edge;
    let door_far = door_near - side * width;
    let (dx0, dx1) = (door_near.min(door_far), door_near.max(door_far));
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
        object: target,
        description: format!(
            "{shape:?} knob {:.0} mm on a {front_kind:?} door",
            2000.0 * radius
        ),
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
    for row in -below..=above {
        let yc = row as f64 * (dh + gap);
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
    }
    let top = (above as f64 + 0.5) * (dh + gap);
    let carcass_m = b.material(material_of(rng, front_kind));
    carcass(b, x0 - 0.02, x1 + 0.02, floor, top, 0.45, carcass_m);
    room(b, rng, floor, -0.5);
    LocalTarget {
        point: Point3::new(0.0, 0.0, protrusion),
        region: knob_region(Point3::new(0.0, 0.0, protrusion), radius, protrusion),
        object: target,
        description: format!(
            "{shape:?} knob {:.0} mm on a {front_kind:?} drawer",
            2000.0 * radius
        ),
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
        object: target,
        description: format!("{style:?} handle {:.0} mm {orientation:?}", 1000.0 * length),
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
    let r = 0.5 * diameter;
    for i in 0..n {
        let x = plate_x0 + (i as f64 + 0.5) * pitch;
        let role = if i == target_index {
            Role::Target
        } else {
            Role::Distractor
        };
        let id = b.object("button", role);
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
            half_u: r,
            half_v: r,
            round: shape == ButtonShape::Round,
            behind: 0.01,
            front: 0.01,
        },
        object: target,
        description: format!(
            "{shape:?} button {:.0} mm, {n} on a {plate_kind:?} plate",
            1000.0 * diameter
        ),
    }
}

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
            half_u: 0.5 * target_h,
            half_v: 0.5 * target_w,
            round: false,
            behind: 0.01,
            front: 0.01,
        },
        object: target,
        description: format!(
            "book {:.0} mm wide, {:.0} mm out of the shelf",
            1000.0 * target_w,
            1000.0 * protrusion
        ),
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
    // Paddle frame: rotated about x so that the protruding half comes out of the wall.
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -sign * tilt);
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
    for g in 0..gangs {
        let role = if g == target_gang {
            Role::Target
        } else {
            Role::Distractor
        };
        let id = b.object("switch", role);
        let x = gang_x0 + g as f64 * pitch_x;
        // Distractor paddles take a random state too.
        let rot = if g == target_gang {
            rotation
        } else {
            let s = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -s * tilt)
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
        region: TargetRegion {
            center: face,
            normal,
            u: Vector3::x(),
            v,
            half_u: 0.5 * paddle_w,
            half_v: 0.25 * paddle_h,
            round: false,
            behind: 0.01,
            front: 0.01,
        },
        object: target,
        description: format!(
            "rocker {:.0}x{:.0} mm, push the {} half, {gangs} gang(s)",
            1000.0 * paddle_w,
            1000.0 * paddle_h,
            if top_out { "upper" } else { "lower" }
        ),
    }
}

impl Scene {
    /// Generates the scene of `family` for `seed`: same inputs, same scene.
    pub fn generate(
        spec: &SceneSpec,
        family: TaskFamily,
        seed: u64,
        kinematics: &StretchKinematics,
    ) -> Result<Scene, GenerateSceneError> {
        // Distinct streams per family so that seed N of two families are unrelated.
        let stream = u64::from(family.code());
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (stream.wrapping_mul(0x9e37_79b9_7f4a_7c15)));

        let (distance_span, height_span, pitch_span) = match family {
            TaskFamily::KnobCabinet => (
                spec.knob_cabinet.distance_m,
                spec.knob_cabinet.target_height_m,
                spec.knob_cabinet.wrist_pitch_rad,
            ),
            TaskFamily::KnobDrawer => (
                spec.knob_drawer.distance_m,
                spec.knob_drawer.target_height_m,
                spec.knob_drawer.wrist_pitch_rad,
            ),
            TaskFamily::HandleCabinet => (
                spec.handle_cabinet.distance_m,
                spec.handle_cabinet.target_height_m,
                spec.handle_cabinet.wrist_pitch_rad,
            ),
            TaskFamily::LightButton => (
                spec.light_button.distance_m,
                spec.light_button.target_height_m,
                spec.light_button.wrist_pitch_rad,
            ),
            TaskFamily::BookPush => (
                spec.book_push.distance_m,
                spec.book_push.target_height_m,
                spec.book_push.wrist_pitch_rad,
            ),
            TaskFamily::ToggleSwitch => (
                spec.toggle_switch.distance_m,
                spec.toggle_switch.target_height_m,
                spec.toggle_switch.wrist_pitch_rad,
            ),
        };
        let distance = uniform(&mut rng, distance_span);
        let want_height = uniform(&mut rng, height_span);
        let lateral = [
            uniform(&mut rng, spec.start.lateral_m),
            uniform(&mut rng, spec.start.vertical_m),
        ];
        let surface_yaw = uniform(&mut rng, spec.start.surface_yaw_deg).to_radians();
        let arm = uniform(&mut rng, spec.start.arm_m);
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
        let at_zero = target_at(&start);
        let limits = kinematics.limits();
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
            TaskFamily::KnobCabinet => knob_cabinet(&mut builder, &mut rng, spec, floor),
            TaskFamily::KnobDrawer => knob_drawer(&mut builder, &mut rng, spec, floor),
            TaskFamily::HandleCabinet => handle_cabinet(&mut builder, &mut rng, spec, floor),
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
                object: local.object,
                description: local.description,
            },
            start,
            objects: builder.objects,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_family_index_is_its_place_in_all() {
        for (i, family) in TaskFamily::ALL.iter().enumerate() {
            assert_eq!(family.code() as usize, i);
            assert_eq!(TaskFamily::try_from(family.code()).ok(), Some(*family));
        }
        assert_eq!(TaskFamily::try_from(6).ok(), None);
    }
}
