//! `svm sim …`: the simulated world looked at directly — scenes rendered from any joint
//! state, detector training data, forward kinematics of any URDF link.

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

pub fn dataset(
    images: usize,
    seed: u64,
    classes: &str,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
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
    println!("{out}");
    Ok(())
}
