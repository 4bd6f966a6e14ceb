//! The evaluation engine: batched left-padded contexts give each slot what the reference's
//! unpadded batch-1 loop gives it; cached waypoints equal recomputed ones for goal tasks; a bad
//! request gets its own error while the rest of the batch is served; a hot swap changes the
//! weights and refuses a model of other sizes; a kitchen checkpoint trained with
//! `policy.goal_robot = "zero"` answers the same whatever the goal's robot joints; with a fixed
//! batch shape a slot's answers do not depend on what shares its batch.

mod common;

use datasets::{Dataset, TaskChoice};
use learner::model::ContextLayout;
use learner::Checkpoint;
use serve::engine::{Engine, InferError, Precision, Request, WaypointMode};
use tch::{Device, Tensor};

/// A tiny trained run and two independent loads of its checkpoint (training twice would not
/// do: tests share libtorch's global generator across threads).
fn trained(
    data_path: &std::path::Path,
    extra: &[&str],
) -> (tempfile::TempDir, Checkpoint, Checkpoint) {
    let cfg = common::tiny_config(data_path, extra);
    let data = Dataset::open(data_path, TaskChoice::Auto).unwrap();
    let run = tempfile::tempdir().unwrap();
    learner::train(&cfg, &data, run.path(), false).unwrap();
    let load = || Checkpoint::load(run.path(), Device::Cpu).unwrap();
    let (a, b) = (load(), load());
    (run, a, b)
}

fn pointmaze(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("pm.hdf5");
    let table = learner::ConfigSource::embedded()
        .resolve(None, &["generate.steps=3000".into()])
        .unwrap()
        .table;
    let gen: envs::PointMazeGenConfig = table["generate"].clone().try_into().unwrap();
    envs::generate(&gen, &path).unwrap();
    path
}

/// A deterministic pseudo-observation stream for slot `a` at step `t`.
fn obs(a: usize, t: usize, dim: usize) -> Vec<f32> {
    (0..dim)
        .map(|j| (((a * 31 + t * 7 + j * 3) % 17) as f32 - 8.0) / 4.0)
        .collect()
}

/// The reference loop for one slot: the whole unpadded context, waypoints recomputed.
fn reference_action(ckpt: &Checkpoint, states: &[Vec<f32>], target: &[f32]) -> Vec<f32> {
    let d = ckpt.sidecar.policy;
    let n = states.len() as i64;
    let s = Tensor::from_slice(&states.concat()).view([1, n, d.obs_dim as i64]);
    let g = Tensor::from_slice(&target.repeat(states.len())).view([1, n, d.target_dim as i64]);
    let w = match &ckpt.waypoint {
        Some(net) => tch::no_grad(|| net.forward(&s, &g)),
        None => Tensor::zeros([1, n, 0], (tch::Kind::Float, Device::Cpu)),
    };
    let a = Tensor::zeros([1, n, d.act_dim as i64], (tch::Kind::Float, Device::Cpu));
    let mean = tch::no_grad(|| {
        ckpt.policy
            .forward_t(&s, &g, &w, &a, &ContextLayout::Slots, false)
    });
    Vec::try_from(mean.select(1, n - 1).view([-1])).unwrap()
}

