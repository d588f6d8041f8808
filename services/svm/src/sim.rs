//! `svm sim …`: the simulated world looked at directly — scenes rendered from any joint
//! state, detector and inpainter training data, forward kinematics of any URDF link.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use shm_types::TaskFamily;
use svm_kinematics::StretchKinematics;
use svm_sim::export;
use svm_sim::{Frame, SceneSpec, World};

/// Parses `--joints`: inline JSON if it starts with `{`, else a JSON file.
fn parse_joints(arg: &str) -> Result<BTreeMap<String, f64>> {
    let text = if arg.trim_start().starts_with('{') {
        arg.to_string()
    } else {
        std::fs::read_to_string(arg).with_context(|| format!("cannot read joints file {arg}"))?
    };
    serde_json::from_str(&text).with_context(|| {
        format!("--joints must be a JSON object of joint names to numbers, got {text}")
    })
}

fn families(task: &str) -> Result<Vec<TaskFamily>> {
    if task == "all" {
        return Ok(TaskFamily::ALL.to_vec());
    }
    Ok(vec![task.parse::<TaskFamily>()?])
}

pub fn render(
    task: &str,
    seed: u64,
    joints: Option<&str>,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    let families = families(task)?;
    let spec = SceneSpec::load_or_default(scenes)?;
    let joint_values = joints.map(parse_joints).transpose()?;
    let (kinematics, gripper) = svm_sim::shipped_robot()?;
    let mut tiles = Vec::new();
    for family in &families {
        let mut world = World::new(&spec, *family, seed, kinematics.clone(), gripper.clone())?;
        if let Some(values) = &joint_values {
            let joints = kinematics.joints_from_names(values, world.scene.start)?;
            world.set_joints(joints)?;
        }
        let mut frame = Frame::new(
            spec.camera.width,
            spec.camera.height,
            spec.camera.depth_scale_m,
        );
        world.render(&mut frame);
        let dir = if families.len() == 1 {
            out.to_path_buf()
        } else {
            out.join(family.name())
        };
        let meta = export::write_render(&world, &frame, &dir)?;
        tiles.push(export::preview_tile(&frame, meta.target_pixel));
        let pixel = meta
            .target_pixel
            .map(|[u, v]| format!("({u:.1}, {v:.1})"))
            .unwrap_or_else(|| "off-image".into());
        println!(
            "{}: {} | target pixel {pixel} | gripper {:.1} % of the image | wrote {}",
            world.scene.id,
            meta.description,
            100.0 * meta.gripper_fraction,
            dir.display()
        );
    }
    if families.len() > 1 {
        let path = out.join("overview.png");
        export::save_rgb(&export::overview(&tiles), &path)?;
        println!("overview: {}", path.display());
    }
    Ok(())
}

/// `svm sim render --world mujoco`: the start view in MuJoCo, by the checkout's
/// `.venv/bin/svm-render-mujoco`, given this `svm` for the scene.
pub fn render_mujoco(
    task: &str,
    seed: u64,
    joints_given: bool,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    if joints_given {
        bail!("--joints: the MuJoCo world renders the start view only (drop --joints or --world)");
    }
    if task != "all" {
        task.parse::<TaskFamily>()?;
    }
    let args = [
        "--task".into(),
        task.into(),
        "--seed".into(),
        seed.to_string().into(),
    ];
    run_mujoco_tool("svm-render-mujoco", args, scenes, out)
}

/// What `svm sim dataset` renders, in either world.
pub struct DatasetRequest<'a> {
    pub images: usize,
    /// The first scene seed; `None` for the world's default.
    pub seed: Option<u64>,
    /// Labels to box, comma-separated, in class-id order.
    pub classes: &'a str,
    pub scenes: Option<&'a Path>,
    pub out: &'a Path,
}

/// `svm sim dataset`: the Rust world's renderer, or MuJoCo's by the checkout's
/// `.venv/bin/svm-dataset-mujoco` (the same layout), given this `svm` for the scenes.
pub fn dataset(world: svm_supervisor::World, request: &DatasetRequest<'_>) -> Result<()> {
    match world {
        svm_supervisor::World::Rust => dataset_rust(request),
        svm_supervisor::World::Mujoco => {
            let args = [
                "--n".into(),
                request.images.to_string().into(),
                "--seed".into(),
                request.seed.unwrap_or(4_000_000).to_string().into(),
                "--classes".into(),
                request.classes.into(),
            ];
            run_mujoco_tool("svm-dataset-mujoco", args, request.scenes, request.out)
        }
    }
}

