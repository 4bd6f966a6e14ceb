//! Which CPUs a farm's server gets. With `split` placement the server's libtorch threads get
//! CPUs of their own; two farms on one machine must not both take CPU 0, so each claims its
//! server's CPUs with an advisory lock per CPU (`flock`, released by the kernel when the farm's
//! process dies, so a SIGKILLed farm never leaves a claim behind). With `paired`, each serve loop
//! shares a CPU with the actors it answers, and nothing is claimed: the farm uses every CPU.

use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::PathBuf;

use procs::CpuSet;

use crate::config::{FarmConfig, Placement};

/// Where a farm's processes run.
#[derive(Debug)]
pub struct CpuPlan {
    /// The server's CPUs (None: not pinned).
    pub server: Option<CpuSet>,
    /// The actors' CPUs (None: not pinned, or pinned by pair).
    pub actors: Option<CpuSet>,
    /// `paired`: serve loop `w` and its actors run on the `w`-th CPU of `allowed` (round robin).
    pub paired: bool,
    /// The server's serve loops (`farm.serve_loops` resolved).
    pub loops: usize,
    /// Every CPU the farm may use: its figures (cores idle) are over these.
    pub allowed: CpuSet,
    /// The server's CPUs are also another running farm's (every CPU was claimed).
    pub contended: bool,
    /// Held for the farm's life.
    _claims: Vec<File>,
}

fn claims_dir() -> PathBuf {
    std::env::temp_dir().join("wt-cpu-claims")
}

/// A lock on `cpu` if no other farm holds one.
fn try_claim(cpu: usize) -> Option<File> {
    let dir = claims_dir();
    std::fs::create_dir_all(&dir).ok()?;
    let file = File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(dir.join(format!("cpu-{cpu}.lock")))
        .ok()?;
    // SAFETY: flock on a descriptor we own.
    (unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0).then_some(file)
}

impl CpuPlan {
    /// The plan for `farm` on the CPUs `allowed`. `split` takes the first `server_threads`
    /// CPUs no other farm has claimed for its server, and leaves the rest to the actors; with no
    /// CPU to spare for the actors, everything is shared.
    pub fn new(farm: &FarmConfig, allowed: CpuSet) -> CpuPlan {
        let (placement, server_threads) = (farm.placement, farm.server_threads);
        let loops = farm.loop_count(allowed.len());
        let shared = |allowed: CpuSet| CpuPlan {
            server: None,
            actors: None,
            paired: false,
            loops,
            allowed,
            contended: false,
            _claims: vec![],
        };
        if placement == Placement::Paired {
            return CpuPlan {
                paired: true,
                ..shared(allowed)
            };
        }
        if placement == Placement::Shared || allowed.len() <= server_threads {
            return shared(allowed);
        }
        let mut claims = vec![];
        let mut server = vec![];
        for &cpu in allowed.cpus() {
            if server.len() == server_threads {
                break;
            }
            if let Some(lock) = try_claim(cpu) {
                claims.push(lock);
                server.push(cpu);
            }
        }
        let contended = server.len() < server_threads;
        if contended {
            // Every CPU serves some farm already: share the first ones, as a lone farm would.
            server = allowed.cpus()[..server_threads].to_vec();
        }
        let actors: Vec<usize> = allowed
            .cpus()
            .iter()
            .copied()
            .filter(|c| !server.contains(c))
            .collect();
        CpuPlan {
            server: CpuSet::new(server),
            actors: CpuSet::new(actors),
            paired: false,
            loops,
            allowed,
            contended,
            _claims: claims,
        }
    }
}

impl CpuPlan {
    /// The CPU of serve loop `serve_loop` (None: not pinned).
    pub fn loop_cpu(&self, serve_loop: usize) -> Option<CpuSet> {
        self.paired.then(|| self.allowed.nth(serve_loop))
    }

    /// The CPUs of actor `actor` (None: not pinned).
    pub fn actor_cpus(&self, actor: usize) -> Option<CpuSet> {
        if self.paired {
            self.loop_cpu(shm_schema::loop_of(actor, self.loops))
        } else {
            self.actors.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ServeLoops;

    /// The plan for a farm of 4 actors with `placement`, `threads` per loop, loops on auto.
    fn plan(placement: Placement, threads: usize, cpus: CpuSet) -> CpuPlan {
        let mut farm = crate::config::tests::embedded();
        (farm.placement, farm.server_threads, farm.actors) = (placement, threads, 4);
        farm.serve_loops = ServeLoops::Auto;
        CpuPlan::new(&farm, cpus)
    }

    fn text(p: &CpuPlan) -> (String, String) {
        let s = |c: &Option<CpuSet>| c.as_ref().map_or("all".into(), ToString::to_string);
        (s(&p.server), s(&p.actors))
    }

    #[test]
    fn split_gives_the_server_its_own_cpus_and_two_farms_different_ones() {
        // CPUs far above any real machine's, so that no running farm holds their claims.
        let cpus: CpuSet = "900-903".parse().unwrap();
        let first = plan(Placement::Split, 1, cpus.clone());
        assert_eq!(text(&first), ("900".into(), "901-903".into()));
        let second = plan(Placement::Split, 1, cpus.clone());
        assert_eq!(
            text(&second),
            ("901".into(), "900,902-903".into()),
            "the second farm's server avoids the first's"
        );
        drop(first);
        let third = plan(Placement::Split, 2, cpus.clone());
        assert_eq!(
            text(&third),
            ("900,902".into(), "901,903".into()),
            "a claim ends with its farm"
        );
        assert!(!third.contended);
        // Two server threads on two CPUs leave none for the actors: everything is shared.
        let two: CpuSet = "910-911".parse().unwrap();
        assert_eq!(
            text(&plan(Placement::Split, 2, two)),
            ("all".into(), "all".into())
        );
        assert_eq!(
            text(&plan(Placement::Shared, 1, cpus)),
            ("all".into(), "all".into())
        );
    }

    #[test]
    fn paired_puts_each_serve_loop_beside_its_actors() {
        let paired = plan(Placement::Paired, 1, "930-931".parse().unwrap());
        let cpu = |c: Option<CpuSet>| c.map_or("all".into(), |c| c.to_string());
        assert_eq!(
            (cpu(paired.loop_cpu(0)), cpu(paired.loop_cpu(1))),
            ("930".into(), "931".into())
        );
        assert_eq!(paired.loops, 2, "auto: a loop per CPU");
        let actors: Vec<String> = (0..4).map(|a| cpu(paired.actor_cpus(a))).collect();
        assert_eq!(actors, ["930", "931", "930", "931"], "with their loop");
        assert_eq!(
            text(&paired),
            ("all".into(), "all".into()),
            "no process-wide pin"
        );
        let split = plan(Placement::Split, 1, "932-933".parse().unwrap());
        assert_eq!(cpu(split.actor_cpus(1)), "933", "split: the actors' CPUs");
        assert_eq!(split.loops, 1, "auto: one loop unless paired");
        assert_eq!(
            cpu(split.loop_cpu(0)),
            "all",
            "split pins the process, not its loops"
        );
    }

    #[test]
    fn every_cpu_claimed_means_sharing_and_says_so() {
        let cpus: CpuSet = "920-921".parse().unwrap();
        let a = plan(Placement::Split, 1, cpus.clone());
        let b = plan(Placement::Split, 1, cpus.clone());
        let c = plan(Placement::Split, 1, cpus);
        assert_eq!(
            (text(&a).0, text(&b).0, text(&c).0),
            ("920".into(), "921".into(), "920".into())
        );
        assert!(!a.contended && !b.contended && c.contended);
    }
}