#[test]
fn batched_cached_engine_matches_the_reference_loop_on_a_goal_task() {
    let dir = tempfile::tempdir().unwrap();
    let data = pointmaze(dir.path());
    let (_run, c1, c2) = trained(&data, &[]);
    let d = c1.sidecar.policy;
    let mut cached = Engine::new(c1, WaypointMode::Cached, Precision::Fp32, 4, Device::Cpu);
    let mut recompute = Engine::new(c2, WaypointMode::Recompute, Precision::Fp32, 4, Device::Cpu);
    let goals = [[1.0f32, 2.0], [-1.0, 0.5], [0.0, -1.0]];
    let mut history: Vec<Vec<Vec<f32>>> = vec![vec![]; 3];
    let mut worst = 0.0f32;
    for t in 0..(d.context + 9) {
        // slot 2 starts a new episode at t = 7; slot 1 skips some steps (not waiting then)
        let active: Vec<usize> = (0..3).filter(|&a| !(a == 1 && t % 3 == 2)).collect();
        let observations: Vec<Vec<f32>> = active.iter().map(|&a| obs(a, t, d.obs_dim)).collect();
        let requests: Vec<Request> = active
            .iter()
            .zip(&observations)
            .map(|(&a, o)| Request {
                slot: a,
                reset: t == 0 || (a == 2 && t == 7),
                obs: o,
                target: &goals[a],
            })
            .collect();
        let a1 = cached.act(&requests);
        let a2 = recompute.act(&requests);
        for ((r, x), y) in requests.iter().zip(&a1).zip(&a2) {
            let (x, y) = (x.as_ref().unwrap(), y.as_ref().unwrap());
            // equal up to float rounding: the waypoint net runs on batches of different sizes
            let close = |p: &[f32], q: &[f32]| p.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-5);
            assert!(
                close(&x.action, &y.action) && close(&x.waypoint, &y.waypoint),
                "cached = recomputed for a constant goal (slot {}, step {t}): {x:?} {y:?}",
                r.slot
            );
            if r.reset {
                history[r.slot].clear();
            }
            history[r.slot].push(r.obs.to_vec());
            let k = history[r.slot].len().min(d.context);
            let context = &history[r.slot][history[r.slot].len() - k..];
            let expected = reference_action(cached.checkpoint(), context, r.target);
            for (p, q) in x.action.iter().zip(&expected) {
                worst = worst.max((p - q).abs());
            }
            assert_eq!(x.waypoint.len(), 2);
        }
    }
    assert!(worst < 1e-5, "batched vs reference loop: {worst}");
}

/// Slot 0's replies on an engine that serves it alone, against one that serves it beside
/// changing company: a batch of 1 to 6 requests (more than the 4 fixed rows: two forwards),
/// other slots starting episodes, a context that grows past the checkpoint's length.
fn slot_zero_alone_and_in_company(alone: &mut Engine, shared: &mut Engine, steps: usize) {
    let d = alone.checkpoint().sidecar.policy;
    let goals = [
        [1.0f32, 2.0],
        [-1.0, 0.5],
        [0.0, -1.0],
        [0.5, 0.5],
        [2.0, 1.0],
        [-2.0, -1.0],
    ];
    for t in 0..steps {
        let company = [0, 1, 2, 5, 3, 4][t % 6];
        let observations: Vec<Vec<f32>> = (0..=company).map(|a| obs(a, t, d.obs_dim)).collect();
        let requests: Vec<Request> = observations
            .iter()
            .enumerate()
            .map(|(a, o)| Request {
                slot: a,
                reset: t == 0 || (a > 0 && t % 7 == a),
                obs: o,
                target: &goals[a],
            })
            .collect();
        let by_itself = alone.act(&requests[..1]).remove(0).unwrap();
        let in_company = shared.act(&requests).remove(0).unwrap();
        assert_eq!(
            by_itself, in_company,
            "slot 0 at step {t} beside {company} others"
        );
    }
}

#[test]
fn a_fixed_shape_engine_answers_a_slot_the_same_whatever_shares_its_batch() {
    let dir = tempfile::tempdir().unwrap();
    let data = pointmaze(dir.path());
    let (run, c1, c2) = trained(&data, &[]);
    let d = c1.sidecar.policy;
    // 3 rows: padded to 4, the fewest at which MKL's products treat every row alike.
    let rows = std::num::NonZeroUsize::new(3).unwrap();
    let load = || Checkpoint::load(run.path(), Device::Cpu).unwrap();
    for mode in [WaypointMode::Cached, WaypointMode::Recompute] {
        let engine =
            |c| Engine::new(c, mode, Precision::Fp32, 6, Device::Cpu).with_fixed_shape(rows);
        let (mut alone, mut shared) = (engine(load()), engine(load()));
        slot_zero_alone_and_in_company(&mut alone, &mut shared, d.context + 12);
    }
    // Padding changes only the rounding: the fixed shape's actions are the dynamic ones'.
    let mut fixed = Engine::new(c1, WaypointMode::Cached, Precision::Fp32, 6, Device::Cpu)
        .with_fixed_shape(rows);
    let mut dynamic = Engine::new(c2, WaypointMode::Cached, Precision::Fp32, 6, Device::Cpu);
    let (action, waypoint) =
        largest_differences(&mut fixed, &mut dynamic, &[1.0, 2.0], d.context + 4);
    assert!(
        action < 1e-5 && waypoint < 1e-5,
        "fixed vs dynamic shape: {action}, {waypoint}"
    );
}

