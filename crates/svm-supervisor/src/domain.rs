//! Clean-up of iceoryx2 domains: a private domain (a test's, an episode runner's) is removed
//! with everything in it once its processes are gone; a shared one (`svm up`'s configured
//! domain, iceoryx2's default included) only once no node of it remains.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::Endpoint;

/// Removes a private iceoryx2 domain when dropped: its dead nodes' resources and its
/// management segment. Declare it before the processes and nodes of the domain, so that it
/// is dropped after them, on error paths too.
pub struct PrivateDomain(pub Endpoint);

impl Drop for PrivateDomain {
    fn drop(&mut self) {
        remove_private_domain(&self.0);
    }
}

/// Removes the dead nodes' resources and the management segment of a private iceoryx2
/// domain. Does nothing for the default domain (empty name), which is never private.
pub fn remove_private_domain(endpoint: &Endpoint) {
    if endpoint.domain.is_empty() {
        return;
    }
    if let Ok(config) =
        svm_stage::iceoryx_config(&endpoint.domain, endpoint.iceoryx2_config.as_deref())
    {
        remove_domain(&config);
        sweep_private_root(&config);
    }
}

/// Dead nodes' resources, then the management segment.
fn remove_domain(config: &iceoryx2::config::Config) {
    svm_stage::clean_dead_nodes(config);
    // SAFETY: no process uses the domain any more: callers pass a domain private to them
    // (named after their PID) after every process of it has exited, or one that
    // `remove_domain_if_unused` found without live nodes.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(config) };
}

/// The files a private domain's processes left under iceoryx2's root that no dead-node
/// cleanup reaches — a stage killed while it was still creating its node leaves a node
/// directory iceoryx2 cannot list as dead. Removed by their names' domain prefix, which is
/// safe only for a domain private to this process, after all of its processes have exited.
fn sweep_private_root(config: &iceoryx2::config::Config) {
    let prefix = config.global.prefix.to_string();
    if prefix.is_empty() {
        return;
    }
    let root = PathBuf::from(config.global.root_path().to_string());
    let ours = |p: &Path| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
    };
    for dir in [
        &config.global.node.directory,
        &config.global.service.directory,
    ] {
        let Ok(entries) = std::fs::read_dir(root.join(dir.to_string())) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                // A node's directory: its files carry the domain prefix; another domain's
                // directory keeps its own files and stays.
                let files: Vec<PathBuf> = std::fs::read_dir(&path)
                    .map(|d| d.flatten().map(|e| e.path()).collect())
                    .unwrap_or_default();
                if !files.is_empty() && files.iter().all(|f| ours(f)) {
                    for f in &files {
                        let _ = std::fs::remove_file(f);
                    }
                    let _ = std::fs::remove_dir(&path);
                }
            } else if ours(&path) {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
}

/// Live nodes of a domain, after removing the dead ones' resources.
fn live_nodes(config: &iceoryx2::config::Config) -> Option<usize> {
    svm_stage::clean_dead_nodes(config);
    let mut alive = 0;
    let listed = iceoryx2::node::Node::<ipc::Service>::list(config, |state| {
        if matches!(state, NodeState::Alive(_) | NodeState::Inaccessible(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    listed.ok().map(|()| alive)
}

/// `svm up`'s clean-up of its configured domain, iceoryx2's default one included: the
/// management segment is removed once no live node of the domain remains (another pipeline,
/// or any other iceoryx2 program, may share it and still run). A short-lived client of the
/// domain — the `svm down` that asked for the stop — gets `grace` to go away first.
pub fn remove_domain_if_unused(endpoint: &Endpoint, grace: Duration) {
    let Ok(config) =
        svm_stage::iceoryx_config(&endpoint.domain, endpoint.iceoryx2_config.as_deref())
    else {
        return;
    };
    let deadline = Instant::now() + grace;
    loop {
        match live_nodes(&config) {
            Some(0) => {
                remove_domain(&config);
                return;
            }
            Some(_) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(50));
            }
            _ => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_private_domain_takes_its_stray_node_files_and_leaves_other_domains_alone() {
        let tag = format!("svmsweep{}", std::process::id());
        let endpoint = Endpoint {
            prefix: tag.clone(),
            domain: format!("{tag}_"),
            iceoryx2_config: None,
            start: svm_stage::StartMode::Active,
        };
        let config = svm_stage::iceoryx_config(&endpoint.domain, None).expect("config");
        let nodes = PathBuf::from(config.global.root_path().to_string())
            .join(config.global.node.directory.to_string());
        // What a stage killed while creating its node leaves: a directory of its files, and
        // a monitor file beside it; and another domain's directory, which must stay.
        let stray = nodes.join(format!("{tag}0001"));
        let other = nodes.join(format!("{tag}0002"));
        std::fs::create_dir_all(&stray).expect("stray dir");
        std::fs::create_dir_all(&other).expect("other dir");
        std::fs::write(stray.join(format!("{tag}_node.details")), "x").expect("write");
        std::fs::write(nodes.join(format!("{tag}_0001.node_monitor")), "").expect("write");
        std::fs::write(other.join("otherdomain_node.details"), "x").expect("write");
        drop(PrivateDomain(endpoint));
        assert!(!stray.exists(), "the stray node directory is removed");
        assert!(!nodes.join(format!("{tag}_0001.node_monitor")).exists());
        assert!(
            other.join("otherdomain_node.details").exists(),
            "another domain's stays"
        );
        let _ = std::fs::remove_dir_all(&other);
    }
}
