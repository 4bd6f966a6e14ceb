//! Two farms at once on one machine (a test binary of its own, so that no other test's farm
//! holds a server CPU meanwhile): both finish, their servers sit on different CPUs, and each
//! farm's figures are its own processes'.

mod common;

use std::time::Duration;

use common::farm::*;

#[test]
fn two_farms_at_once_finish_on_distinct_server_cpus_with_their_own_figures() {
    let (dir, run) = tiny_hopper_run();
    let outs = [dir.path().join("a"), dir.path().join("b")];
    let farms: Vec<_> = outs
        .iter()
        .map(|o| {
            start_eval(
                &run,
                &[
                    "--actors",
                    "2",
                    "--episodes",
                    "40",
                    // The placement whose servers claim CPUs of their own.
                    "--set",
                    "farm.placement=split",
                    "--out",
                    o.to_str().unwrap(),
                ],
                &[],
            )
        })
        .collect();
    for f in farms {
        let o = finish(f, Duration::from_secs(180));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let [a, b] = [
        summary(&outs[0].join("eval")),
        summary(&outs[1].join("eval")),
    ];
    if procs::CpuSet::allowed().len() >= 2 {
        assert_ne!(a["server_cpus"], b["server_cpus"], "distinct server CPUs");
        assert_eq!(
            (a["cpus_contended"].as_bool(), b["cpus_contended"].as_bool()),
            (Some(false), Some(false))
        );
    }
    for s in [&a, &b] {
        assert_eq!(s["episodes"], 40);
        assert_eq!(
            s["processes"].as_array().unwrap().len(),
            3,
            "its own server and two actors"
        );
        let idle = s["cores_idle_share"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&idle), "{idle}");
    }
}
