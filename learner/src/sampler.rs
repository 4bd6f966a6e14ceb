//! Training batches drawn from whole trajectories (docs/references.md §1):
//! - policy windows of k steps: a trajectory with probability proportional to its length, two
//!   uniform times, window start = the earlier, hindsight goal = the later; left-padded with zeros
//!   and a mask where the trajectory ends first;
//! - waypoint-network samples (s_t, omega) -> target.
//!
//! Batches are flat `Vec<f32>`s in row-major `[B, T, width]` order, turned into tensors by the
//! trainer; sampling is plain Rust so that it stays a small share of a step.

use std::ops::Range;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::conditioning::{manual_waypoint, SlotSpec};
use crate::config::{Conditioning, LabelClamp};
use datasets::{Dataset, RewardTargets};

/// One policy batch; `waypoints` is filled only for manual waypoints (the waypoint network's
/// are computed on tensors by the trainer).
#[derive(Debug, Clone, Default)]
pub struct WindowBatch {
    /// Windows.
    pub batch: usize,
    /// Slots per window (k).
    pub context: usize,
    /// `[B, k, obs]`.
    pub states: Vec<f32>,
    /// `[B, k, target_dim]`.
    pub targets: Vec<f32>,
    /// `[B, k, waypoint_dim]` for manual waypoints, else empty.
    pub waypoints: Vec<f32>,
    /// `[B, k, act]`.
    pub actions: Vec<f32>,
    /// `[B, k]`: 1 on real rows.
    pub mask: Vec<f32>,
}

/// One waypoint-network batch.
#[derive(Debug, Clone, Default)]
pub struct WaypointBatch {
    /// `[B, obs]`.
    pub states: Vec<f32>,
    /// `[B, target_dim]`.
    pub targets: Vec<f32>,
    /// `[B, out_dim]`.
    pub labels: Vec<f32>,
}

/// Draws batches from a set of trajectories.
#[derive(Debug)]
pub struct Sampler<'a> {
    data: &'a Dataset,
    trajectories: Vec<Range<usize>>,
    /// Cumulative lengths, for length-proportional choice.
    cumulative: Vec<usize>,
    spec: &'a SlotSpec,
    rewards: Option<&'a RewardTargets>,
}

/// Span after a reward window's start from which the reward network's step is drawn (the
/// reference trains it on 40-row windows).
const REWARD_NET_SPAN: usize = 40;