#[test]
fn bad_requests_get_errors_and_the_rest_is_served() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, ckpt, _) = trained(&data_path, &[]);
    let d = ckpt.sidecar.policy;
    let mut engine = Engine::new(ckpt, WaypointMode::Cached, Precision::Fp32, 4, Device::Cpu);
    let good = obs(0, 0, d.obs_dim);
    let mut nan = good.clone();
    nan[3] = f32::NAN;
    let short = &good[..d.obs_dim - 1];
    let target = [3.0f32, 1.0];
    let replies = engine.act(&[
        Request {
            slot: 0,
            reset: true,
            obs: &good,
            target: &target,
        },
        Request {
            slot: 1,
            reset: true,
            obs: &nan,
            target: &target,
        },
        Request {
            slot: 2,
            reset: true,
            obs: short,
            target: &target,
        },
        Request {
            slot: 9,
            reset: true,
            obs: &good,
            target: &target,
        },
        Request {
            slot: 0,
            reset: false,
            obs: &good,
            target: &target,
        },
        Request {
            slot: 3,
            reset: true,
            obs: &good,
            target: &target[..1],
        },
    ]);
    assert!(replies[0]
        .as_ref()
        .is_ok_and(|r| r.action.len() == d.act_dim && r.waypoint.len() == 2));
    assert_eq!(
        replies[1],
        Err(InferError::NonFinite {
            slot: 1,
            field: "observation"
        })
    );
    assert_eq!(
        replies[2],
        Err(InferError::Length {
            slot: 2,
            field: "observation",
            expected: d.obs_dim,
            got: d.obs_dim - 1
        })
    );
    assert_eq!(replies[3], Err(InferError::UnknownSlot { slot: 9, max: 4 }));
    assert_eq!(replies[4], Err(InferError::Duplicate { slot: 0 }));
    assert_eq!(
        replies[5],
        Err(InferError::Length {
            slot: 3,
            field: "target",
            expected: 2,
            got: 1
        })
    );
    // the refused slots' contexts are untouched: a fresh episode there equals slot 0's first step
    let again = engine.act(&[Request {
        slot: 1,
        reset: false,
        obs: &good,
        target: &target,
    }]);
    assert_eq!(again[0].as_ref().unwrap(), replies[0].as_ref().unwrap());
}

#[test]
fn cached_waypoints_keep_their_own_omega_when_a_reward_target_moves() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, c1, c2) = trained(&data_path, &[]);
    let d = c1.sidecar.policy;
    let mut cached = Engine::new(c1, WaypointMode::Cached, Precision::Fp32, 1, Device::Cpu);
    let mut recompute = Engine::new(c2, WaypointMode::Recompute, Precision::Fp32, 1, Device::Cpu);
    let mut differ = false;
    for t in 0..5 {
        let o = obs(0, t, d.obs_dim);
        let target = [3.0f32, 1.0 - 0.1 * t as f32]; // CRTG decremented by observed rewards
        let r = [Request {
            slot: 0,
            reset: t == 0,
            obs: &o,
            target: &target,
        }];
        let (x, y) = (
            cached.act(&r).remove(0).unwrap(),
            recompute.act(&r).remove(0).unwrap(),
        );
        if t == 0 {
            assert_eq!(x, y, "one state: nothing cached yet");
        }
        differ |= x.action != y.action;
    }
    assert!(
        differ,
        "with a moving omega the two modes differ, as documented"
    );
}

