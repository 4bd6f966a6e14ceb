//! The PointMaze maps of gymnasium-robotics and D4RL's cell planner.
//!
//! The maps are `tasks::maze_map`'s (the report draws them too). Coordinates follow gymnasium-robotics with `maze_size_scaling = 1`: the centre of cell
//! (row r, col c) of an H x W map is `x = (c + 0.5) - W / 2`, `y = H / 2 - (r + 0.5)`.
//!
//! The planner is D4RL's (docs/references.md §2): tabular Q-iteration over cells, then a greedy
//! rollout from the start cell.

use std::collections::VecDeque;
use std::fmt;

/// A maze cell, (row, col) as in gymnasium-robotics' `reset_cell` / `goal_cell` options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    /// Row, 0 at the top (largest y).
    pub row: usize,
    /// Column, 0 at the left (smallest x).
    pub col: usize,
}

impl Cell {
    /// `Cell { row, col }`.
    pub const fn new(row: usize, col: usize) -> Cell {
        Cell { row, col }
    }
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", self.row, self.col)
    }
}

/// Q-iteration discount (D4RL `q_iteration(num_itrs=50, discount=0.99)`).
const GAMMA: f64 = 0.99;
/// Q-iteration sweeps. Values only reach cells this many moves from the target, which covers
/// every pair of the three mazes (the large maze's longest shortest path is far shorter).
const Q_ITERATIONS: usize = 50;

/// The five planner actions in D4RL's order; a move into a wall stays put. `Stay` comes first, so
/// at the target (where staying earns the reward forever) ties resolve to staying.
const MOVES: [(isize, isize); 5] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

/// One of the PointMaze maps.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Maze {
    name: &'static str,
    rows: usize,
    cols: usize,
    wall: Vec<bool>,
}

impl Maze {
    /// The names [`by_name`](Self::by_name) accepts.
    pub const NAMES: [&'static str; 3] = ["umaze", "medium", "large"];

    /// `umaze`, `medium` or `large`.
    pub fn by_name(name: &str) -> Option<Maze> {
        let (name, map) = tasks::maze_map(name)?;
        let wall = map
            .iter()
            .flat_map(|row| row.bytes().map(|b| b == b'1'))
            .collect();
        Some(Maze {
            name,
            rows: map.len(),
            cols: map[0].len(),
            wall,
        })
    }

    /// The name it was made from (`large`).
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// The gymnasium-robotics env id of this map's PointMaze, `PointMaze_Large-v3`: the
    /// registry's PointMaze task on this map (every map has one; a test checks).
    pub fn env_id(&self) -> &'static str {
        use tasks::Family;
        let on_this_map = |t: &&tasks::TaskSpec| {
            t.family == Family::PointMaze && t.maze.as_ref().is_some_and(|m| m.maze == self.name)
        };
        tasks::TaskSpec::all()
            .iter()
            .find(on_this_map)
            .map_or("", |t| t.env_id.as_str())
    }

    /// Rows (H).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns (W).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Inside the map and not a wall.
    pub fn is_free(&self, cell: Cell) -> bool {
        cell.row < self.rows && cell.col < self.cols && !self.wall[self.index(cell)]
    }

    /// Every free cell, row by row.
    pub fn free_cells(&self) -> Vec<Cell> {
        (0..self.rows)
            .flat_map(|row| (0..self.cols).map(move |col| Cell { row, col }))
            .filter(|&c| self.is_free(c))
            .collect()
    }

    /// The cell's centre in env coordinates, `[x, y]`.
    pub fn cell_center(&self, cell: Cell) -> [f64; 2] {
        [
            cell.col as f64 + 0.5 - self.cols as f64 / 2.0,
            self.rows as f64 / 2.0 - (cell.row as f64 + 0.5),
        ]
    }

