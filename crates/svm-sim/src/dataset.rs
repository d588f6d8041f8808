//! Labelled detector training data (`svm sim dataset`): wrist-camera views of the six scene
//! families from varied viewpoints and distances, rendered **without the gripper** (a detector
//! trained on internet images never saw this gripper either), with one YOLO box per visible
//! labelled object.
//!
//! Layout (the Ultralytics one): `images/NNNNNN.png`, `labels/NNNNNN.txt` (`class cx cy w h`,
//! normalised to the image), `classes.txt` (one label per line, line number = class id) and
//! `index.json` (scene, seed and joints of every image).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use svm_kinematics::{StretchJoints, StretchKinematics};

use crate::export::{rgb_image, ExportError};
use crate::render::{Frame, NO_OWNER, ROBOT_OWNER_BASE};
use crate::scene::{Scene, TaskFamily};
use crate::spec::SceneSpec;
use crate::world::{GripperModel, World, WorldError};

/// What to render.
#[derive(Clone, Debug)]
pub struct DatasetOptions {
    /// Images to render (the families take turns).
    pub images: usize,
    /// Scene seeds are `seed, seed + 1, …`; keep them apart from evaluation seeds.
    pub seed: u64,
    /// Labels to box, in class-id order.
    pub classes: Vec<String>,
    /// Objects with fewer visible pixels get no box.
    pub min_pixels: usize,
}

impl Default for DatasetOptions {
    fn default() -> Self {
        Self {
            images: 2000,
            seed: 1_000_000,
            classes: vec!["knob".into(), "handle".into()],
            min_pixels: 30,
        }
    }
}

/// One box of a rendered image, in pixels.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LabelledBox {
    /// The class id (its index in the dataset's classes).
    pub class: usize,
    /// The class's label.
    pub label: String,
    /// `[x0, y0, x1, y1]`, pixel edges (x1, y1 exclusive).
    pub bbox: [u32; 4],
    /// Visible pixels of the object.
    pub pixels: usize,
}

/// One image of the dataset.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetImage {
    /// The image file, relative to the dataset folder.
    pub file: String,
    /// The scene's id (`family/seed`).
    pub scene: String,
    /// The joints it was rendered from.
    pub joints: StretchJoints,
    /// Every labelled object in view.
    pub boxes: Vec<LabelledBox>,
}

