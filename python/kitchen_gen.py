"""Kitchen demonstrations made here: a scripted Franka in Gymnasium-Robotics' `FrankaKitchen-v1`
(the farm's evaluation env), in place of D4RL's human teleoperation, which no recipe re-creates.

  kitchen_gen.py --kind complete|partial|mixed --out FILE.hdf5 [--demos N] [--seed S]
                 [--action-noise 0.05] [--max-demo-steps 400]

The demonstrator: each step, the end-effector's target pose (position and orientation) becomes a
joint velocity by damped least squares on MuJoCo's site Jacobian, with a pull toward a rest
posture in the Jacobian's null space, joints at their limits taken out, and an integral term
against the sag under gravity; the action asks for twice that velocity (the env's position servo
covers about half of a step's commanded motion), plus N(0, `--action-noise`) per joint, clipped.
Each task is a closed-loop script of phases that end when the hand is within a tolerance of its
target (or a phase's step limit passes), relative to the task's sites read from the scene, each
jittered per demo (a few centimetres, a few degrees):
- microwave: grasp the door's vertical handle from the front, tilted down (the handle is at the
  arm's reach), and pull it along the door's arc about its hinge;
- kettle: grasp the handle bar from above, lift, carry it 0.33 m back onto the top-left burner
  (slowly: the kettle swings on the bar), set it down and let go;
- light switch: push the switch's lever toward -x with the closed fingers;
- slide cabinet: push the door's handle toward +x.
The kinds, after D4RL's kitchen datasets (Fu et al. 2020, appendix):
- `complete`: every demo does microwave, kettle, light switch, slide cabinet in that order
  (kitchen-complete's four tasks and order); a demo that misses one is discarded and another
  made, as D4RL's kitchen-complete holds only demos that did all four;
- `partial`: a quarter of the demos are `complete`'s, the rest do 2 or 3 of the four tasks in a
  random order;
- `mixed`: every demo does 2 or 3 of the four in a random order, none all four (the policy has to
  stitch them).
A demo ends when its tasks are done (plus a few steps), or after `--max-demo-steps`.

The file is D4RL's kitchen layout: observations (N, 60) = robot joint positions (9), object
positions (21), then the goal part (30: zeros but the four tasks' goal values), the env's own
noisy readings as the farm's kitchen env reads them; actions (N, 9); rewards = number of the four
tasks done so far; terminals on each demo's last step; timeouts all false; infos/tasks_done (the
step's count) and infos/qpos. The report gives the share of demos that did all their tasks, the
demos discarded, and per task how often it was done when attempted (discarded demos included).
Same seed, same file.
"""

import argparse
import json
import os
import sys
import time
import warnings

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np

import d4rl_write
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_GOALS, OBS_ELEMENT_INDICES

warnings.filterwarnings("ignore", module="gymnasium")
gym.register_envs(gymnasium_robotics)

TASKS = ("microwave", "kettle", "light switch", "slide cabinet")
# The Franka's joint positions (7 arm + 2 fingers) lead the state, and so a goal.
ROBOT_JOINTS = 9
# A rest posture that points the hand forward (+y) with the fingers along x.
REST = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.0])
LIMITS = np.array([[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -1.6573, -2.8973],
                   [2.8973, 1.7628, 2.8973, -0.4, 2.8973, 2.1127, 2.8973]])  # the arm's joint ranges
HINGE = np.array([-1.128, 0.455])  # the microwave door's hinge axis (x, y)
OPEN, CLOSE = 1.0, -1.0


def rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_x(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


class Arm:
    """Differential inverse kinematics of the Franka's `end_effector` site."""

    def __init__(self, env):
        self.model, self.data = env.unwrapped.robot_env.model, env.unwrapped.robot_env.data
        self.ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self.jac_pos, self.jac_rot = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        saved = self.data.qpos[:7].copy()
        self.data.qpos[:7] = REST
        mujoco.mj_forward(self.model, self.data)
        self.forward = self.pose()[1]  # hand pointing +y, fingers along x
        self.data.qpos[:7] = saved
        mujoco.mj_forward(self.model, self.data)
        # Fingers vertical: narrow across x, to pass between the light switch and the knobs.
        self.forward_upright = self.forward @ rot_z(np.pi / 2)
        self.down = np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]])  # pointing down, fingers along y
        self.integral = np.zeros(3)

    def pose(self):
        return self.data.site_xpos[self.ee].copy(), self.data.site_xmat[self.ee].reshape(3, 3).copy()

    def site(self, name):
        return self.data.site_xpos[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)].copy()

    def joint_velocity(self, target, rot, speed):
        pos, now = self.pose()
        err = target - pos
        # Only near the target: over a long move the integral would wind up and overshoot.
        self.integral = 0.9 * self.integral + (err if np.linalg.norm(err) < 0.05 else 0.0)
        v = 5.0 * err + 2.0 * self.integral
        dist = np.linalg.norm(err)
        # Far from the target, the speed that can still stop in time at 2 m/s^2.
        if dist > 0.03:
            v = v / np.linalg.norm(v) * max(np.linalg.norm(v), np.sqrt(4.0 * (dist - 0.03)))
        if np.linalg.norm(v) > speed:
            v *= speed / np.linalg.norm(v)
        r = rot @ now.T
        w = 1.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        # Turn no faster than 1.5 rad/s: a large turn at full rate pulls the hand off its line.
        if np.linalg.norm(w) > 1.5:
            w *= 1.5 / np.linalg.norm(w)
        mujoco.mj_jacSite(self.model, self.data, self.jac_pos, self.jac_rot, self.ee)
        full = np.vstack([self.jac_pos[:, :7], self.jac_rot[:, :7]])
        q = self.data.qpos[:7]
        free = np.ones(7, bool)
        # A joint at its limit that the solution drives further is taken out and the rest solve
        # again: the env clamps it anyway, and the hand would miss what that joint was to do.
        for _ in range(3):
            jac = full * free
            pinv = jac.T @ np.linalg.inv(jac @ jac.T + 0.05**2 * np.eye(6))
            dq = pinv @ np.concatenate([v, w]) + (np.eye(7) - pinv @ jac) @ (0.5 * (REST - q) * free)
            blocked = free & (((q < LIMITS[0] + 0.02) & (dq < 0)) | ((q > LIMITS[1] - 0.02) & (dq > 0)))
            if not blocked.any():
                break
            free &= ~blocked
        return dq * free

    def error(self, target):
        return float(np.linalg.norm(target - self.pose()[0]))

    def turn_error(self, rot):
        """The angle (rad) between the hand's orientation and `rot`."""
        r = rot @ self.pose()[1].T
        return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def reach(arm, target, rot, grip, tol=0.02, max_steps=30, min_steps=0, speed=1.0, turn_tol=0.15):
    """Phase: go to `target` (fixed) and stay until within `tol` (and `turn_tol` of `rot`)."""
    for n in range(max_steps):
        if n >= min_steps and arm.error(target) < tol and arm.turn_error(rot) < turn_tol:
            return
        yield target, rot, grip, speed


def hold(target, rot, grip, steps):
    for _ in range(steps):
        yield target, rot, grip, 0.6


def path(arm, point, grip, steps, tol=0.03, speed=0.6):
    """Phase: follow `point(s)` -> (target, rot) as s goes from 0 to 1 in `steps` steps, pausing
    while the hand is more than `tol` behind; then a few steps at the end (which may lie beyond
    where the object stops, such as a door at its limit)."""
    s, ds = 0.0, 1.0 / steps
    for _ in range(2 * steps):
        target, rot = point(s)
        if s >= 1.0:
            break
        if arm.error(target) < tol:
            s = min(1.0, s + ds)
        yield target, rot, grip, speed
    yield from hold(target, rot, grip, 3)


def microwave(arm, rng):
    tilt = rot_z(0.2 + rng.uniform(-0.05, 0.05)) @ rot_x(-0.5 + rng.uniform(-0.05, 0.05)) @ arm.forward
    handle = arm.site("microhandle_site") + rng.uniform(-0.005, 0.005, 3)
    approach = tilt[:, 2]
    handle = handle + 0.02 * approach  # the bar deep between the fingers, not at their tips
    # Over the kettle, not through it, when coming from the right.
    yield from reach(arm, np.array([-0.5, 0.25, 2.05]), tilt, OPEN, tol=0.1, max_steps=25)
    yield from reach(arm, handle - 0.12 * approach, tilt, OPEN, tol=0.03, max_steps=30)
    yield from reach(arm, handle, tilt, OPEN, tol=0.012, max_steps=15)
    yield from hold(handle, tilt, CLOSE, 4)
    angle = 0.8 + rng.uniform(-0.05, 0.05)
    arm_xy = handle[:2] - HINGE

    def arc(s):
        r = rot_z(-angle * s)
        return np.concatenate([HINGE + r[:2, :2] @ arm_xy, handle[2:]]), r @ tilt

    yield from path(arm, arc, CLOSE, 16, tol=0.08)
    end, rot = arc(1.0)
    yield from hold(end, rot, OPEN, 3)
    # Back toward the base: the pull ends with the arm stretched, near a singular posture.
    yield from reach(arm, np.array([-0.45, 0.05, 1.95]), rot, OPEN, tol=0.1, max_steps=8)


