//! The machine's own floor for a cross-process round trip, against which the farm's null-model
//! round trip is judged: two processes (a fork) ping-pong a counter in shared memory, waking each
//! other with a futex, with an eventfd pair, or by spinning on the counter, pinned to two CPUs or
//! sharing one. `cargo bench --bench ipc_floor [-- ROUNDS]` prints p50 / p90 / p99 / max in
//! microseconds per round trip; `benches/farm.sh` prints it beside the farm's.
//!
//! Nothing here is the farm's code: it is what any two processes on this kernel and CPU pay to
//! hand a message back and forth, the least an iceoryx2 round trip with a blocking wait can cost.

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Instant;

use hdrhistogram::Histogram;

/// How the waiting side waits.
#[derive(Clone, Copy, PartialEq)]
enum Wake {
    /// `FUTEX_WAIT` on the shared counter, `FUTEX_WAKE` after each write.
    Futex,
    /// A blocking `read` of an eventfd, a `write` of the other one to answer.
    Eventfd,
    /// Spinning on the counter: no system call, and a core each (the lower bound).
    Spin,
}

impl Wake {
    fn name(self) -> &'static str {
        match self {
            Wake::Futex => "futex",
            Wake::Eventfd => "eventfd",
            Wake::Spin => "spin",
        }
    }
}

fn futex(word: &AtomicU32, op: libc::c_int, value: u32) {
    // SAFETY: `word` lives in a shared mapping for both processes' lifetime; FUTEX_WAIT and
    // FUTEX_WAKE read it only.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word as *const AtomicU32,
            op,
            value,
            std::ptr::null::<libc::timespec>(),
        );
    }
}

/// Waits until `word` holds `want` (it is written only by the other side).
fn wait_for(word: &AtomicU32, want: u32, wake: Wake) {
    loop {
        let now = word.load(Ordering::Acquire);
        if now == want {
            return;
        }
        match wake {
            Wake::Futex => futex(word, libc::FUTEX_WAIT, now),
            Wake::Spin => std::hint::spin_loop(),
            Wake::Eventfd => unreachable!("eventfd waits in `read`"),
        }
    }
}

fn pin(cpu: usize) {
    if let Some(set) = procs::CpuSet::new(vec![cpu]) {
        // Unpinned, the round trips still run, only less repeatably: not worth stopping for.
        let _ = set.pin_current_thread();
    }
}

fn eventfd_write(fd: libc::c_int) {
    let one: u64 = 1;
    // SAFETY: writes 8 bytes from a live u64 to an eventfd.
    unsafe { libc::write(fd, &one as *const u64 as *const libc::c_void, 8) };
}

fn eventfd_read(fd: libc::c_int) {
    let mut value: u64 = 0;
    // SAFETY: reads 8 bytes into a live u64 from an eventfd.
    unsafe { libc::read(fd, &mut value as *mut u64 as *mut libc::c_void, 8) };
}

/// Round trips in nanoseconds: the parent writes odd values, the child answers with the next
/// even one.
fn ping_pong(wake: Wake, cpus: (usize, usize), rounds: u32) -> Histogram<u64> {
    // SAFETY: an anonymous shared mapping of one page, unmapped at the end; both processes
    // see the same counter.
    let page = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            4096,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED | libc::MAP_ANONYMOUS,
            -1,
            0,
        )
    };
    assert!(page != libc::MAP_FAILED, "mmap failed");
    // SAFETY: the page is zeroed, aligned and outlives both processes' use of it.
    let word: &AtomicU32 = unsafe { &*(page as *const AtomicU32) };
    // SAFETY: plain eventfd creation.
    let (to_child, to_parent) = unsafe { (libc::eventfd(0, 0), libc::eventfd(0, 0)) };
    // SAFETY: plain getpid, read before the fork for the child's parent-death check.
    let parent = unsafe { libc::getpid() };
    // SAFETY: the child only makes system calls and touches the shared page, then `_exit`s.
    let child = unsafe { libc::fork() };
    assert!(child >= 0, "fork failed");
    if child == 0 {
        // A killed benchmark must not leave its child spinning or waiting forever.
        if procs::die_with_parent(parent).is_err() {
            // SAFETY: leaves at once, before touching anything shared.
            unsafe { libc::_exit(1) };
        }
        pin(cpus.1);
        for i in 0..rounds {
            match wake {
                Wake::Eventfd => {
                    eventfd_read(to_child);
                    eventfd_write(to_parent);
                }
                _ => {
                    wait_for(word, 2 * i + 1, wake);
                    word.store(2 * i + 2, Ordering::Release);
                    if wake == Wake::Futex {
                        futex(word, libc::FUTEX_WAKE, 1);
                    }
                }
            }
        }
        // SAFETY: leaves without running the parent's destructors or atexit handlers.
        unsafe { libc::_exit(0) };
    }
    pin(cpus.0);
    let mut histogram =
        Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds");
    for i in 0..rounds {
        let start = Instant::now();
        match wake {
            Wake::Eventfd => {
                eventfd_write(to_child);
                eventfd_read(to_parent);
            }
            _ => {
                word.store(2 * i + 1, Ordering::Release);
                if wake == Wake::Futex {
                    futex(word, libc::FUTEX_WAKE, 1);
                }
                wait_for(word, 2 * i + 2, wake);
            }
        }
        let _ = histogram.record((start.elapsed().as_nanos() as u64).max(1));
    }
    // SAFETY: reaps the child; closes what this function opened.
    unsafe {
        libc::waitpid(child, std::ptr::null_mut(), 0);
        libc::close(to_child);
        libc::close(to_parent);
        libc::munmap(page, 4096);
    }
    histogram
}

fn main() {
    let rounds: u32 = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(|a| {
            a.parse().unwrap_or_else(|_| {
                eprintln!("ipc_floor: ROUNDS must be a positive number, got `{a}`");
                std::process::exit(2)
            })
        })
        .unwrap_or(20_000);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut layouts = vec![("one CPU", (0, 0))];
    if cpus > 1 {
        layouts.insert(0, ("two CPUs", (0, 1)));
    }
    println!("round trip between two processes, {rounds} rounds each, microseconds");
    println!(
        "{:<8} {:<9} {:>8} {:>8} {:>8} {:>9}",
        "wake", "pinned", "p50", "p90", "p99", "max"
    );
    for wake in [Wake::Futex, Wake::Eventfd, Wake::Spin] {
        for &(name, pair) in &layouts {
            // Two spinners on one CPU would only measure the scheduler's time slice.
            if wake == Wake::Spin && pair.0 == pair.1 {
                continue;
            }
            let h = ping_pong(wake, pair, rounds);
            let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
            println!(
                "{:<8} {:<9} {:>8.1} {:>8.1} {:>8.1} {:>9.1}",
                wake.name(),
                name,
                us(0.5),
                us(0.9),
                us(0.99),
                h.max() as f64 / 1e3
            );
        }
    }
}
