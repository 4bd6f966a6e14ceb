//! Per-step wall time of each task's evaluation env (random actions, resets excluded), and how
//! long making it takes, with each backend: Gymnasium's `env.step`, and MuJoCo stepped from Rust
//! (`farm.env_backend = "mujoco"`) where it supports the env, given the same actions. Printed,
//! not asserted. A plain `main` (no harness) so that one thread runs the envs and nothing else
//! holds the GIL:
//!
//! `cargo bench -p envs --bench env_step`

use std::time::Instant;

use control::EnvBackend;
use envs::{EnvError, EvalEnv, EvalSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tasks::KNOWN_TASKS;

/// Mean us per step over `steps` random actions, and the make time in ms; `None` where the
/// backend does not step this env.
fn time_steps(
    task: &str,
    backend: EnvBackend,
    steps: usize,
) -> Result<Option<(f64, usize, f64)>, EnvError> {
    let mut spec = EvalSpec::for_task(task)?;
    spec.backend = backend;
    let t0 = Instant::now();
    let mut env = match EvalEnv::new(spec) {
        Ok(env) => env,
        Err(EnvError::Unsupported { .. }) if backend == EnvBackend::Mujoco => return Ok(None),
        Err(e) => return Err(e),
    };
    let made = t0.elapsed();
    // The same actions for each backend.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let act_dim = env.spec().act_dim;
    let (mut stepping, mut resets, mut seed) = (0.0, 0, 0);
    env.reset(seed)?;
    for _ in 0..steps {
        let a: Vec<f32> = (0..act_dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let t = Instant::now();
        let done = env.step(&a)?.done;
        stepping += t.elapsed().as_secs_f64();
        if done {
            seed += 1;
            resets += 1;
            env.reset(seed)?;
        }
    }
    Ok(Some((
        1e6 * stepping / steps as f64,
        resets,
        made.as_secs_f64() * 1e3,
    )))
}

fn main() -> Result<(), EnvError> {
    for task in KNOWN_TASKS {
        // Kitchen steps are slow; fewer keep the run short.
        let steps = if task == "kitchen" { 150 } else { 2000 };
        let gym = time_steps(task, EnvBackend::Gymnasium, steps)?;
        let direct = time_steps(task, EnvBackend::Mujoco, steps)?;
        let Some((gym_us, resets, made_ms)) = gym else {
            continue;
        };
        let mujoco = match direct {
            Some((us, _, _)) => format!("mujoco {us:7.1} us/step ({:.2}x faster)", gym_us / us),
            None => "mujoco n/a".to_string(),
        };
        println!(
            "step time {task:>26}: gymnasium {gym_us:7.1} us/step, {mujoco}; {steps} steps ({resets} resets), make {made_ms:.0} ms"
        );
    }
    Ok(())
}
