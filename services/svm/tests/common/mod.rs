//! Helpers the multi-process tests share.

#![allow(dead_code)] // each test binary uses a part

use std::path::PathBuf;

/// The shipped pipeline config.
pub fn config_path() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/sim.toml"
    ))
}

/// Files in /dev/shm whose name starts with `prefix` (a test's private iceoryx2 domain).
pub fn shm_files(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Whether a process with this PID exists (a PID this test's pipeline started).
pub fn process_exists(pid: u64) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}