/// One episode of slot 0 under `target`, `steps` long, served by both engines: the largest
/// difference between their actions, and between their waypoints.
fn largest_differences(a: &mut Engine, b: &mut Engine, target: &[f32], steps: usize) -> (f32, f32) {
    let d = a.checkpoint().sidecar.policy;
    let largest = |p: &[f32], q: &[f32]| {
        assert_eq!(p.len(), q.len());
        p.iter()
            .zip(q)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0f32, f32::max)
    };
    let (mut action, mut waypoint) = (0.0f32, 0.0f32);
    for t in 0..steps {
        let o = obs(0, t, d.obs_dim);
        let r = [Request {
            slot: 0,
            reset: t == 0,
            obs: &o,
            target,
        }];
        let (x, y) = (a.act(&r).remove(0).unwrap(), b.act(&r).remove(0).unwrap());
        action = action.max(largest(&x.action, &y.action));
        waypoint = waypoint.max(largest(&x.waypoint, &y.waypoint));
    }
    (action, waypoint)
}

#[test]
fn bf16_actions_stay_close_to_fp32() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, c1, c2) = trained(&data_path, &[]);
    let mut fp32 = Engine::new(c1, WaypointMode::Cached, Precision::Fp32, 2, Device::Cpu);
    let mut bf16 = Engine::new(c2, WaypointMode::Cached, Precision::Bf16, 2, Device::Cpu);
    let (worst, _) = largest_differences(&mut fp32, &mut bf16, &[3.0, 1.0], 8);
    // bf16 keeps 8 bits of mantissa: actions of a few tenths differ in the second decimal
    assert!(
        worst > 0.0 && worst < 0.05,
        "bf16 vs fp32 action error {worst}"
    );
}

#[test]
fn a_warmed_up_bf16_engine_acts_as_one_that_never_warmed_up() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, c1, c2) = trained(&data_path, &[]);
    let d = c1.sidecar.policy;
    let mut warmed = Engine::new(c1, WaypointMode::Cached, Precision::Bf16, 12, Device::Cpu);
    let mut fresh = Engine::new(c2, WaypointMode::Cached, Precision::Bf16, 12, Device::Cpu);
    warmed.warm_up(16);
    let target = [3.0f32, 1.0];
    for t in 0..25 {
        let states: Vec<Vec<f32>> = (0..3).map(|slot| obs(slot, t, d.obs_dim)).collect();
        // No reset flag, not even on the first step: a context the warm-up left behind would
        // enter the forward and change the actions.
        let requests: Vec<Request> = states
            .iter()
            .enumerate()
            .map(|(slot, o)| Request {
                slot: slot * 5,
                reset: false,
                obs: o,
                target: &target,
            })
            .collect();
        let actions = |e: &mut Engine| -> Vec<Vec<f32>> {
            e.act(&requests)
                .into_iter()
                .map(|r| r.unwrap().action)
                .collect()
        };
        assert_eq!(actions(&mut warmed), actions(&mut fresh), "step {t}");
    }
}

#[test]
fn a_swap_changes_the_weights_and_refuses_a_model_of_other_sizes() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, ckpt, _) = trained(&data_path, &[]);
    let (_other, longer, _) = trained(&data_path, &["train.steps=15"]);
    let (_wide, wider, _) = trained(&data_path, &["policy.embed=48"]);
    let d = ckpt.sidecar.policy;
    let mut engine = Engine::new(ckpt, WaypointMode::Cached, Precision::Fp32, 1, Device::Cpu);
    let s = obs(0, 0, d.obs_dim);
    let first = engine
        .act(&[Request {
            slot: 0,
            reset: true,
            obs: &s,
            target: &[3.0, 1.0],
        }])
        .remove(0)
        .unwrap();
    let err = engine.swap(wider).unwrap_err();
    assert_eq!(err.what, "policy sizes", "{err}");
    engine.swap(longer).unwrap();
    assert_eq!(engine.checkpoint().sidecar.step, 15);
    let after = engine
        .act(&[Request {
            slot: 0,
            reset: true,
            obs: &s,
            target: &[3.0, 1.0],
        }])
        .remove(0)
        .unwrap();
    assert_ne!(first.action, after.action, "the swapped-in weights answer");
}