impl<'a> Sampler<'a> {
    /// A sampler over `trajectories` (row ranges of `data`). Reward tasks need `rewards`.
    pub fn new(
        data: &'a Dataset,
        trajectories: Vec<Range<usize>>,
        spec: &'a SlotSpec,
        rewards: Option<&'a RewardTargets>,
    ) -> Sampler<'a> {
        let mut total = 0;
        let cumulative = trajectories
            .iter()
            .map(|r| {
                total += r.len();
                total
            })
            .collect();
        Sampler {
            data,
            trajectories,
            cumulative,
            spec,
            rewards,
        }
    }

    /// The slot layout this sampler fills.
    pub fn spec(&self) -> &SlotSpec {
        self.spec
    }

    fn pick_trajectory(&self, rng: &mut ChaCha8Rng) -> Range<usize> {
        let total = *self.cumulative.last().expect("at least one trajectory");
        let x = rng.gen_range(0..total);
        let i = self.cumulative.partition_point(|&c| c <= x);
        self.trajectories[i].clone()
    }

    /// omega of a real row `row` in a window starting at `start` with hindsight goal row `goal`.
    fn target_into(&self, row: usize, start: usize, goal: usize, out: &mut [f32]) {
        match (self.spec.goal_dim, self.spec.variant) {
            (Some(g), _) => {
                out.copy_from_slice(&self.data.obs(goal)[..g]);
                self.spec.mask_goal(out);
            }
            (None, Conditioning::WaypointNet) => {
                let r = self.rewards.expect("reward targets for reward tasks");
                // The window start's [ARTG, CRTG] at every real row (the reference uses padded
                // row 0, zeros when a window is padded; we take the first real row).
                out.copy_from_slice(&[r.artg[start], r.crtg[start]]);
            }
            (None, Conditioning::ConstantArtg) => {
                out[0] = self.rewards.expect("reward targets").artg[row]
            }
            (None, _) => out[0] = self.rewards.expect("reward targets").crtg[row],
        }
    }

    /// A batch of `batch` policy windows of `context` slots.
    pub fn windows(&self, batch: usize, context: usize, rng: &mut ChaCha8Rng) -> WindowBatch {
        let (obs, act) = (self.data.obs_dim, self.data.act_dim);
        let (td, wd) = (self.spec.target_dim, self.spec.waypoint_dim);
        let manual = self.spec.variant == Conditioning::ManualWaypoints;
        let n = batch * context;
        let mut b = WindowBatch {
            batch,
            context,
            states: vec![0.0; n * obs],
            targets: vec![0.0; n * td],
            waypoints: if manual { vec![0.0; n * wd] } else { vec![] },
            actions: vec![0.0; n * act],
            mask: vec![0.0; n],
        };
        for w in 0..batch {
            let traj = self.pick_trajectory(rng);
            let (t1, t2) = (rng.gen_range(traj.clone()), rng.gen_range(traj.clone()));
            let (start, goal) = (t1.min(t2), t1.max(t2));
            let rows = (traj.end - start).min(context);
            let pad = context - rows;
            for j in 0..rows {
                let row = start + j;
                let slot = w * context + pad + j;
                b.states[slot * obs..(slot + 1) * obs].copy_from_slice(self.data.obs(row));
                b.actions[slot * act..(slot + 1) * act].copy_from_slice(self.data.action(row));
                self.target_into(row, start, goal, &mut b.targets[slot * td..(slot + 1) * td]);
                if manual {
                    let g = self
                        .spec
                        .goal_dim
                        .expect("manual waypoints are for goal tasks");
                    let (state, target) = (
                        &self.data.obs(row)[..g],
                        &b.targets[slot * td..(slot + 1) * td],
                    );
                    let mut phi = vec![0.0; wd];
                    manual_waypoint(&self.spec.manual_waypoints, state, target, &mut phi);
                    b.waypoints[slot * wd..(slot + 1) * wd].copy_from_slice(&phi);
                }
                b.mask[slot] = 1.0;
            }
        }
        b
    }

    /// A batch for the waypoint network: goal tasks pair (s_t, omega = s_g[..g]) with
    /// s_{min(t+K, end-1)}[..g] (the reference pairs the last rows of a trajectory with padding; we
    /// clamp at its last state instead), or with `LabelClamp::Goal` s_{min(t+K, g)}[..g]; reward
    /// tasks pair (s_t, [ARTG, CRTG] at a window start) with [ARTG_t, CRTG_t].
    pub fn waypoint_batch(
        &self,
        batch: usize,
        horizon: usize,
        clamp: LabelClamp,
        rng: &mut ChaCha8Rng,
    ) -> WaypointBatch {
        let obs = self.data.obs_dim;
        let mut b = WaypointBatch::default();
        for _ in 0..batch {
            let traj = self.pick_trajectory(rng);
            match self.spec.goal_dim {
                Some(g) => {
                    let (t1, t2) = (rng.gen_range(traj.clone()), rng.gen_range(traj.clone()));
                    let (t, goal) = (t1.min(t2), t1.max(t2));
                    b.states.extend_from_slice(self.data.obs(t));
                    b.targets.extend_from_slice(&self.data.obs(goal)[..g]);
                    let omega = b.targets.len() - g;
                    self.spec.mask_goal(&mut b.targets[omega..]);
                    let last = match clamp {
                        LabelClamp::TrajectoryEnd => traj.end - 1,
                        LabelClamp::Goal => goal,
                    };
                    b.labels
                        .extend_from_slice(&self.data.obs((t + horizon).min(last))[..g]);
                }
                None => {
                    let r = self.rewards.expect("reward targets for reward tasks");
                    let start = rng.gen_range(traj.clone());
                    let t = start + rng.gen_range(0..(traj.end - start).min(REWARD_NET_SPAN));
                    b.states
                        .extend_from_slice(&self.data.observations[t * obs..(t + 1) * obs]);
                    b.targets.extend_from_slice(&[r.artg[start], r.crtg[start]]);
                    b.labels.extend_from_slice(&[r.artg[t], r.crtg[t]]);
                }
            }
        }
        b
    }
}