def kettle(arm, rng):
    bar = arm.site("kettle_site") + np.concatenate([rng.uniform(-0.01, 0.01, 2), [0.005]])
    lift = 0.10 + rng.uniform(-0.01, 0.02)
    above, carried = bar + [0, 0, lift], bar + [0.04, 0.33, lift] + rng.uniform(-0.01, 0.01, 3)
    # In front of the stove and high first: from the open microwave the direct line hits the door.
    yield from reach(arm, bar + [0, -0.15, 0.2], arm.down, OPEN, tol=0.08, max_steps=15)
    yield from reach(arm, above, arm.down, OPEN, tol=0.03, max_steps=20)
    yield from reach(arm, bar, arm.down, OPEN, tol=0.012, max_steps=15)
    yield from hold(bar, arm.down, CLOSE, 5)
    yield from reach(arm, above, arm.down, CLOSE, tol=0.03, max_steps=10)
    yield from path(arm, lambda s: (above + (carried - above) * s, arm.down), CLOSE, 22, tol=0.05, speed=0.3)
    set_down = carried - [0, 0, lift - 0.01]
    yield from reach(arm, set_down, arm.down, CLOSE, tol=0.03, max_steps=8)
    yield from hold(set_down, arm.down, OPEN, 3)
    # Up and forward, clear of the wall behind the burner before the hand turns.
    yield from reach(arm, set_down + [0, -0.15, 0.15], arm.down, OPEN, tol=0.05, max_steps=8)


def light_switch(arm, rng):
    lever = arm.site("light_site") + [0.008, -0.016, 0] + rng.uniform(-0.005, 0.005, 3)
    start = lever + [0.07, 0, 0]
    yield from reach(arm, start + [0.04, -0.12, 0], arm.forward_upright, CLOSE, tol=0.03, max_steps=25)
    yield from reach(arm, start, arm.forward_upright, CLOSE, tol=0.015, max_steps=15)
    end = lever + [-0.25 + rng.uniform(-0.03, 0.03), 0, 0]
    yield from path(arm, lambda s: (start + (end - start) * s, arm.forward_upright), CLOSE, 12)
    yield from reach(arm, end + [0, -0.12, 0], arm.forward_upright, CLOSE, max_steps=4)


def slide_cabinet(arm, rng):
    handle = arm.site("slide_site") + rng.uniform(-0.005, 0.005, 3)
    start = handle + [-0.07, 0, 0]
    yield from reach(arm, start + [-0.01, -0.10, 0], arm.forward, CLOSE, tol=0.03, max_steps=25)
    yield from reach(arm, start, arm.forward, CLOSE, tol=0.015, max_steps=15)
    end = handle + [0.3 + rng.uniform(-0.03, 0.03), 0, 0]
    yield from path(arm, lambda s: (start + (end - start) * s, arm.forward), CLOSE, 12)
    yield from reach(arm, end + [0, -0.12, 0], arm.forward, CLOSE, max_steps=4)


SCRIPTS = {"microwave": microwave, "kettle": kettle, "light switch": light_switch, "slide cabinet": slide_cabinet}


def make_env():
    return gym.make("FrankaKitchen-v1", tasks_to_complete=list(TASKS), terminate_on_tasks_completed=False,
                    max_episode_steps=10**6, disable_env_checker=True)


def demo(env, plan, seed, rng, action_noise, max_steps):
    """One demonstration of the tasks in `plan`: (observations, actions, tasks done per step,
    qpos, tasks of the plan that got done)."""
    obs, _ = env.reset(seed=seed)
    arm = Arm(env)
    rows = {"obs": [], "actions": [], "done": [], "qpos": []}
    done = []

    def phases():
        for task in plan:
            yield from SCRIPTS[task](arm, rng)
        hand = arm.pose()
        yield from hold(hand[0], hand[1], CLOSE, 3)

    for target, rot, grip, speed in phases():
        if len(rows["actions"]) >= max_steps:
            break
        action = np.zeros(9)
        # The action asks for twice the velocity (the env's 1 is 2 rad/s): its position servo
        # covers about half of a commanded step's motion.
        action[:7] = arm.joint_velocity(target, rot, speed) + rng.normal(0.0, action_noise, 7)
        action[7:] = grip
        action = np.clip(action, -1.0, 1.0)
        rows["obs"].append(obs["observation"])
        rows["qpos"].append(arm.data.qpos.copy())
        obs, _, _, _, info = env.step(action)
        done = list(info["episode_task_completions"])
        rows["actions"].append(action)
        rows["done"].append(len(done))
    return rows, [t for t in plan if t in done]


