//! What lives in a prefix's domain: its nodes alive and dead, the set on
//! it (launcher and processes), and the files iceoryx2 keeps for it.

use super::*;

/// Removes the resources of dead nodes under `prefix` (iceoryx2's dead-node
/// cleanup). Returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = config_for(prefix)?;
    let mut cleaned = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(cleaned)
}

/// Number of nodes of the set that are alive under `prefix`.
pub fn alive_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = config_for(prefix)?;
    let mut n = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(_) = state {
            n += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(n)
}

/// The PIDs of the alive nodes of `prefix` named `name`.
pub fn alive_nodes_named(prefix: &str, name: &str) -> Result<Vec<u32>, IpcError> {
    let config = config_for(prefix)?;
    let mut pids = Vec::new();
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(d) = view.details()
            && d.name().as_str() == name
        {
            pids.push(u32::try_from(d.process_id().value()).unwrap_or(0));
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::refused("listing the nodes of", prefix))?;
    Ok(pids)
}

/// What lives on a prefix: the launcher holding its [`SetLock`] and the
/// iceoryx2 nodes alive in its domain (a set under systemd has no launcher).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveSet {
    /// The PID of the launcher holding the prefix, if one does.
    pub launcher: Option<u32>,
    /// Alive iceoryx2 nodes of the prefix (count).
    pub nodes: usize,
}

impl LiveSet {
    /// What lives on `prefix` now (reads only: takes no lock, opens no node).
    pub fn of(prefix: &str) -> Self {
        Self {
            launcher: SetLock::holder(&lock_dir(), prefix),
            nodes: alive_nodes(prefix).unwrap_or(0),
        }
    }

    /// Whether anything of a set runs there.
    pub fn is_live(&self) -> bool {
        self.launcher.is_some() || self.nodes > 0
    }

    /// For a read-only tool: an error saying the prefix has no live set.
    pub fn require(prefix: &str) -> Result<Self, IpcError> {
        let s = Self::of(prefix);
        if !s.is_live() {
            return Err(IpcError::NoSet {
                prefix: prefix.to_string(),
            });
        }
        Ok(s)
    }

    /// For a publishing tool: an error naming what runs on the prefix, so
    /// that it never joins a live set and feeds its processes.
    pub fn refuse(prefix: &str, what: &str) -> Result<(), IpcError> {
        let s = Self::of(prefix);
        match (s.launcher, s.nodes) {
            (Some(pid), _) => Err(IpcError::Held {
                what: what.to_string(),
                held: SetLockError::Held {
                    prefix: prefix.to_string(),
                    pid,
                },
            }),
            (None, nodes) if nodes > 0 => Err(IpcError::Unheld {
                what: what.to_string(),
                prefix: prefix.to_string(),
                nodes,
            }),
            _ => Ok(()),
        }
    }
}

/// iceoryx2 creates its node counter (`…node.…global_mgmt`, 16 bytes)
/// readable and writable by everyone, so that processes of different users
/// may share a domain; a set's domain is its own user's: every node of
/// rollo's ([`SetNode::new`]), a tool's too, makes it owner-only.
pub fn restrict_global_counter(prefix: &str) {
    use std::os::unix::fs::PermissionsExt;
    for f in leftover_files(prefix) {
        if f.to_string_lossy().ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Every file iceoryx2 left for `prefix` under /dev/shm and its root
/// directory (for the "nothing left behind" checks).
pub fn leftover_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let domain = format!("{}_", sanitize(prefix));
    let mut out = Vec::new();
    let config = Config::default();
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    for dir in [std::path::PathBuf::from("/dev/shm"), root] {
        walk(&dir, &domain, &mut out);
    }
    out
}

fn walk(dir: &std::path::Path, domain: &str, out: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if p.is_dir() {
            walk(&p, domain, out);
        } else if name.starts_with(domain) {
            out.push(p);
        }
    }
}