/// Runs one of `.venv/bin`'s MuJoCo tools with `args`, the output folder, the scene file and
/// this `svm` (which describes the scenes).
fn run_mujoco_tool(
    tool: &str,
    args: impl IntoIterator<Item = std::ffi::OsString>,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    let mut args: Vec<std::ffi::OsString> = args.into_iter().collect();
    args.extend([
        "--out".into(),
        out.into(),
        "--svm".into(),
        std::env::current_exe()
            .context("the path of this svm")?
            .into(),
    ]);
    if let Some(scenes) = scenes {
        args.extend(["--scenes".into(), scenes.into()]);
    }
    Ok(svm_paths::run_venv_tool(tool, args)?)
}

fn dataset_rust(request: &DatasetRequest<'_>) -> Result<()> {
    let DatasetRequest {
        images,
        seed,
        classes,
        scenes,
        out,
    } = *request;
    let seed = seed.unwrap_or(1_000_000);
    let classes: Vec<String> = classes
        .split(',')
        .map(|c| c.trim().to_string())
        .filter(|c| !c.is_empty())
        .collect();
    if classes.is_empty() || images == 0 {
        bail!("--classes needs at least one label and --n at least one image");
    }
    let spec = SceneSpec::load_or_default(scenes)?;
    let (kinematics, gripper) = svm_sim::shipped_robot()?;
    let opts = svm_sim::dataset::DatasetOptions {
        images,
        seed,
        classes,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let index = svm_sim::dataset::write_dataset(&spec, kinematics, gripper, &opts, out, |done| {
        if done % 200 == 0 || done == images {
            eprintln!(
                "{done}/{images} images ({:.0} s)",
                started.elapsed().as_secs_f64()
            );
        }
    })?;
    let mut per_class = vec![0usize; opts.classes.len()];
    for b in index.iter().flat_map(|i| &i.boxes) {
        per_class[b.class] += 1;
    }
    let empty = index.iter().filter(|i| i.boxes.is_empty()).count();
    let counts: Vec<String> = opts
        .classes
        .iter()
        .zip(&per_class)
        .map(|(c, n)| format!("{c} {n}"))
        .collect();
    println!(
        "wrote {images} images to {} | boxes: {} | images without a box: {empty}",
        out.display(),
        counts.join(", ")
    );
    Ok(())
}

pub fn scene(task: &str, seed: u64, scenes: Option<&Path>) -> Result<()> {
    let family: TaskFamily = task.parse()?;
    let spec = SceneSpec::load_or_default(scenes)?;
    let (kinematics, gripper) = svm_sim::shipped_robot()?;
    let world = World::new(&spec, family, seed, kinematics, gripper)?;
    print_line(&serde_json::to_string(&export::describe(&world))?)
}

/// Prints one line of machine-read output; a reader that closed the pipe early (`| head`)
/// ends the command quietly instead of panicking in `println!`.
fn print_line(line: &str) -> Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.context("writing to standard output"),
    }
}

pub fn fk(joints: &str, frame: &str) -> Result<()> {
    let kinematics = StretchKinematics::load_default()?;
    let values = parse_joints(joints)?;
    let positions = kinematics.urdf_positions_from_names(&values)?;
    let model = kinematics.model();
    let Some(link) = model.link_id(frame) else {
        let mut names: Vec<&str> = model.links.iter().map(|l| l.name.as_str()).collect();
        names.sort_unstable();
        bail!(
            "unknown link `{frame}`; links of the URDF: {}",
            names.join(", ")
        );
    };
    let mut poses = Vec::new();
    model.forward_kinematics(&positions, &[], &mut poses);
    let out = serde_json::json!({
        "frame": frame,
        "base_from_frame": export::matrix_rows(&poses[link.0]),
    });
    print_line(&out.to_string())
}

/// What the dataset commands render with: the scene distribution, the shipped robot and the
/// stage's hand-drawn gripper masks for the camera's size.
struct Rendering {
    spec: SceneSpec,
    kinematics: std::sync::Arc<svm_kinematics::StretchKinematics>,
    gripper: std::sync::Arc<svm_sim::GripperModel>,
    masks: svm_inpainter::mask::GripperMask,
    w: usize,
    h: usize,
}

impl Rendering {
    fn load(scenes: Option<&Path>) -> Result<Self> {
        let spec = SceneSpec::load_or_default(scenes)?;
        let (kinematics, gripper) = svm_sim::shipped_robot()?;
        let (w, h) = (spec.camera.width as usize, spec.camera.height as usize);
        let masks = svm_inpainter::mask::GripperMask::new(
            &svm_inpainter::mask::MaskConfig::default(),
            w,
            h,
        );
        Ok(Self {
            spec,
            kinematics,
            gripper,
            masks,
            w,
            h,
        })
    }
}

