//! The task names the two sides of a farm agree on: the learner's checkpoints record one, and
//! the farm hands it to each actor to build that task's evaluation environment.

/// Every task `wt` knows, by its canonical name.
pub const KNOWN_TASKS: [&str; 10] = [
    "pointmaze-umaze",
    "pointmaze-medium",
    "pointmaze-large",
    "antmaze-umaze",
    "antmaze-medium",
    "antmaze-large",
    "kitchen",
    "hopper",
    "walker2d",
    "halfcheetah",
];