/// Why the dataset could not be written.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // the `#[error]` messages say what each variant means
pub enum DatasetError {
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Export(#[from] ExportError),
    #[error("cannot write {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The boxes of every labelled object in `classes` visible in `frame` (scene solids only: robot
/// pixels and empty pixels own nothing).
pub fn visible_boxes(
    scene: &Scene,
    frame: &Frame,
    classes: &[String],
    min_pixels: usize,
) -> Vec<LabelledBox> {
    // Per object: [x0, y0, x1, y1, pixels].
    let objects = scene.solids.iter().map(|s| s.object + 1).max().unwrap_or(0);
    let mut extents: Vec<Option<[u32; 5]>> = vec![None; objects];
    let w = frame.width as usize;
    for (i, &owner) in frame.owner.iter().enumerate() {
        if owner == NO_OWNER || owner >= ROBOT_OWNER_BASE {
            continue;
        }
        let Some(solid) = scene.solids.get(owner as usize) else {
            continue;
        };
        let object = solid.object;
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        let e = extents[object].get_or_insert([x, y, x + 1, y + 1, 0]);
        e[0] = e[0].min(x);
        e[1] = e[1].min(y);
        e[2] = e[2].max(x + 1);
        e[3] = e[3].max(y + 1);
        e[4] += 1;
    }
    let mut boxes = Vec::new();
    for object in &scene.objects {
        let Some(class) = classes.iter().position(|c| c == object.label) else {
            continue;
        };
        let Some(Some(e)) = extents.get(object.id) else {
            continue;
        };
        if (e[4] as usize) < min_pixels {
            continue;
        }
        boxes.push(LabelledBox {
            class,
            label: object.label.to_string(),
            bbox: [e[0], e[1], e[2], e[3]],
            pixels: e[4] as usize,
        });
    }
    boxes
}

/// A viewpoint around the scene's start pose: turned, raised, closer or farther, wrist tilted.
pub fn sample_view(
    start: &StretchJoints,
    kinematics: &StretchKinematics,
    rng: &mut ChaCha8Rng,
) -> StretchJoints {
    let limits = kinematics.limits();
    let mut j = *start;
    j.base_theta += rng.random_range(-0.18..0.18);
    j.base_x += rng.random_range(-0.04..0.04);
    j.lift = limits.lift.clamp(j.lift + rng.random_range(-0.07..0.07));
    j.arm = limits.arm.clamp(j.arm + rng.random_range(-0.06..0.24));
    j.wrist_yaw = limits
        .wrist_yaw
        .clamp(j.wrist_yaw + rng.random_range(-0.3..0.3));
    j.wrist_pitch = limits
        .wrist_pitch
        .clamp(j.wrist_pitch + rng.random_range(-0.25..0.25));
    j.wrist_roll = limits
        .wrist_roll
        .clamp(j.wrist_roll + rng.random_range(-0.15..0.15));
    j
}

/// Renders `opts.images` images into `out`, families in turn; returns the index.
pub fn write_dataset(
    spec: &SceneSpec,
    kinematics: Arc<StretchKinematics>,
    gripper: Arc<GripperModel>,
    opts: &DatasetOptions,
    out: &Path,
    mut progress: impl FnMut(usize),
) -> Result<Vec<DatasetImage>, DatasetError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| DatasetError::Io { path, source }
    };
    let images_dir = out.join("images");
    let labels_dir = out.join("labels");
    for dir in [&images_dir, &labels_dir] {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let classes_path = out.join("classes.txt");
    std::fs::write(&classes_path, opts.classes.join("\n") + "\n").map_err(io(&classes_path))?;

    let mut frame = Frame::new(
        spec.camera.width,
        spec.camera.height,
        spec.camera.depth_scale_m,
    );
    let mut index = Vec::with_capacity(opts.images);
    let (w, h) = (spec.camera.width as f64, spec.camera.height as f64);
    for i in 0..opts.images {
        let family = TaskFamily::ALL[i % TaskFamily::ALL.len()];
        let seed = opts.seed + i as u64;
        let mut world = World::new(spec, family, seed, kinematics.clone(), gripper.clone())?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_da7a);
        // Mostly views with the target in the image; a few anywhere (negatives, partial views).
        let mut joints = world.scene.start;
        for attempt in 0..6 {
            joints = sample_view(&world.scene.start, &kinematics, &mut rng);
            world.set_joints(joints)?;
            let in_view = world
                .target_pixel()
                .is_some_and(|uv| world.intrinsics.contains(uv));
            let ahead = (world.true_odom_from_camera().inverse() * world.scene.target.point).z;
            if (in_view && (0.09..0.75).contains(&ahead)) || attempt == 5 {
                break;
            }
        }
        world.render_without_robot(&mut frame);
        let boxes = visible_boxes(&world.scene, &frame, &opts.classes, opts.min_pixels);
        let name = format!("{i:06}");
        let image_path = images_dir.join(format!("{name}.png"));
        rgb_image(&frame)
            .save(&image_path)
            .map_err(|e| ExportError::Write {
                path: image_path.clone(),
                message: e.to_string(),
            })?;
        let mut text = String::new();
        for b in &boxes {
            let [x0, y0, x1, y1] = b.bbox.map(f64::from);
            text.push_str(&format!(
                "{} {:.6} {:.6} {:.6} {:.6}\n",
                b.class,
                (x0 + x1) / 2.0 / w,
                (y0 + y1) / 2.0 / h,
                (x1 - x0) / w,
                (y1 - y0) / h
            ));
        }
        let label_path = labels_dir.join(format!("{name}.txt"));
        std::fs::write(&label_path, text).map_err(io(&label_path))?;
        index.push(DatasetImage {
            file: format!("images/{name}.png"),
            scene: world.scene.id.clone(),
            joints,
            boxes,
        });
        progress(i + 1);
    }
    let index_path = out.join("index.json");
    let json = serde_json::to_string_pretty(&index).map_err(|e| DatasetError::Io {
        path: index_path.clone(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(&index_path, json).map_err(io(&index_path))?;
    Ok(index)
}

/// The joints that put the true grasp centre `standoff_m` in front of the target along its
/// normal: Newton steps on arm, lift and base forward (numeric Jacobian).
pub fn pregrasp(world: &World, start: &StretchJoints, standoff_m: f64) -> StretchJoints {
    let goal = world.scene.target.point + world.scene.target.normal * standoff_m;
    let mut j = *start;
    let apply = |j: &StretchJoints, d: [f64; 3]| {
        let mut k = *j;
        k.arm += d[0];
        k.lift += d[1];
        k.base_x += d[2] * j.base_theta.cos();
        k.base_y += d[2] * j.base_theta.sin();
        k
    };
    for _ in 0..8 {
        let p = world.grasp_center_for_true_joints(&j);
        let r = goal - p;
        if r.norm() < 1e-4 {
            break;
        }
        let mut jac = nalgebra::Matrix3::zeros();
        for c in 0..3 {
            let mut d = [0.0; 3];
            d[c] = 1e-4;
            let q = world.grasp_center_for_true_joints(&apply(&j, d));
            jac.set_column(c, &((q - p) / 1e-4));
        }
        let Some(step) = jac.pseudo_inverse(1e-9).ok().map(|inv| inv * r) else {
            break;
        };
        j = apply(&j, [step[0], step[1], step[2]]);
    }
    j
}

/// The joints a fraction `t` of the way from `a` to `b`.
pub fn lerp_joints(a: &StretchJoints, b: &StretchJoints, t: f64) -> StretchJoints {
    let l = |x: f64, y: f64| x + (y - x) * t;
    StretchJoints {
        base_x: l(a.base_x, b.base_x),
        base_y: l(a.base_y, b.base_y),
        base_theta: l(a.base_theta, b.base_theta),
        lift: l(a.lift, b.lift),
        arm: l(a.arm, b.arm),
        wrist_yaw: l(a.wrist_yaw, b.wrist_yaw),
        wrist_pitch: l(a.wrist_pitch, b.wrist_pitch),
        wrist_roll: l(a.wrist_roll, b.wrist_roll),
        gripper: l(a.gripper, b.gripper),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knob_scene_without_robot_has_a_knob_box_around_the_target_pixel() {
        let spec = SceneSpec::default_spec().expect("spec");
        let kinematics = Arc::new(StretchKinematics::load_default().expect("urdf"));
        let gripper = Arc::new(GripperModel::load(&kinematics).expect("meshes"));
        let mut world =
            World::new(&spec, TaskFamily::KnobCabinet, 5, kinematics, gripper).expect("world");
        let mut frame = Frame::new(
            spec.camera.width,
            spec.camera.height,
            spec.camera.depth_scale_m,
        );
        world.render_without_robot(&mut frame);
        assert!(
            frame.gripper_mask.iter().all(|&m| m == 0),
            "the robot must not be drawn"
        );
        let boxes = visible_boxes(&world.scene, &frame, &["knob".into(), "handle".into()], 30);
        let [u, v] = world.target_pixel().expect("target in view");
        let hit = boxes.iter().any(|b| {
            b.label == "knob"
                && (b.bbox[0] as f64) <= u
                && u <= b.bbox[2] as f64
                && (b.bbox[1] as f64) <= v
                && v <= b.bbox[3] as f64
        });
        assert!(
            hit,
            "no knob box contains the target pixel ({u:.0}, {v:.0}): {boxes:?}"
        );
        // With the robot drawn, the same view has gripper pixels.
        world.render(&mut frame);
        assert!(frame.gripper_mask.iter().any(|&m| m != 0));
    }
}