/// `svm sim inpaint-dataset`: training crops for an inpainting model, exactly as
/// `inpainter:onnx` cuts them. Each view is rendered twice from the same true camera — with
/// the robot and without it — and the stage's hand-drawn gripper mask (for the reported
/// gripper opening) is cut into the stage's crops ([`svm_inpainter::learned::crop_boxes`],
/// [`svm_inpainter::learned::model_input`]), resized to `size`. Writes per crop
/// `NNNNNN_image.png` (the raw frame, holes black), `NNNNNN_mask.png` (255 = known, 0 = hole)
/// and `NNNNNN_target.png` (the gripper-free render), and `index.json`.
pub fn inpaint_dataset(
    views: usize,
    seed: u64,
    size: usize,
    margin: usize,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    use rand::{Rng, SeedableRng};
    use svm_inpainter::learned::{crop_boxes, model_input, CropBox};

    if views == 0 || !(32..=1024).contains(&size) {
        bail!("--n must be at least 1 and --size within [32, 1024]");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let Rendering {
        spec,
        kinematics,
        gripper,
        masks,
        w,
        h,
    } = Rendering::load(scenes)?;
    let mut raw = Frame::new(w as u32, h as u32, spec.camera.depth_scale_m);
    let mut clean = raw.clone();
    let save = |planar: &[f32], path: &Path| -> Result<()> {
        let plane = size * size;
        let img = image::RgbImage::from_fn(size as u32, size as u32, |x, y| {
            let o = y as usize * size + x as usize;
            image::Rgb([0, 1, 2].map(|c| planar[c * plane + o].round().clamp(0.0, 255.0) as u8))
        });
        img.save(path)
            .with_context(|| format!("cannot write {}", path.display()))
    };
    let no_hole = vec![0u8; w * h];
    let mut index = Vec::new();
    let started = std::time::Instant::now();
    for view in 0..views {
        let family = TaskFamily::ALL[view % TaskFamily::ALL.len()];
        let scene_seed = seed + view as u64;
        let mut world = World::new(
            &spec,
            family,
            scene_seed,
            kinematics.clone(),
            gripper.clone(),
        )?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene_seed ^ 0x1a9a_1d7e);
        let mut joints = svm_sim::dataset::sample_view(&world.scene.start, &kinematics, &mut rng);
        // Open, closed and in between: the mask has one shape for each side of its threshold.
        joints.gripper = rng.random_range(-0.01..0.5);
        world.set_joints(joints)?;
        world.render(&mut raw);
        world.render_without_robot(&mut clean);
        let mask = masks.for_gripper(joints.gripper);
        for (k, crop) in crop_boxes(mask, w, h, margin).into_iter().enumerate() {
            let CropBox { x0, y0, x1, y1 } = crop;
            let (image, holes) = model_input(&raw.rgb, mask, w, crop, size, size);
            let (target, _) = model_input(&clean.rgb, &no_hole, w, crop, size, size);
            let name = format!("{view:06}_{k}");
            save(&image, &out.join(format!("{name}_image.png")))?;
            save(&target, &out.join(format!("{name}_target.png")))?;
            let known = image::GrayImage::from_fn(size as u32, size as u32, |x, y| {
                image::Luma([if holes[y as usize * size + x as usize] {
                    0
                } else {
                    255
                }])
            });
            let mask_path = out.join(format!("{name}_mask.png"));
            known
                .save(&mask_path)
                .with_context(|| format!("cannot write {}", mask_path.display()))?;
            index.push(serde_json::json!({
                "name": name, "scene": world.scene.id, "family": family.to_string(),
                "crop": [x0, y0, x1, y1], "gripper": joints.gripper,
            }));
        }
        if (view + 1) % 200 == 0 || view + 1 == views {
            eprintln!(
                "{}/{views} views, {} crops ({:.0} s)",
                view + 1,
                index.len(),
                started.elapsed().as_secs_f64()
            );
        }
    }
    let index_path = out.join("index.json");
    std::fs::write(&index_path, serde_json::to_string_pretty(&index)?)
        .with_context(|| format!("cannot write {}", index_path.display()))?;
    println!(
        "wrote {} crops of {views} views to {}",
        index.len(),
        out.display()
    );
    Ok(())
}

/// What `svm sim track-dataset` writes.
pub struct TrackDatasetOptions<'a> {
    /// Sequences.
    pub sequences: usize,
    /// Views per sequence.
    pub views: usize,
    /// Points per sequence.
    pub points: usize,
    /// `HEIGHT,WIDTH` of the model input.
    pub size: &'a str,
    /// First scene seed.
    pub seed: u64,
    /// The scene distribution (`None`: the shipped one).
    pub scenes: Option<&'a Path>,
}

