//! A SIGKILLed `wt eval` (a test binary of its own, so that no other test's farm starts
//! meanwhile and removes the dead farm's files before this test counts them): its children die
//! with it, its episodes parse, `--resume` completes the set exactly, and the next farm removes
//! the shared memory it left.

mod common;

use std::time::Duration;

use common::farm::*;

const LONG: Duration = Duration::from_secs(180);

#[test]
fn a_sigkilled_farm_leaves_no_process_and_its_stale_files_go_with_the_resume() {
    let (dir, run) = tiny_hopper_run();
    let out = dir.path().join("out");
    let mut a = layout(150);
    a.extend(["--out".into(), out.display().to_string()]);
    let farm = start_eval(&run, &args(&a), &[]);
    let eval = out.join("eval");
    wait_for(LONG, "the first episodes", || {
        (episodes_so_far(&eval) >= 3).then_some(())
    });
    let pid = farm.id();
    let kids: Vec<u32> = children(pid, "wt-actor")
        .into_iter()
        .chain(children(pid, "wt-server"))
        .collect();
    assert_eq!(kids.len(), 3, "two actors and the server");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = finish(farm, LONG);
    assert!(!o.status.success());
    wait_for(
        Duration::from_secs(2),
        "every child to die with the farm",
        || kids.iter().all(|&k| !exists(k)).then_some(()),
    );
    let prefix = farm_prefix(pid);
    assert!(
        shm_files(&prefix) > 0,
        "the killed farm left shared memory behind (what the next farm must clean)"
    );
    let first = episodes(&eval);
    assert!(
        !first.is_empty() && first.len() < 150,
        "{} episodes",
        first.len()
    );

    let mut resume = a.clone();
    resume.push("--resume".into());
    let o = finish(start_eval(&run, &args(&resume), &[]), LONG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let all = episodes(&eval);
    let seeds: Vec<u64> = by_seed(&all).into_keys().collect();
    assert_eq!(
        seeds,
        (1000..1150).collect::<Vec<_>>(),
        "the set completed exactly: nothing lost, nothing twice"
    );
    for e in &first {
        assert!(all.contains(e), "a finished episode is kept as it was: {e}");
    }
    assert_eq!(summary(&eval)["episodes"], 150);
    assert_eq!(
        shm_files(&prefix),
        0,
        "the next farm removed the dead one's files"
    );
}
