//! A sweep's cells run here, `jobs` at a time, each in a `wt sweep cell` process of its own.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use sweep::{Cell, Db, Status};

use super::{cell_dir, db_path, status::status_text};

/// Runs `todo` (of the sweep's `cells`, of which `done_before` are done) `jobs` at a time;
/// `again` is the command that goes on after an interruption.
pub(super) fn run(
    again: &str,
    dir: &Path,
    db: &Db,
    (cells, done_before): (&[Cell], usize),
    todo: Vec<&Cell>,
    jobs: usize,
) -> Result<()> {
    let left_out = cells.len() - done_before - todo.len();
    let left_out = if left_out > 0 {
        format!(", {left_out} left out by --shard or --only")
    } else {
        String::new()
    };
    println!(
        "sweep                {} ({} cells: {done_before} done, {} to run{left_out}, {jobs} at a time)",
        dir.display(),
        cells.len(),
        todo.len(),
    );
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} cells  {elapsed} elapsed, ETA {eta}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let exe = std::env::current_exe().context("locating the wt binary")?;
    // Oversubscribed libtorch pools (OpenMP threads spin between ops) cost far more than the
    // parallelism gains: each cell gets its share of the CPUs.
    let threads = (jobs > 1).then(|| (procs::CpuSet::allowed().len() / jobs).max(1));
    if let Some(t) = threads {
        println!(
            "threads              {t} libtorch thread(s) per cell ({} CPUs, {} cells at a time)",
            procs::CpuSet::allowed().len(),
            jobs
        );
    }
    let mut queue = todo.into_iter();
    let mut running: Vec<(Child, &Cell)> = vec![];
    let mut failed = vec![];
    let sweep_started = Instant::now();
    procs::signals::install();
    loop {
        while running.len() < jobs && !procs::signals::interrupted() {
            let Some(cell) = queue.next() else { break };
            running.push((start_cell(&exe, dir, cell, threads)?, cell));
            bar.set_message(cell.label());
        }
        if running.is_empty() {
            break;
        }
        // Children run for minutes: a poll a quarter second costs nothing and needs no thread.
        std::thread::sleep(Duration::from_millis(250));
        let mut i = 0;
        while i < running.len() {
            if let Some(status) = running[i].0.try_wait()? {
                let (_, cell) = running.remove(i);
                // A cell stopped by our SIGTERM keeps its resume point: interrupted, not failed.
                let outcome = match (status.success(), procs::signals::interrupted()) {
                    (true, _) => Status::Done,
                    (false, true) => Status::Interrupted,
                    (false, false) => Status::Failed,
                };
                // A line per cell as well as the bar, which a log file (no terminal) does not show.
                // Read the bar before `suspend`: it holds the bar's lock while the closure runs.
                let line = format!(
                    "cell {} {} ({}), {} of {} after {:.0} s",
                    cell.id,
                    outcome.as_str(),
                    cell.label(),
                    bar.position() + 1,
                    bar.length().unwrap_or(0),
                    sweep_started.elapsed().as_secs_f64()
                );
                bar.suspend(|| eprintln!("{line}"));
                if outcome == Status::Failed {
                    failed.push(cell);
                }
                // A cell records its own interruption; one the signal ended before it could is
                // recorded here.
                if outcome == Status::Interrupted && db.status(&cell.id)? == Some(Status::Running) {
                    db.interrupt_cell(&cell.id)?;
                }
                bar.inc(1);
            } else {
                i += 1;
            }
        }
        if procs::signals::interrupted() {
            for (c, _) in &running {
                // SAFETY: kill on our own child's pid, not yet reaped.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
        }
    }
    bar.finish_and_clear();
    print!("{}", status_text(dir, db)?);
    if procs::signals::interrupted() {
        bail!(crate::Interrupted {
            done: db
                .cells()?
                .iter()
                .filter(|c| c.status == Status::Done)
                .count(),
            total: cells.len(),
            unit: "cells",
            log: db_path(dir),
            resume: format!("`{again}`"),
        });
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} cells failed: {} (their errors: wt sweep status {})",
            failed.len(),
            cells.len(),
            failed
                .iter()
                .map(|c| c.id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            dir.display()
        );
    }
    Ok(())
}

/// `wt sweep cell DIR ID`, its output into the cell's log; it dies with this process.
fn start_cell(exe: &Path, dir: &Path, cell: &Cell, threads: Option<usize>) -> Result<Child> {
    let cdir = cell_dir(dir, &cell.id);
    std::fs::create_dir_all(&cdir).with_context(|| format!("creating {}", cdir.display()))?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(cdir.join("cell.log"))
        .with_context(|| format!("opening {}", cdir.join("cell.log").display()))?;
    let parent = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(exe);
    cmd.args(["sweep", "cell"]).arg(dir).arg(&cell.id);
    if let Some(t) = threads {
        cmd.args(["--threads", &t.to_string()]);
    }
    cmd.stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(move || procs::die_with_parent(parent));
    }
    cmd.spawn().context("starting wt sweep cell")
}
