//! What every `wt` process needs from the OS: the CPUs it may run on, pinning to a set of them,
//! its CPU time and peak memory, whether libtorch got mapped into it, how a child is tied to its
//! parent's life, and writing a file so that a kill never leaves half of it. Links neither
//! libtorch nor libpython, so the server, the actors, the farm and the sweep can all use it.
//!
//! - [`CpuSet`]: CPU lists as `taskset -c` writes them; pinning.
//! - [`own_usage`], [`libtorch_mapped`]: a process's own measurements.
//! - [`die_with_parent`], [`alive`]: supervision.
//! - [`write_atomic`]: a whole new file or the old one, never a mix.
//! - [`machine`]: the CPU model and the features that decide each precision's speed.
//! - [`signals`]: SIGINT and SIGTERM as a flag to poll.

#![warn(missing_docs)]

pub mod machine;
pub mod signals;

pub use machine::{CpuFeatures, Machine};

use std::fmt;
use std::str::FromStr;

/// A set of CPU numbers, written like `taskset -c`: `0`, `1-3`, `0,2-3`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuSet(Vec<usize>);

/// A CPU list that does not parse, or names no CPU.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("CPU list `{text}`: {reason} (expected numbers and ranges like `0`, `1-3`, `0,2-3`)")]
pub struct BadCpuList {
    /// The text given.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

impl CpuSet {
    /// The CPUs in increasing order, without repeats; empty sets are refused.
    pub fn new(mut cpus: Vec<usize>) -> Option<CpuSet> {
        cpus.sort_unstable();
        cpus.dedup();
        (!cpus.is_empty() && cpus.iter().all(|&c| c < libc::CPU_SETSIZE as usize))
            .then_some(CpuSet(cpus))
    }

    /// The CPUs this process may run on now (its affinity mask, so `taskset` and cgroup cpusets
    /// are respected); every online CPU if the mask cannot be read.
    pub fn allowed() -> CpuSet {
        // SAFETY: sched_getaffinity writes at most size_of::<cpu_set_t>() bytes into `set`.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let ok =
            unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
                == 0;
        let cpus: Vec<usize> = if ok {
            (0..libc::CPU_SETSIZE as usize)
                .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
                .collect()
        } else {
            (0..std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1))
                .collect()
        };
        CpuSet::new(cpus).unwrap_or(CpuSet(vec![0]))
    }

    /// The CPU numbers.
    pub fn cpus(&self) -> &[usize] {
        &self.0
    }

    /// How many CPUs.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Never true: a `CpuSet` holds at least one CPU.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The `i`-th of these CPUs alone, round robin: where the `i`-th of several pinned workers runs.
    pub fn nth(&self, i: usize) -> CpuSet {
        CpuSet(vec![self.0[i % self.0.len()]])
    }

    /// Binds the calling thread, and every thread it starts afterwards, to these CPUs. Called
    /// first thing in `main`, it binds the whole process (libtorch's pool included).
    pub fn pin_current_thread(&self) -> std::io::Result<()> {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays within it (checked in `new`).
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in &self.0 {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } == 0
        {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

impl FromStr for CpuSet {
    type Err = BadCpuList;

    fn from_str(text: &str) -> Result<CpuSet, BadCpuList> {
        let bad = |reason: String| BadCpuList {
            text: text.to_string(),
            reason,
        };
        let number = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad(format!("`{}` is not a CPU number", s.trim())))
        };
        let mut cpus = vec![];
        for part in text.split(',') {
            match part.split_once('-') {
                Some((lo, hi)) => {
                    let (lo, hi) = (number(lo)?, number(hi)?);
                    if lo > hi {
                        return Err(bad(format!("range `{}` runs backwards", part.trim())));
                    }
                    if hi >= libc::CPU_SETSIZE as usize {
                        return Err(bad(format!(
                            "CPU numbers must be below {}",
                            libc::CPU_SETSIZE
                        )));
                    }
                    cpus.extend(lo..=hi);
                }
                None => cpus.push(number(part)?),
            }
        }
        CpuSet::new(cpus)
            .ok_or_else(|| bad(format!("CPU numbers must be below {}", libc::CPU_SETSIZE)))
    }
}

impl fmt::Display for CpuSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        let mut i = 0;
        while i < self.0.len() {
            let mut j = i;
            while j + 1 < self.0.len() && self.0[j + 1] == self.0[j] + 1 {
                j += 1;
            }
            if !first {
                f.write_str(",")?;
            }
            first = false;
            if j > i {
                write!(f, "{}-{}", self.0[i], self.0[j])?;
            } else {
                write!(f, "{}", self.0[i])?;
            }
            i = j + 1;
        }
        Ok(())
    }
}