/// Splits trajectory indices into (train, validation) by whole trajectories, seeded.
pub fn split_trajectories(
    n: usize,
    val_fraction: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<usize>, Vec<usize>) {
    use rand::seq::SliceRandom;
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(rng);
    let mut val = ((n as f64) * val_fraction).round() as usize;
    if val_fraction > 0.0 && n >= 2 {
        val = val.clamp(1, n - 1);
    }
    let train = idx.split_off(val.min(n));
    (train, idx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use datasets::task::Task;
    use datasets::{Format, Trajectories};
    use rand::SeedableRng;

    /// Trajectories of `lens` rows of `task` whose observation at a row is `obs(row, id)` and
    /// whose action is the row index.
    fn toy(task: &str, lens: &[usize], obs: impl Fn(usize, usize) -> Vec<f32>) -> Dataset {
        let mut d = Dataset {
            source: "toy".into(),
            format: Format::D4rl,
            task: Task::by_name(task).unwrap(),
            obs_dim: obs(0, 0).len(),
            act_dim: 1,
            observations: vec![],
            actions: vec![],
            rewards: vec![],
            terminals: vec![],
            timeouts: vec![],
            provenance: None,
            frame: None,
        };
        let mut row = 0;
        for (id, &l) in lens.iter().enumerate() {
            for j in 0..l {
                d.observations.extend_from_slice(&obs(row, id));
                d.actions.push(row as f32);
                d.rewards.push(0.0);
                d.terminals.push(false);
                d.timeouts.push(j + 1 == l);
                row += 1;
            }
        }
        d
    }

    /// Two trajectories of a 2-d "maze" whose observation is (row index, trajectory id).
    fn maze() -> Dataset {
        toy("pointmaze-umaze", &[3, 30], |row, id| {
            vec![row as f32, id as f32]
        })
    }

    #[test]
    fn windows_stay_inside_one_trajectory_with_left_padding_and_hindsight_goals() {
        let d = maze();
        let t = Trajectories::split(&d).unwrap();
        let spec = SlotSpec::new(&d.task, 2, Conditioning::WaypointNet, &[]).unwrap();
        let s = Sampler::new(&d, t.ranges.clone(), &spec, None);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let b = s.windows(200, 5, &mut rng);
        let mut short = 0;
        for w in 0..200 {
            let m = &b.mask[w * 5..w * 5 + 5];
            let real: Vec<usize> = (0..5).filter(|&j| m[j] == 1.0).collect();
            assert!(
                !real.is_empty() && real == ((5 - real.len())..5).collect::<Vec<_>>(),
                "left padding: {m:?}"
            );
            short += (real.len() < 5) as usize;
            let ids: Vec<f32> = real
                .iter()
                .map(|&j| b.states[(w * 5 + j) * 2 + 1])
                .collect();
            assert!(
                ids.windows(2).all(|p| p[0] == p[1]),
                "one trajectory per window"
            );
            let first_row = b.states[(w * 5 + real[0]) * 2];
            for &j in &real {
                let slot = w * 5 + j;
                assert_eq!(
                    b.actions[slot],
                    b.states[slot * 2],
                    "action of the same row"
                );
                assert!(
                    b.targets[slot * 2] >= first_row,
                    "goal is not before the window start"
                );
                assert_eq!(
                    b.targets[slot * 2 + 1],
                    ids[0],
                    "goal from the same trajectory"
                );
            }
            for j in 0..5 - real.len() {
                assert!(b.states[(w * 5 + j) * 2..(w * 5 + j) * 2 + 2]
                    .iter()
                    .all(|&x| x == 0.0));
            }
        }
        assert!(short > 0, "the 3-step trajectory gives padded windows");
    }

    #[test]
    fn goal_waypoint_labels_are_k_ahead_clamped_at_the_end() {
        let d = maze();
        let t = Trajectories::split(&d).unwrap();
        let spec = SlotSpec::new(&d.task, 2, Conditioning::WaypointNet, &[]).unwrap();
        let s = Sampler::new(&d, t.ranges.clone(), &spec, None);
        let b = s.waypoint_batch(
            500,
            4,
            LabelClamp::TrajectoryEnd,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        for i in 0..500 {
            let (row, id) = (b.states[2 * i] as usize, b.states[2 * i + 1]);
            let end = if id == 0.0 { 2 } else { 32 };
            assert_eq!(b.labels[2 * i] as usize, (row + 4).min(end));
            assert_eq!(b.labels[2 * i + 1], id);
        }
        // Clamped at the goal: never past the goal's own row (the maze's x is its row number).
        let b = s.waypoint_batch(500, 4, LabelClamp::Goal, &mut ChaCha8Rng::seed_from_u64(1));
        let mut short_of_k = 0;
        for i in 0..500 {
            let (row, goal) = (b.states[2 * i] as usize, b.targets[2 * i] as usize);
            assert_eq!(b.labels[2 * i] as usize, (row + 4).min(goal));
            short_of_k += usize::from(goal < row + 4);
        }
        assert!(
            short_of_k > 20,
            "goals within K of their state: {short_of_k}"
        );
    }

    #[test]
    fn validation_split_is_whole_trajectories_and_seeded() {
        let (tr, va) = split_trajectories(10, 0.2, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!((tr.len(), va.len()), (8, 2));
        assert!(va.iter().all(|v| !tr.contains(v)));
        let (tr2, _) = split_trajectories(10, 0.2, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(tr, tr2);
    }

    #[test]
    fn a_kitchen_goal_without_the_robot_is_zero_there_in_every_batch() {
        // Entry j of row r is 100 r + j + 1: never zero, and the row is readable from any entry.
        let d = toy("kitchen", &[40, 25], |row, _| {
            (0..60).map(|j| (100 * row + j + 1) as f32).collect()
        });
        let t = Trajectories::split(&d).unwrap();
        let policy = crate::config::embedded_policy(crate::config::GoalRobot::Zero);
        let spec = SlotSpec::for_policy(&d.task, 60, &policy).unwrap();
        let s = Sampler::new(&d, t.ranges.clone(), &spec, None);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let b = s.windows(50, 5, &mut rng);
        let goal_row = |omega: &[f32]| (omega[9] as usize - 10) / 100;
        for (slot, omega) in b.targets.chunks(60).enumerate() {
            if b.mask[slot] == 0.0 {
                continue;
            }
            assert!(
                omega[..9].iter().all(|&x| x == 0.0),
                "robot part: {omega:?}"
            );
            assert_eq!(
                omega[9..],
                d.obs(goal_row(omega))[9..],
                "the goal row's objects"
            );
        }
        let b = s.waypoint_batch(200, 30, LabelClamp::TrajectoryEnd, &mut rng);
        for (omega, label) in b.targets.chunks(60).zip(b.labels.chunks(60)) {
            assert!(
                omega[..9].iter().all(|&x| x == 0.0),
                "robot part: {omega:?}"
            );
            assert_eq!(omega[9..], d.obs(goal_row(omega))[9..]);
            assert!(
                label.iter().all(|&x| x != 0.0),
                "labels keep the whole state"
            );
        }
    }
}