#[test]
fn checkpoints_record_their_data_format_and_older_ones_still_load() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (run, ckpt, _) = trained(&data_path, &[]);
    assert_eq!(ckpt.sidecar.dataset.format, Some(datasets::Format::D4rl));
    // A sidecar written before the field existed reads as "format unknown" (treated as D4RL).
    let path = ckpt.dir.join("checkpoint.json");
    let mut side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    side["dataset"].as_object_mut().unwrap().remove("format");
    std::fs::write(&path, side.to_string()).unwrap();
    let (_, old) = Checkpoint::read_sidecar(run.path()).unwrap();
    assert_eq!(old.dataset.format, None);
}

#[test]
fn a_duplicated_checkpoint_answers_as_the_loaded_one_from_tensors_of_its_own() {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let (_run, ckpt, loaded_again) = trained(&data_path, &[]);
    let copy = ckpt.duplicate().unwrap();
    assert_eq!(copy.sidecar, ckpt.sidecar);
    let pairs = [
        (&ckpt.policy_vars, &copy.policy_vars),
        (
            ckpt.waypoint_vars.as_ref().unwrap(),
            copy.waypoint_vars.as_ref().unwrap(),
        ),
    ];
    for (a, b) in pairs {
        let (a, b) = (a.variables(), b.variables());
        assert_eq!(a.len(), b.len());
        for (name, t) in &a {
            let u = &b[name];
            assert!(t.equal(u), "{name}: the same values");
            assert_ne!(t.data_ptr(), u.data_ptr(), "{name}: storage of its own");
            assert_eq!(t.requires_grad(), u.requires_grad(), "{name}");
        }
    }
    let d = ckpt.sidecar.policy;
    // The copy in bf16 first: converting it must leave the original's weights alone.
    let mut bf16 = Engine::new(copy, WaypointMode::Cached, Precision::Bf16, 1, Device::Cpu);
    let mut fp32 = Engine::new(ckpt, WaypointMode::Cached, Precision::Fp32, 1, Device::Cpu);
    let mut reference = Engine::new(
        loaded_again,
        WaypointMode::Cached,
        Precision::Fp32,
        1,
        Device::Cpu,
    );
    let s = obs(0, 0, d.obs_dim);
    let act = |e: &mut Engine| {
        e.act(&[Request {
            slot: 0,
            reset: true,
            obs: &s,
            target: &[3.0, 1.0],
        }])
        .remove(0)
        .unwrap()
        .action
    };
    let _ = act(&mut bf16);
    assert_eq!(act(&mut fp32), act(&mut reference));
}

#[test]
fn a_kitchen_checkpoint_without_the_goals_robot_part_ignores_it_and_only_then() {
    let dir = tempfile::tempdir().unwrap();
    let o = common::wt(&[
        "data",
        "gen",
        "kitchen",
        "--kinds",
        "partial",
        "--demos",
        "2",
        "--out-dir",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let data = dir.path().join("kitchen-partial.hdf5");
    // The same state and goal, but for the robot's 9 joints (another posture in the goal).
    let state = Dataset::open(&data, TaskChoice::Auto)
        .unwrap()
        .obs(0)
        .to_vec();
    let goal = state.clone();
    let mut other_posture = goal.clone();
    other_posture[..9].iter_mut().for_each(|x| *x += 0.5);
    for (goal_robot, ignored) in [("zero", true), ("keep", false)] {
        let set = format!("policy.goal_robot=\"{goal_robot}\"");
        let (_run, ckpt, _) = trained(&data, &[&set]);
        let zeroed = ckpt.sidecar.slots.zeroed_goal_entries.clone();
        assert_eq!(zeroed, if ignored { 0..9 } else { 0..0 });
        let mut engine = Engine::new(ckpt, WaypointMode::Cached, Precision::Fp32, 2, Device::Cpu);
        let replies = engine.act(&[
            Request {
                slot: 0,
                reset: true,
                obs: &state,
                target: &goal,
            },
            Request {
                slot: 1,
                reset: true,
                obs: &state,
                target: &other_posture,
            },
        ]);
        let (a, b) = (replies[0].as_ref().unwrap(), replies[1].as_ref().unwrap());
        assert_eq!(a.waypoint.len(), 60);
        assert_eq!(
            a == b,
            ignored,
            "goal_robot = {goal_robot}: {a:?} against {b:?}"
        );
    }
}