/// Whether libtorch is mapped into this process (an actor must never load it).
pub fn libtorch_mapped() -> bool {
    std::fs::read_to_string("/proc/self/maps")
        .map(|m| m.contains("libtorch"))
        .unwrap_or(false)
}

/// CPU time of the calling thread, nanoseconds (CLOCK_THREAD_CPUTIME_ID): what a call costs the
/// thread itself, without the time other processes held its core. A system call (the vDSO does
/// not serve thread clocks), about 0.3 us here.
pub fn thread_cpu_ns() -> u64 {
    // SAFETY: clock_gettime only writes the struct we hand it.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// This process's CPU seconds (user + system) and peak resident set in KiB.
///
/// The peak comes from `/proc/self/status` (VmHWM), not `getrusage`: Linux carries `ru_maxrss`
/// across `execve`, so a child of a large parent (the main job after training) would report the
/// parent's peak as its own.
pub fn own_usage() -> (f64, u64) {
    // SAFETY: getrusage only writes the struct we hand it.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let hwm_kb = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                l.strip_prefix("VmHWM:")
                    .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            })
        })
        .unwrap_or(0);
    (secs(u.ru_utime) + secs(u.ru_stime), hwm_kb)
}

/// Asks the kernel to SIGKILL this process when the thread that forked it exits, and exits at
/// once if that parent is already gone. Meant for `Command::pre_exec` in a supervisor: a
/// SIGKILLed supervisor must not leave its children running (they would hold shared memory and
/// run their episodes for nobody). `parent` is the supervisor's pid, read before the fork.
///
/// Only async-signal-safe calls, as `pre_exec` requires.
pub fn die_with_parent(parent: libc::pid_t) -> std::io::Result<()> {
    // SAFETY: prctl and getppid are async-signal-safe and touch no memory of ours.
    if unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        )
    } != 0
    {
        return Err(std::io::Error::last_os_error());
    }
    // The parent may have died between fork and prctl: then nobody would send the signal.
    if unsafe { libc::getppid() } != parent {
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(1) };
    }
    Ok(())
}

/// Writes `bytes` to a temporary file beside `path`, syncs it, then renames it over `path`:
/// readers (and a process killed at any moment) see the old file or the whole new one.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Whether a process with this pid exists (a zombie counts as existing until reaped).
pub fn alive(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_print_and_refuse_nonsense() {
        let s: CpuSet = "3, 0-1,1".parse().unwrap();
        assert_eq!(s.cpus(), &[0, 1, 3]);
        assert_eq!(s.to_string(), "0-1,3");
        let picks: Vec<String> = (0..4).map(|i| s.nth(i).to_string()).collect();
        assert_eq!(picks, ["0", "1", "3", "0"], "the i-th CPU, round robin");
        for bad in ["", "a", "2-1", "1-", "99999", "0-4000000000"] {
            let e = bad.parse::<CpuSet>().unwrap_err();
            assert!(e.to_string().contains(&format!("`{bad}`")), "{e}");
        }
    }

    #[test]
    fn pinning_narrows_the_allowed_set() {
        // On a thread of its own: the test harness's other threads keep their masks.
        std::thread::spawn(|| {
            let all = CpuSet::allowed();
            let one = CpuSet::new(vec![*all.cpus().last().unwrap()]).unwrap();
            one.pin_current_thread().unwrap();
            assert_eq!(CpuSet::allowed(), one);
            // A thread started now inherits the mask.
            let inherited = std::thread::spawn(CpuSet::allowed).join().unwrap();
            assert_eq!(inherited, one);
        })
        .join()
        .unwrap();
    }
}
