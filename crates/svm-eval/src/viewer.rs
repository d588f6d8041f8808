//! The viewer stage (`svm-viewer`, a Python stage over `rerun-sdk`, `python/`) as one more
//! `[[stages]]` entry: `svm run --rerun FILE.rrd` records the episode, `svm up --rerun URL`
//! streams it to a running viewer.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use svm_supervisor::{PipelineConfig, StageSection};

/// The viewer's console script, installed by `scripts/setup-python.sh`.
pub const VIEWER_BINARY: &str = ".venv/bin/svm-viewer";

/// Where the viewer sends the episode.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ViewerSink {
    /// An `.rrd` file.
    File(PathBuf),
    /// A running viewer's gRPC URL (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
}

/// The `[[stages]]` entry of the viewer logging to `sink`.
pub fn viewer_stage(sink: &ViewerSink) -> Result<StageSection> {
    let binary = svm_paths::shipped(VIEWER_BINARY);
    if !binary.exists() {
        bail!(
            "the viewer stage {} is missing: run scripts/setup-python.sh",
            binary.display()
        );
    }
    let urdf = svm_kinematics::default_urdf_path();
    let mut args = match sink {
        ViewerSink::File(path) => {
            let path = absolute(path)?;
            vec!["--rrd".to_string(), path.to_string_lossy().into_owned()]
        }
        ViewerSink::Connect(url) => vec!["--connect".to_string(), url.clone()],
    };
    args.extend(["--urdf".to_string(), urdf.to_string_lossy().into_owned()]);
    Ok(StageSection {
        name: "viewer".into(),
        binary: binary.to_string_lossy().into_owned(),
        backend: "rerun".into(),
        args,
        files: Default::default(),
        supervision: Default::default(),
    })
}

/// Adds the viewer stage logging to `sink` to `config`, unless the config lists one already.
pub fn add_viewer(config: &mut PipelineConfig, sink: &ViewerSink) -> Result<()> {
    if !config.stages.iter().any(|s| s.name == "viewer") {
        config.stages.push(viewer_stage(sink)?);
    }
    Ok(())
}

fn absolute(path: &Path) -> Result<PathBuf> {
    Ok(if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()?.join(path)
    })
}
