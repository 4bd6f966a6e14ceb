//! One child process of the farm: started in a process group of its own and tied to the
//! supervisor's life, its stdout read line by line on a thread of its own (control messages,
//! and stray prints, which are logged), its stderr drained as it runs into the farm's log and a
//! short tail kept for error messages, so that a chatty child never blocks on a full pipe.

use std::collections::VecDeque;
use std::fmt;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{ChildStdin, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;

use crate::error::FarmError;

/// Which child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The inference server.
    Server,
    /// Actor process `i`.
    Actor(u32),
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Role::Server => f.write_str("server"),
            Role::Actor(i) => write!(f, "actor {i}"),
        }
    }
}

/// What the reader threads tell the supervisor. `id` names the incarnation, so that lines of a
/// child that was replaced are told apart from its successor's.
#[derive(Debug)]
pub(crate) enum Event {
    /// A line on the child's stdout.
    Line { role: Role, id: u64, line: String },
    /// Its stdout closed: it exited, or is about to.
    Eof { role: Role, id: u64 },
}

/// The farm's log: children's stderr and stray stdout lines, each prefixed with who wrote it.
pub(crate) type Log = Option<Arc<Mutex<File>>>;

const TAIL_LINES: usize = 30;

/// A running child. What it has said and whether it is late are the supervisor's state's to
/// track (`crate::state`); this is the process and its pipes.
pub(crate) struct Child {
    process: std::process::Child,
    stdin: Option<ChildStdin>,
    tail: Arc<Mutex<VecDeque<String>>>,
}

fn log_line(log: &Log, role: Role, what: &str, line: &str) {
    if let Some(f) = log {
        if let Ok(mut f) = f.lock() {
            let _ = writeln!(f, "[{role} {what}] {line}");
        }
    }
}

impl Child {
    /// Starts `cmd` as `role`. Its stdout lines and its end arrive on `events`.
    pub fn spawn(
        mut cmd: Command,
        role: Role,
        id: u64,
        events: Sender<Event>,
        log: Log,
    ) -> Result<Child, FarmError> {
        let parent = std::process::id() as libc::pid_t;
        cmd.stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                // A group of its own: a terminal's Ctrl-C reaches the supervisor alone, which
                // then stops its children in order.
                libc::setpgid(0, 0);
                procs::die_with_parent(parent)
            });
        }
        let mut process = cmd.spawn().map_err(|cause| FarmError::Spawn {
            what: role.to_string(),
            cause,
        })?;
        let stdout = process.stdout.take().expect("stdout is piped");
        let stderr = process.stderr.take().expect("stderr is piped");
        let tail = Arc::new(Mutex::new(VecDeque::with_capacity(TAIL_LINES)));
        let out_log = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if control::from_line::<serde_json::Value>(&line).is_none() {
                    log_line(&out_log, role, "stdout", &line);
                    continue;
                }
                if events.send(Event::Line { role, id, line }).is_err() {
                    return;
                }
            }
            let _ = events.send(Event::Eof { role, id });
        });
        let err_tail = tail.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                log_line(&log, role, "stderr", &line);
                if let Ok(mut t) = err_tail.lock() {
                    if t.len() == TAIL_LINES {
                        t.pop_front();
                    }
                    t.push_back(line);
                }
            }
        });
        let stdin = process.stdin.take();
        Ok(Child {
            process,
            stdin,
            tail,
        })
    }

    /// Writes one line to its stdin; false if it is gone.
    pub fn tell(&mut self, line: &str) -> bool {
        match &mut self.stdin {
            Some(s) => writeln!(s, "{line}").and_then(|()| s.flush()).is_ok(),
            None => false,
        }
    }

    /// Sends `signal`.
    pub fn signal(&self, signal: libc::c_int) {
        // SAFETY: kill on our own child's pid; it is not reaped before `reap`, so the pid is ours.
        unsafe { libc::kill(self.process.id() as libc::pid_t, signal) };
    }

    /// Waits for it to exit, SIGKILLing it after `grace`.
    pub fn reap(&mut self, grace: Duration) -> ExitStatus {
        let deadline = Instant::now() + grace;
        loop {
            match self.process.try_wait() {
                Ok(Some(status)) => return status,
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                _ => {
                    let _ = self.process.kill();
                    return self
                        .process
                        .wait()
                        .unwrap_or_else(|_| ExitStatus::from_raw(libc::SIGKILL));
                }
            }
        }
    }

    /// The last lines of its stderr.
    pub fn stderr_tail(&self) -> String {
        // The reader thread may still hold lines written just before the exit.
        std::thread::sleep(Duration::from_millis(20));
        self.tail
            .lock()
            .map(|t| t.iter().cloned().collect::<Vec<_>>().join("\n"))
            .unwrap_or_default()
    }
}

/// `exit code 1`, `signal 9 (SIGKILL)`.
pub(crate) fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => {
            let name = match s {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                libc::SIGINT => " (SIGINT)",
                _ => "",
            };
            format!("signal {s}{name}")
        }
        _ => "an unknown status".into(),
    }
}
