//! `EnvBackend::Mujoco` against Gymnasium: two envs of one id, one stepped by `env.step`, the
//! other by `mj_step` from Rust, reset with the same seeds and given the same actions, must
//! return the same observations, rewards, terminations and truncations, bit for bit, over
//! thousands of steps and many episodes. Each case also checks that its episodes went where the
//! rules differ (falls, time limits, goals reached, clipped actions), so a rule left out would
//! show.

use control::EnvBackend;
use envs::{EnvError, Obs, PyEnv, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

/// What the episodes of a case went through.
#[derive(Debug, Default)]
struct Seen {
    steps: usize,
    episodes: usize,
    terminated: usize,
    truncated: usize,
    rewarded: usize,
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn same_obs(a: &Obs, b: &Obs) -> bool {
    let goal = |g: &Option<Vec<f64>>| g.as_deref().map(bits);
    bits(&a.observation) == bits(&b.observation)
        && goal(&a.achieved_goal) == goal(&b.achieved_goal)
        && goal(&a.desired_goal) == goal(&b.desired_goal)
}

fn same_step(a: &Step, b: &Step) -> bool {
    same_obs(&a.obs, &b.obs)
        && a.reward.to_bits() == b.reward.to_bits()
        && a.terminated == b.terminated
        && a.truncated == b.truncated
}

/// Steps both backends `steps` times; `policy` picks the action from the last observation.
fn lockstep(
    id: &str,
    kwargs: Value,
    options: Value,
    steps: usize,
    mut policy: impl FnMut(&Obs, &mut ChaCha8Rng) -> Vec<f32>,
) -> Seen {
    let mut gym = PyEnv::make(id, kwargs.clone()).expect("the gymnasium env");
    let mut direct =
        PyEnv::make_with(id, kwargs, EnvBackend::Mujoco).expect("the mujoco-backed env");
    assert_eq!(direct.backend(), EnvBackend::Mujoco);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut seen = Seen::default();
    let mut seed = 0;
    let reset = |gym: &mut PyEnv, direct: &mut PyEnv, seed: u64| {
        let a = gym.reset(Some(seed), options.clone()).expect("reset");
        let b = direct.reset(Some(seed), options.clone()).expect("reset");
        assert!(same_obs(&a, &b), "{id} seed {seed}: resets differ");
        a
    };
    let mut obs = reset(&mut gym, &mut direct, seed);
    seen.episodes = 1;
    let mut t = 0;
    while seen.steps < steps {
        let action = policy(&obs, &mut rng);
        let a = gym.step(&action).expect("gymnasium step");
        let b = direct.step(&action).expect("mujoco step");
        assert!(
            same_step(&a, &b),
            "{id} seed {seed} step {t}, action {action:?}:\n gymnasium {a:?}\n mujoco    {b:?}"
        );
        seen.steps += 1;
        t += 1;
        seen.terminated += usize::from(a.terminated);
        seen.truncated += usize::from(a.truncated);
        seen.rewarded += usize::from(a.reward > 0.0);
        obs = a.obs;
        if a.terminated || a.truncated {
            seed += 1;
            t = 0;
            obs = reset(&mut gym, &mut direct, seed);
            seen.episodes += 1;
        }
    }
    let (g, d) = (gym.step_times(), direct.step_times());
    assert!(g.python_ns > 0 && d.python_ns > 0, "{g:?} {d:?}");
    eprintln!("{id}: {seen:?}");
    seen
}

fn uniform(n: usize, bound: f32) -> impl FnMut(&Obs, &mut ChaCha8Rng) -> Vec<f32> {
    move |_, rng| (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
}

#[test]
fn hopper_falls_as_in_gymnasium() {
    let seen = lockstep("Hopper-v4", Value::Null, Value::Null, 3000, uniform(3, 1.0));
    assert!(seen.terminated > 20, "{seen:?}");
}

#[test]
fn walker2d_and_its_time_limit() {
    // Small actions keep some walkers up until the short limit.
    let seen = lockstep(
        "Walker2d-v4",
        json!({ "max_episode_steps": 60 }),
        Value::Null,
        3000,
        uniform(6, 0.3),
    );
    assert!(seen.terminated > 5 && seen.truncated > 2, "{seen:?}");
}

#[test]
fn half_cheetah_never_ends_but_by_the_limit() {
    let seen = lockstep(
        "HalfCheetah-v4",
        json!({ "max_episode_steps": 200 }),
        Value::Null,
        2000,
        uniform(6, 1.2),
    );
    assert_eq!(seen.terminated, 0);
    assert_eq!(seen.truncated, 10, "{seen:?}");
}

/// Pushes towards the goal harder than the action bound (so PointMaze's clipping acts) with
/// noise; `gain` 0 is a random walk.
fn towards_goal(gain: f32, noise: f32, n: usize) -> impl FnMut(&Obs, &mut ChaCha8Rng) -> Vec<f32> {
    move |obs, rng| {
        let (a, g) = (
            obs.achieved_goal.as_deref().unwrap_or(&[0.0, 0.0]),
            obs.desired_goal.as_deref().unwrap_or(&[0.0, 0.0]),
        );
        (0..n)
            .map(|i| {
                let pull = if i < 2 {
                    (g[i] - a[i]) as f32 * gain
                } else {
                    0.0
                };
                pull + rng.gen_range(-noise..noise)
            })
            .collect()
    }
}

#[test]
fn point_maze_reaches_its_goals_as_in_gymnasium() {
    let seen = lockstep(
        "PointMaze_Medium-v3",
        json!({ "continuing_task": false, "max_episode_steps": 150 }),
        json!({ "reset_cell": [1, 1], "goal_cell": [2, 2] }),
        4000,
        towards_goal(3.0, 1.5, 2),
    );
    assert!(
        seen.terminated > 10 && seen.rewarded == seen.terminated,
        "{seen:?}"
    );
}

#[test]
fn point_maze_continuing_task_does_not_end_at_the_goal() {
    let seen = lockstep(
        "PointMaze_UMaze-v3",
        json!({ "continuing_task": true, "max_episode_steps": 100 }),
        json!({ "reset_cell": [1, 1], "goal_cell": [1, 2] }),
        1000,
        towards_goal(3.0, 0.5, 2),
    );
    assert_eq!(seen.terminated, 0);
    assert!(seen.rewarded > 50 && seen.truncated == 10, "{seen:?}");
}

#[test]
fn ant_maze_steps_as_in_gymnasium() {
    // Start and goal in one cell, so that a random ant sometimes comes within the radius.
    let seen = lockstep(
        "AntMaze_UMaze-v4",
        json!({ "continuing_task": false, "max_episode_steps": 100 }),
        json!({ "reset_cell": [1, 1], "goal_cell": [1, 1] }),
        2000,
        uniform(8, 1.0),
    );
    assert!(seen.truncated > 5 && seen.terminated > 5, "{seen:?}");
    assert_eq!(seen.rewarded, seen.terminated, "{seen:?}");
}

#[test]
fn unsupported_envs_are_refused_by_name() {
    for (id, kwargs, expect) in [
        ("Hopper-v5", Value::Null, "hopper_v5"),
        (
            "PointMaze_UMaze-v3",
            json!({ "reward_type": "dense" }),
            "reward_type",
        ),
        (
            "PointMaze_UMaze-v3",
            json!({ "continuing_task": true, "reset_target": true }),
            "reset_target",
        ),
    ] {
        let err = PyEnv::make_with(id, kwargs, EnvBackend::Mujoco).unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(err, EnvError::Unsupported { .. })
                && text.contains(id)
                && text.contains(expect),
            "{text}"
        );
    }
}

#[test]
fn a_step_before_any_reset_is_refused() {
    let mut env = PyEnv::make_with("Hopper-v4", Value::Null, EnvBackend::Mujoco).expect("env");
    let err = env.step(&[0.0; 3]).unwrap_err();
    assert!(matches!(err, EnvError::NoEpisode { .. }), "{err}");
}