/// Writes point-tracking sequences to `out`: `frames.u8` `[S, T, 3, H, W]` (the `reproject`
/// inpainter's frames, resized by [`svm_onnx::resize_planar`] as the tracker stage resizes
/// them), `masks.u8` `[S, T, H, W]` (1 where the hand-drawn gripper mask covers any frame
/// pixel), `tracks.f32` `[S, K, T, 2]` ((x, y) input pixels, NaN behind the camera),
/// `visible.u8` `[S, K, T]` (in the image, not hidden by the scene, off the mask) and
/// `index.json`. Point 0 of each sequence is the target.
pub fn track_dataset(opts: &TrackDatasetOptions<'_>, out: &Path) -> Result<()> {
    use std::io::Write;

    use rand::{Rng, SeedableRng};
    use svm_inpainter::reproject::{FrameView, Reprojector};
    use svm_sim::dataset::{lerp_joints, pregrasp, sample_view};

    let parsed: Vec<usize> = opts
        .size
        .split(',')
        .map(|v| v.trim().parse())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--size {}: expected HEIGHT,WIDTH", opts.size))?;
    let [mh, mw] = parsed[..] else {
        bail!("--size {}: expected HEIGHT,WIDTH", opts.size)
    };
    if opts.sequences == 0
        || opts.views < 2
        || opts.points == 0
        || !(8..=1024).contains(&mh)
        || !(8..=1024).contains(&mw)
    {
        bail!("--n and --points must be positive, --views at least 2, --size within [8, 1024]");
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let Rendering {
        spec,
        kinematics,
        gripper,
        masks,
        w,
        h,
    } = Rendering::load(opts.scenes)?;
    let mut raw = Frame::new(w as u32, h as u32, spec.camera.depth_scale_m);
    let mut clean = raw.clone();
    let create = |name: &str| -> Result<std::io::BufWriter<std::fs::File>> {
        let path = out.join(name);
        Ok(std::io::BufWriter::new(
            std::fs::File::create(&path)
                .with_context(|| format!("cannot write {}", path.display()))?,
        ))
    };
    let (mut frames_out, mut masks_out) = (create("frames.u8")?, create("masks.u8")?);
    let (mut tracks_out, mut visible_out) = (create("tracks.f32")?, create("visible.u8")?);
    let (sx, sy) = (mw as f64 / w as f64, mh as f64 / h as f64);
    let mut index = Vec::new();
    let started = std::time::Instant::now();
    let mut scene_seed = opts.seed;
    while index.len() < opts.sequences {
        let family = TaskFamily::ALL[index.len() % TaskFamily::ALL.len()];
        scene_seed += 1;
        let mut world = World::new(
            &spec,
            family,
            scene_seed,
            kinematics.clone(),
            gripper.clone(),
        )?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(scene_seed ^ 0x7ac_4e55);
        let start = if rng.random_bool(0.5) {
            world.scene.start
        } else {
            sample_view(&world.scene.start, &kinematics, &mut rng)
        };
        let mut end = pregrasp(&world, &start, rng.random_range(0.02..0.12));
        end.gripper = if rng.random_bool(0.5) {
            start.gripper
        } else {
            rng.random_range(-0.01..0.5)
        };
        let t0 = rng.random_range(0.0..0.6);
        let dt = rng.random_range(0.006..0.045);
        let mut reprojector = Reprojector::new(10);
        let mut points = Vec::new();
        let mut frames = Vec::with_capacity(opts.views * 3 * mh * mw);
        let mut small_masks = Vec::with_capacity(opts.views * mh * mw);
        let mut tracks = vec![f32::NAN; opts.points * opts.views * 2];
        let mut visible = vec![0u8; opts.points * opts.views];
        let mut usable = true;
        for view in 0..opts.views {
            let t = (t0 + view as f64 * dt).min(0.97);
            let reported = lerp_joints(&start, &end, t);
            if world.set_joints(reported).is_err() {
                usable = false; // the approach leaves the joint limits: another scene
                break;
            }
            world.render(&mut raw);
            world.render_without_robot(&mut clean);
            let mask = masks.for_gripper(reported.gripper);
            let kept = FrameView {
                sequence: view as u64,
                rgb: &raw.rgb,
                depth: &raw.depth,
                mask,
                depth_scale_m: raw.depth_scale_m,
                camera: world.intrinsics,
                odom_from_camera: kinematics.odom_from_link(&reported, kinematics.links.camera),
            };
            let (mut rgb, mut depth) = (raw.rgb.clone(), raw.depth.clone());
            reprojector.inpaint(&kept, &mut rgb, &mut depth);
            let odom_from_camera = world.true_odom_from_camera();
            let depth_at = |f: &Frame, p: [f64; 2]| -> Option<f64> {
                let (x, y) = (p[0].round(), p[1].round());
                if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
                    return None;
                }
                let d = f.depth[y as usize * w + x as usize];
                (d > 0).then_some(d as f64 * f.depth_scale_m)
            };
            let masked = |p: [f64; 2]| mask[p[1].round() as usize * w + p[0].round() as usize] > 0;
            if view == 0 {
                let Some(target) = world
                    .target_pixel()
                    .filter(|uv| world.intrinsics.contains(*uv))
                else {
                    usable = false;
                    break;
                };
                let mut tries = 0;
                while points.len() < opts.points && tries < 50 * opts.points {
                    tries += 1;
                    let p = match points.len() {
                        0 => target,
                        k if k < opts.points / 2 => [
                            target[0] + rng.random_range(-40.0..40.0),
                            target[1] + rng.random_range(-40.0..40.0),
                        ],
                        _ => [
                            rng.random_range(0.0..w as f64),
                            rng.random_range(0.0..h as f64),
                        ],
                    };
                    if !world.intrinsics.contains(p) || masked(p) {
                        continue;
                    }
                    let (Some(z), Some(zr)) = (depth_at(&clean, p), depth_at(&raw, p)) else {
                        continue;
                    };
                    if (z - zr).abs() > 0.005 {
                        continue; // the robot is in front of it
                    }
                    points.push(odom_from_camera * world.intrinsics.backproject(p, z));
                }
                if points.len() < opts.points {
                    usable = false;
                    break;
                }
            }
            frames.extend(
                svm_onnx::resize_planar(&rgb, w, h, [mh, mw], [0.0, 255.0])
                    .iter()
                    .map(|v| v.round().clamp(0.0, 255.0) as u8),
            );
            for v in 0..mh {
                for u in 0..mw {
                    let (x0, y0) = ((u * w) / mw, (v * h) / mh);
                    let (x1, y1) = (
                        ((u + 1) * w).div_ceil(mw).min(w),
                        ((v + 1) * h).div_ceil(mh).min(h),
                    );
                    let covered = (y0..y1).any(|y| (x0..x1).any(|x| mask[y * w + x] > 0));
                    small_masks.push(u8::from(covered));
                }
            }
            let camera_from_odom = odom_from_camera.inverse();
            for (k, point) in points.iter().enumerate() {
                let in_camera = camera_from_odom * point;
                let Some(uv) = world.intrinsics.project(&in_camera) else {
                    continue;
                };
                let i = (k * opts.views + view) * 2;
                tracks[i] = (uv[0] * sx) as f32;
                tracks[i + 1] = (uv[1] * sy) as f32;
                let seen = world.intrinsics.contains(uv)
                    && !masked(uv)
                    && depth_at(&clean, uv)
                        .is_some_and(|z| (z - in_camera.z).abs() < 0.015 + 0.02 * in_camera.z);
                visible[k * opts.views + view] = u8::from(seen);
            }
        }
        if !usable {
            continue;
        }
        frames_out.write_all(&frames)?;
        masks_out.write_all(&small_masks)?;
        let bytes: Vec<u8> = tracks.iter().flat_map(|v| v.to_le_bytes()).collect();
        tracks_out.write_all(&bytes)?;
        visible_out.write_all(&visible)?;
        index.push(serde_json::json!({ "scene": world.scene.id, "family": family.to_string(), "seed": scene_seed }));
        if index.len() % 50 == 0 || index.len() == opts.sequences {
            eprintln!(
                "{}/{} sequences ({:.0} s)",
                index.len(),
                opts.sequences,
                started.elapsed().as_secs_f64()
            );
        }
    }
    for f in [
        &mut frames_out,
        &mut masks_out,
        &mut tracks_out,
        &mut visible_out,
    ] {
        f.flush()?;
    }
    let meta = serde_json::json!({
        "sequences": index.len(), "views": opts.views, "points": opts.points,
        "height": mh, "width": mw, "frame_width": w, "frame_height": h,
        "first_seed": opts.seed, "items": index,
    });
    let index_path = out.join("index.json");
    std::fs::write(&index_path, serde_json::to_string_pretty(&meta)?)
        .with_context(|| format!("cannot write {}", index_path.display()))?;
    println!(
        "wrote {} sequences of {} views to {}",
        index.len(),
        opts.views,
        out.display()
    );
    Ok(())
}
