//! Times the maze2d generator: `cargo run --release -p envs --example gen_pointmaze -- OUT.hdf5
//! [STEPS] [MAZE] [MAX_PLAN_CELLS] [NOISE] [MAX_SEGMENT_STEPS]` (defaults: 20000 large 4 0.5 400).

use envs::{generate, CellSet, PointMazeGenConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or_else(|| default.to_string());
    let parse = |i: usize, default: &str| -> f64 {
        arg(i, default)
            .parse()
            .unwrap_or_else(|e| panic!("argument {}: {e}", i + 1))
    };
    let cfg = PointMazeGenConfig {
        maze: arg(2, "large"),
        steps: parse(1, "20000") as usize,
        seed: 0,
        action_noise: parse(4, "0.5"),
        start_cells: CellSet::All,
        goal_cells: CellSet::All,
        max_plan_cells: parse(3, "4") as usize,
        max_segment_steps: parse(5, "400") as usize,
    };
    match generate(&cfg, std::path::Path::new(&arg(0, "gen_pointmaze.hdf5"))) {
        Ok(s) => println!("{s:?}"),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