    /// The cell containing `(x, y)` (gymnasium-robotics' `cell_xy_to_rowcol`), or `None` outside
    /// the map. It may be a wall.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<Cell> {
        let row = (self.rows as f64 / 2.0 - y).floor();
        let col = (x + self.cols as f64 / 2.0).floor();
        let inside =
            (0.0..self.rows as f64).contains(&row) && (0.0..self.cols as f64).contains(&col);
        inside.then_some(Cell {
            row: row as usize,
            col: col as usize,
        })
    }

    /// The free cell nearest to `(x, y)`: its own if free. The ball's centre stays out of walls,
    /// but a position read at contact can sit on the boundary, so callers that need a free cell
    /// use this.
    pub fn nearest_free_cell(&self, x: f64, y: f64) -> Cell {
        if let Some(c) = self.cell_of(x, y).filter(|&c| self.is_free(c)) {
            return c;
        }
        let dist2 = |c: Cell| {
            let [cx, cy] = self.cell_center(c);
            (cx - x).powi(2) + (cy - y).powi(2)
        };
        // Every map has free cells, so the minimum exists; the fallback only satisfies the type.
        self.free_cells()
            .into_iter()
            .min_by(|&a, &b| dist2(a).total_cmp(&dist2(b)))
            .unwrap_or(Cell::new(1, 1))
    }

    /// Moves between 4-connected free cells from `from` to `to`, or `None` if either is not free or
    /// they are not connected.
    pub fn bfs_distance(&self, from: Cell, to: Cell) -> Option<usize> {
        if !self.is_free(from) || !self.is_free(to) {
            return None;
        }
        self.distances_from(from)[self.index(to)]
    }

    /// BFS moves from `from` to every cell (`None`: wall or unreachable).
    pub fn distances_from(&self, from: Cell) -> Vec<Option<usize>> {
        let mut dist = vec![None; self.wall.len()];
        if !self.is_free(from) {
            return dist;
        }
        dist[self.index(from)] = Some(0);
        let mut queue = VecDeque::from([from]);
        while let Some(c) = queue.pop_front() {
            let d = dist[self.index(c)].unwrap_or(0);
            for &mv in &MOVES[1..] {
                let n = self.step(c, mv);
                if n != c && dist[self.index(n)].is_none() {
                    dist[self.index(n)] = Some(d + 1);
                    queue.push_back(n);
                }
            }
        }
        dist
    }

    /// D4RL's planner: Q-iteration towards `target`, then the greedy rollout from `start`.
    ///
    /// Returns the visited cells, `start` first and `target` last, or `None` if either cell is
    /// not free or the rollout does not reach the target (unconnected cells, or farther than
    /// [`Q_ITERATIONS`] moves).
    pub fn plan(&self, start: Cell, target: Cell) -> Option<Vec<Cell>> {
        if !self.is_free(start) || !self.is_free(target) {
            return None;
        }
        let q = self.q_iteration(target);
        let mut path = vec![start];
        let mut cell = start;
        // A shortest path visits each cell once, so more steps than cells means it went wrong.
        while cell != target && path.len() <= self.wall.len() {
            let qs = &q[self.index(cell)];
            // The first maximum, as numpy's argmax picks it.
            let best = (1..MOVES.len()).fold(0, |b, a| if qs[a] > qs[b] { a } else { b });
            let next = self.step(cell, MOVES[best]);
            if next == cell {
                return None;
            }
            path.push(next);
            cell = next;
        }
        (cell == target).then_some(path)
    }

    /// `Q[s][a] = r(s, a) + GAMMA * max_a' Q[s'][a']`, `r = 1` when `s' = move(s, a)` is the
    /// target; walls keep zero.
    fn q_iteration(&self, target: Cell) -> Vec<[f64; 5]> {
        let free = self.free_cells();
        let mut q = vec![[0.0; 5]; self.wall.len()];
        let mut value = vec![0.0; self.wall.len()];
        for _ in 0..Q_ITERATIONS {
            for &c in &free {
                let i = self.index(c);
                for (a, &mv) in MOVES.iter().enumerate() {
                    let next = self.step(c, mv);
                    let reward = if next == target { 1.0 } else { 0.0 };
                    q[i][a] = reward + GAMMA * value[self.index(next)];
                }
            }
            for &c in &free {
                let i = self.index(c);
                value[i] = q[i].iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
        }
        q
    }

    /// The cell one move away, or `cell` itself when that is a wall or off the map.
    fn step(&self, cell: Cell, (dr, dc): (isize, isize)) -> Cell {
        match (
            cell.row.checked_add_signed(dr),
            cell.col.checked_add_signed(dc),
        ) {
            (Some(row), Some(col)) if self.is_free(Cell { row, col }) => Cell { row, col },
            _ => cell,
        }
    }

    fn index(&self, cell: Cell) -> usize {
        cell.row * self.cols + cell.col
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn large() -> Maze {
        Maze::by_name("large").unwrap()
    }

    #[test]
    fn maps_match_gymnasium_robotics() {
        let u = Maze::by_name("umaze").unwrap();
        assert_eq!((u.rows(), u.cols(), u.free_cells().len()), (5, 5, 7));
        let m = Maze::by_name("medium").unwrap();
        assert_eq!((m.rows(), m.cols(), m.free_cells().len()), (8, 8, 26));
        let l = large();
        assert_eq!((l.rows(), l.cols(), l.free_cells().len()), (9, 12, 46));
        assert!(
            l.is_free(Cell::new(1, 1)) && l.is_free(Cell::new(7, 9)) && !l.is_free(Cell::new(1, 5))
        );
        assert!(Maze::by_name("huge").is_none());
        assert_eq!(l.env_id(), "PointMaze_Large-v3");
        assert_eq!(
            Maze::NAMES.map(|n| Maze::by_name(n).unwrap().env_id()),
            [
                "PointMaze_UMaze-v3",
                "PointMaze_Medium-v3",
                "PointMaze_Large-v3"
            ]
        );
        // Every registry maze cell is on its map and free.
        for t in tasks::TaskSpec::all() {
            if let Some(cells) = &t.maze {
                let maze = Maze::by_name(&cells.maze).unwrap();
                for [row, col] in [cells.start_cell, cells.goal_cell] {
                    assert!(
                        maze.is_free(Cell::new(row, col)),
                        "{}: cell ({row}, {col})",
                        t.name
                    );
                }
            }
        }
    }

    #[test]
    fn cell_center_and_cell_of_round_trip() {
        for maze in Maze::NAMES.map(|n| Maze::by_name(n).unwrap()) {
            for row in 0..maze.rows() {
                for col in 0..maze.cols() {
                    let c = Cell::new(row, col);
                    let [x, y] = maze.cell_center(c);
                    assert_eq!(maze.cell_of(x, y), Some(c));
                    assert_eq!(maze.cell_of(x + 0.49, y - 0.49), Some(c));
                }
            }
            assert_eq!(maze.cell_of(-(maze.cols() as f64) / 2.0 - 0.01, 0.0), None);
        }
        // gymnasium-robotics: cell (1, 1) of the large maze is at (-4.5, 3.0).
        assert_eq!(large().cell_center(Cell::new(1, 1)), [-4.5, 3.0]);
        assert_eq!(large().cell_center(Cell::new(7, 9)), [3.5, -3.0]);
    }

    fn assert_valid_path(maze: &Maze, path: &[Cell], from: Cell, to: Cell) {
        assert_eq!((path.first(), path.last()), (Some(&from), Some(&to)));
        assert_eq!(
            path.len(),
            maze.bfs_distance(from, to).unwrap() + 1,
            "{path:?}"
        );
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(maze.is_free(b));
            assert_eq!(
                a.row.abs_diff(b.row) + a.col.abs_diff(b.col),
                1,
                "{a} -> {b} is not one move"
            );
        }
    }

    #[test]
    fn planner_finds_shortest_path_in_large_maze() {
        let maze = large();
        let (from, to) = (Cell::new(1, 1), Cell::new(7, 9));
        let path = maze.plan(from, to).unwrap();
        assert_valid_path(&maze, &path, from, to);
    }

    #[test]
    fn planner_is_shortest_for_every_pair() {
        for maze in Maze::NAMES.map(|n| Maze::by_name(n).unwrap()) {
            let free = maze.free_cells();
            for &a in &free {
                for &b in &free {
                    let path = maze
                        .plan(a, b)
                        .unwrap_or_else(|| panic!("{} {a} -> {b}", maze.name()));
                    assert_valid_path(&maze, &path, a, b);
                }
            }
        }
    }

    #[test]
    fn planner_rejects_walls() {
        let maze = large();
        assert_eq!(maze.plan(Cell::new(0, 0), Cell::new(1, 1)), None);
        assert_eq!(maze.bfs_distance(Cell::new(1, 1), Cell::new(1, 5)), None);
        assert_eq!(maze.nearest_free_cell(0.0, 4.4), Cell::new(1, 6));
    }
}
