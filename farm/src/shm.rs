//! The iceoryx2 files of farms: shared memory under `/dev/shm`, service and node records under
//! iceoryx2's root path. Every farm's files carry its run id in their prefix
//! (`shm_schema::file_prefix`), and run ids start with the supervisor's pid, so a farm removes
//! what it leaves itself when it ends, and at start what farms that were SIGKILLed left (their
//! pid no longer runs). iceoryx2's own dead-node cleanup would do part of this, but only for
//! nodes someone later opens, and never for the services of a farm that no one opens again.

use std::path::{Path, PathBuf};

use shm_schema::FILE_PREFIX;

/// The directories iceoryx2 writes to.
fn roots() -> Vec<PathBuf> {
    let config = iceoryx2::config::Config::global_config();
    vec![
        PathBuf::from("/dev/shm"),
        PathBuf::from(config.global.root_path().as_str()),
    ]
}

/// A new run id for the farm supervised by this process, unique on this machine:
/// `f<pid>n<nanoseconds>g<generation>` (the generation counts server restarts).
pub fn run_id(nanos: u32, generation: u32) -> String {
    format!("f{}n{nanos}g{generation}", std::process::id())
}

/// The supervisor's pid in a farm file's name, if it is one.
fn owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix(FILE_PREFIX)?.strip_prefix('f')?;
    rest[..rest.find('n')?].parse().ok()
}

/// Every farm file under the roots whose name satisfies `pick`.
fn files(pick: &dyn Fn(&str) -> bool) -> Vec<PathBuf> {
    fn walk(dir: &Path, pick: &dyn Fn(&str) -> bool, out: &mut Vec<PathBuf>, depth: usize) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if pick(&name) {
                out.push(path);
            } else if depth < 3
                && e.file_type().is_ok_and(|t| t.is_dir())
                && dir != Path::new("/dev/shm")
            {
                walk(&path, pick, out, depth + 1);
            }
        }
    }
    let mut out = vec![];
    for root in roots() {
        walk(&root, pick, &mut out, 0);
    }
    out
}

fn remove(paths: Vec<PathBuf>) -> usize {
    paths
        .into_iter()
        .filter(|p| {
            if p.is_dir() {
                std::fs::remove_dir_all(p).is_ok()
            } else {
                std::fs::remove_file(p).is_ok()
            }
        })
        .count()
}

/// The files of the farm `run_id`.
pub fn files_of(run_id: &str) -> Vec<PathBuf> {
    let prefix = shm_schema::file_prefix(run_id);
    files(&|name| name.starts_with(&prefix))
}

/// Removes the files of the farm `run_id` (its processes must have ended); how many.
pub fn remove_run(run_id: &str) -> usize {
    remove(files_of(run_id))
}

/// Removes the files of farms whose supervisor no longer runs; how many.
pub fn remove_stale() -> usize {
    remove(files(&|name| {
        owner(name).is_some_and(|pid| !procs::alive(pid))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owners_come_from_run_ids_and_other_files_have_none() {
        let id = run_id(42, 0);
        let name = format!("{}abc.service", shm_schema::file_prefix(&id));
        assert_eq!(owner(&name), Some(std::process::id()));
        assert_eq!(owner("iox2_1234.service"), None);
        assert_eq!(owner("wt_fxyzn1g0_a"), None);
    }

    #[test]
    fn stale_files_go_and_live_farms_stay() {
        // A pid that cannot exist (above the kernel's pid_max), and our own.
        let dead = "/dev/shm/wt_f99999999n1g0_test-stale";
        let live = format!(
            "/dev/shm/{}test-live",
            shm_schema::file_prefix(&run_id(7, 0))
        );
        std::fs::write(dead, b"x").unwrap();
        std::fs::write(&live, b"x").unwrap();
        remove_stale();
        assert!(!Path::new(dead).exists(), "a dead farm's file is removed");
        assert!(Path::new(&live).exists(), "a live farm's file stays");
        assert_eq!(remove_run(&run_id(7, 0)), 1);
        assert!(!Path::new(&live).exists());
    }
}
