//! Per-step wall time of each task's evaluation env (random actions, resets excluded), and how
//! long making it takes; printed, not asserted. A plain `main` (no harness) so that one thread
//! runs the envs and nothing else holds the GIL:
//!
//! `cargo bench -p actors --bench env_step`

use std::time::Instant;

use actors::{EvalEnv, EvalSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::KNOWN_TASKS;

fn main() -> Result<(), actors::EnvError> {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for task in KNOWN_TASKS {
        let t0 = Instant::now();
        let mut env = EvalEnv::new(EvalSpec::for_task(task)?)?;
        let made = t0.elapsed();
        // Kitchen steps are slow; fewer keep the run short.
        let steps = if task == "kitchen" { 150 } else { 500 };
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
        println!(
            "step time {task:>16}: {:7.1} us/step over {steps} steps ({resets} resets), make {:.0} ms",
            1e6 * stepping / steps as f64,
            made.as_secs_f64() * 1e3
        );
    }
    Ok(())
}
