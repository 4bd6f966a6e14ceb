//! D4RL's ant-maze frame on gymnasium's ant: the reflection and shift between the two worlds
//! (see the module docs of [`super`]), for states, actions and xy positions.

use tasks::ANT_MAZE_CELL;

use crate::maze::Maze;

/// Ant positions: free joint (xyz + quaternion wxyz) and 8 hinges.
pub(super) const ANT_QPOS: usize = 15;
/// Ant velocities: free joint (linear + angular) and 8 hinges.
pub(super) const ANT_QVEL: usize = 14;

/// Gymnasium's ant state (29) in D4RL's frame: reflected in y and shifted by `offset`.
///
/// Reflecting the world in y maps a rotation of quaternion (w, x, y, z) to (w, -x, y, -z) and an
/// angular velocity (wx, wy, wz) to (-wx, wy, -wz). The legs sit at (±0.2, ±0.2): front-left
/// (hip_1, ankle_1) swaps with back-right (hip_4, ankle_4) and front-right (hip_2, ankle_2) with
/// back-left (hip_3, ankle_3). Hips turn about z, so their angles change sign; each ankle's axis
/// maps onto minus its partner's, so ankle angles keep their sign (their ranges agree: 30..70 for
/// 1 and 4, -70..-30 for 2 and 3). The map is its own inverse apart from the shift.
pub(super) fn mirror_ant_state(s: &mut [f64], offset: [f64; 2]) {
    let g = s.to_vec();
    s[0] = g[0] + offset[0];
    s[1] = offset[1] - g[1];
    // qpos: [x, y, z, qw, qx, qy, qz, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3, hip_4, ankle_4]
    s[4] = -g[4];
    s[6] = -g[6];
    // qvel: [vx, vy, vz, wx, wy, wz, the 8 joint velocities], from index ANT_QPOS.
    let v = ANT_QPOS;
    s[v + 1] = -g[v + 1];
    s[v + 3] = -g[v + 3];
    s[v + 5] = -g[v + 5];
    for (joints, len) in [(7, ANT_QPOS), (v + 6, ANT_QPOS + ANT_QVEL)] {
        // Leg k (0..4) takes leg 3 - k's hip (negated) and ankle.
        for k in 0..4 {
            s[joints + 2 * k] = -g[len - 2 - 2 * k];
            s[joints + 2 * k + 1] = g[len - 1 - 2 * k];
        }
    }
}

/// A D4RL-frame ant action for gymnasium's env. Actuators are ordered hip_4, ankle_4, hip_1,
/// ankle_1, hip_2, ankle_2, hip_3, ankle_3 (both ant.xml files); legs swap and hips negate as in
/// [`mirror_ant_state`].
pub(super) fn mirror_ant_action(a: &[f32]) -> Vec<f32> {
    vec![-a[2], a[3], -a[0], a[1], -a[6], a[7], -a[4], a[5]]
}

/// Where D4RL puts gymnasium's origin for an ant maze: D4RL's cell (r, c) is at (4c - 4, 4r - 4),
/// gymnasium's at (4(c + 0.5) - 2W, 2H - 4(r + 0.5)), so x shifts and y reflects and shifts.
pub(super) fn d4rl_offset(maze: &Maze) -> [f64; 2] {
    [
        ANT_MAZE_CELL * (maze.cols() as f64 / 2.0 - 1.5),
        ANT_MAZE_CELL * (maze.rows() as f64 / 2.0 - 1.5),
    ]
}

/// An xy position of gymnasium's in the task's frame.
pub(super) fn to_frame_xy(xy: &[f64], d4rl_offset: Option<[f64; 2]>) -> Vec<f64> {
    match d4rl_offset {
        Some([ox, oy]) => vec![xy[0] + ox, oy - xy[1]],
        None => xy.to_vec(),
    }
}