def plans(kind, demos, rng):
    """The task list of each demo."""
    out = []
    for i in range(demos):
        if kind == "complete" or (kind == "partial" and i % 4 == 0):
            out.append(list(TASKS))
        else:
            k = int(rng.integers(2, 4))
            out.append([TASKS[j] for j in rng.permutation(len(TASKS))[:k]])
    return out


def goal_part():
    """D4RL's goal part: zeros but the four tasks' entries (among the 30 positions) at their goals."""
    goal = np.zeros(30)
    for task in TASKS:
        goal[OBS_ELEMENT_INDICES[task]] = OBS_ELEMENT_GOALS[task]
    return goal


def d4rl_states(observations):
    """D4RL's 60-wide kitchen states, as the farm's kitchen env builds them, from the env's
    observations (n x 59): robot positions (0..9), object positions (18..39), the goal part."""
    observations = np.atleast_2d(observations)
    return np.hstack([observations[:, :ROBOT_JOINTS], observations[:, 18:39], np.tile(goal_part(), (len(observations), 1))])


def evaluation_goal(state, tasks=TASKS):
    """The farm's (and the reference's) kitchen goal: `state` (one, or rows of them) with the four
    tasks' entries at their goal values (only `tasks`' where given)."""
    goal = np.array(state, copy=True)
    for task in tasks:
        goal[..., OBS_ELEMENT_INDICES[task]] = OBS_ELEMENT_GOALS[task]
    return goal


def complete_demos(terminals, tasks_done):
    """(start, end) rows of each demo of a kitchen file that did all four tasks."""
    ends = np.flatnonzero(terminals)
    starts = np.r_[0, ends[:-1] + 1]
    return [(s, e) for s, e in zip(starts, ends) if tasks_done[e] >= len(TASKS)]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kind", required=True, choices=("complete", "partial", "mixed"))
    p.add_argument("--out", required=True)
    p.add_argument("--demos", type=int, default=None, help="default: 40 for complete, 400 otherwise")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--action-noise", type=float, default=0.05)
    p.add_argument("--max-demo-steps", type=int, default=400)
    a = p.parse_args()
    demos = a.demos if a.demos is not None else (40 if a.kind == "complete" else 400)
    if demos < 1:
        sys.exit(f"--demos {demos}: at least one demo")
    if not a.action_noise >= 0.0:
        sys.exit(f"--action-noise {a.action_noise}: expected a std of 0 or more")
    if a.max_demo_steps < 1:
        sys.exit(f"--max-demo-steps {a.max_demo_steps}: at least one step")
    rng = np.random.default_rng(a.seed)
    env = make_env()
    cols = {k: [] for k in ("observations", "actions", "rewards", "terminals", "timeouts", "infos/tasks_done", "infos/qpos")}
    attempted = {t: 0 for t in TASKS}
    achieved = {t: 0 for t in TASKS}
    all_done, discarded, started = 0, 0, time.time()
    episode = 0
    for plan in plans(a.kind, demos, rng):
        while True:
            rows, done = demo(env, plan, a.seed * 100_003 + episode, rng, a.action_noise, a.max_demo_steps)
            episode += 1
            for t in plan:
                attempted[t] += 1
                achieved[t] += t in done
            # D4RL's kitchen-complete holds only demos that did all four: a miss is done again.
            if a.kind != "complete" or len(done) == len(plan):
                break
            discarded += 1
            if discarded > 10 * demos:
                sys.exit(f"kitchen_gen.py: {discarded} demos missed a task; the demonstrator does not work here")
        n = len(rows["actions"])
        cols["observations"].append(d4rl_states(np.asarray(rows["obs"])))
        cols["actions"].append(np.asarray(rows["actions"]))
        tasks_done = np.asarray(rows["done"], float)
        cols["rewards"].append(tasks_done)
        cols["infos/tasks_done"].append(tasks_done)
        cols["terminals"].append(np.arange(n) == n - 1)
        cols["timeouts"].append(np.zeros(n, bool))
        cols["infos/qpos"].append(np.asarray(rows["qpos"]))
        all_done += len(done) == len(plan)
    columns = {k: np.concatenate(v) for k, v in cols.items()}
    steps = len(columns["actions"])
    summary = {
        "kind": a.kind, "demos": demos, "steps": steps, "seed": a.seed, "action_noise": a.action_noise,
        "demos_all_tasks_done": all_done / demos, "demos_discarded": discarded,
        "task_success_when_attempted": {t: (achieved[t] / attempted[t] if attempted[t] else None) for t in TASKS},
        "mean_demo_steps": steps / demos, "env_steps_per_s": steps / (time.time() - started),
    }
    d4rl_write.write(a.out, columns, {"wt_task": "kitchen", "wt_generator": dict(summary, generator="python/kitchen_gen.py",
                                                                           env_id="FrankaKitchen-v1", tasks=list(TASKS))})
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
