"""The maze family (SPEC section 10): layouts, BFS, PointMaze walls and gates, the env, expert and probe."""
import types

import gymnasium as gym
import numpy as np
import pytest

from mprrl.domains.maze import layouts
from mprrl.domains.maze import expert as ex
from mprrl import config
from mprrl.domains.maze.env import ENV_ID, MazeEnv, maze_ids, register_envs

MAZES = ("A", "B", "C", "T")


MAZE = config.load(overrides=["domain=maze"])   # params.yaml's maze section


def cfg(**overrides):
    return types.SimpleNamespace(**{**MAZE.env.to_dict(), **overrides})


DEMOS = types.SimpleNamespace(**MAZE.demos.to_dict())


def grid_of(name):
    c = cfg()
    return layouts.build_grid(c.layouts[name], c.grid_shape, c.wall_columns, c.gate_rows)


# ---- layouts ----
def test_grid_geometry():
    g = np.array(grid_of("T"))                      # T = (1, 0, 0, 1): U1 and L2 open
    assert g.shape == (7, 11)
    assert g[0].all() and g[-1].all() and g[:, 0].all() and g[:, -1].all()
    assert (g[1:6, [1, 2, 3, 5, 6, 8, 9]] == 0).all()
    assert [g[2, 4], g[4, 4], g[2, 7], g[4, 7]] == [0, 1, 1, 0]
    assert g[[1, 3, 5]][:, [4, 7]].all()
    assert len(layouts.free_cells(g.tolist())) == 35 + 2


def test_validation_errors():
    c = cfg()
    with pytest.raises(ValueError, match="has 3 entries; expected 4"):
        layouts.check_gates([1, 0, 1], c.wall_columns, c.gate_rows)
    for bad in ([1, 0, 2, 0], [1, 0, 0.5, 0], ["1", 0, 1, 0]):
        with pytest.raises(ValueError, match="0 \\(shut\\) or 1"):
            layouts.check_gates(bad, c.wall_columns, c.gate_rows)
    with pytest.raises(ValueError, match="not in a wall column"):
        layouts.check_gate_cell((2, 5), c.wall_columns, c.gate_rows)
    with pytest.raises(ValueError, match="not at a gate row"):
        layouts.check_gate_cell((3, 4), c.wall_columns, c.gate_rows)
    with pytest.raises(ValueError, match="wall column 10 is not inside"):
        layouts.build_grid([1, 0, 1, 0], c.grid_shape, [4, 10], c.gate_rows)
    with pytest.raises(ValueError, match="goal cell \\(3, 4\\) is a wall"):
        MazeEnv("A", cfg(goal_cell=[3, 4]))
    with pytest.raises(ValueError, match="start cell \\(1, 4\\) is a wall"):
        MazeEnv("A", cfg(start_column=4))
    with pytest.raises(ValueError, match="unknown maze"):
        MazeEnv("Z", c)
    with pytest.raises(ValueError, match="reset cell \\(3, 4\\) is a wall"):
        MazeEnv("A", c).reset(seed=0, options={"reset_cell": (3, 4)})
    with pytest.raises(ValueError, match="fin \\(2, 4\\) is not a room cell"):
        MazeEnv("A", cfg(fins=[[2, 4]]))
    with pytest.raises(ValueError, match="no way to the goal from cells \\[\\(1, 9\\)\\]"):
        MazeEnv("A", cfg(fins=[[1, 8], [2, 9]]))


def test_fins_are_walls_in_every_maze():
    c = cfg()
    for name in MAZES:
        grid = MazeEnv(name, c).grid
        assert all(grid[r][col] == 1 for r, col in c.fins)
        assert sum(map(sum, grid)) == sum(map(sum, grid_of(name))) + len(c.fins)   # nothing else walled


def test_bfs_hand_checked():
    dist_a, dist_b = (layouts.bfs_distance(grid_of(m), (3, 9)) for m in "AB")
    # A from (3, 1): 4 cells to gate (2, 4), 3 to gate (2, 7), 3 to the goal
    assert dist_a[3, 1] == 10 and dist_a[3, 9] == 0 and np.isinf(dist_a[4, 4]) and np.isinf(dist_a[0, 0])
    assert layouts.next_cell(dist_a, (3, 1)) == (2, 1)      # tie (2, 1) / (3, 2): up first
    assert layouts.next_cell(dist_b, (3, 1)) == (4, 1)      # B goes through the lower gates
    assert layouts.next_cell(dist_a, (2, 7)) == (2, 8)
    assert layouts.next_cell(dist_a, (4, 7)) == (4, 8)      # a wall in A (T's gate): nearest way on
    assert layouts.next_cell(dist_a, (3, 9)) == (3, 9)
    assert layouts.path_to_goal(dist_a, (5, 5)) == [(5, 5), (4, 5), (3, 5), (2, 5), (2, 6), (2, 7), (2, 8),
                                                    (3, 8), (3, 9)]


def test_start_sets():
    c = cfg()
    task = MazeEnv("T", c).start_cells
    assert task == [(r, 1) for r in range(1, 6)]
    probe = MazeEnv("T", c, starts="probe").start_cells
    fins = {tuple(f) for f in c.fins}
    assert probe == [(r, c) for r in range(1, 6) for c in (3, 5, 6, 8) if (r, c) not in fins]  # beside a wall
    assert probe == MazeEnv("A", c, starts="probe").start_cells
    demos = MazeEnv("T", c, starts="demos").start_cells
    assert len(demos) == 36 - len(fins) and (2, 4) in demos and (4, 4) not in demos and not fins & set(demos)


# ---- PointMaze physics: walls block, gates pass ----
@pytest.mark.parametrize("maze", MAZES)
def test_walls_block_and_gates_pass(maze):
    c = cfg()
    env = MazeEnv(maze, c)
    gates = layouts.gate_cells(c.wall_columns, c.gate_rows)
    for (r, col), is_open in zip(gates, c.layouts[maze]):
        env.reset(seed=1, options={"reset_cell": (r, col - 1)})
        cols = [env.step([1.0, 0.0])[4]["cell"][1] for _ in range(30)]
        if is_open:
            assert max(cols) > col, (maze, (r, col), cols)
        else:
            assert max(cols) == col - 1, (maze, (r, col), cols)


def test_steps_are_pointmaze_steps():
    """MazeEnv.step = action_repeat x PointEnv.step, bit for bit (without its redundant forward passes)."""
    c = cfg()
    env, twin = MazeEnv("T", c), MazeEnv("T", c)
    env.reset(seed=3), twin.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.uniform(-1.2, 1.2, 2)
        env.step(a)
        for _ in range(c.action_repeat):
            twin.pm.point_env.step(a)
        assert np.array_equal(env.data.qpos, twin.data.qpos) and np.array_equal(env.data.qvel, twin.data.qvel)


# ---- env API ----
def test_reward_termination_truncation_info():
    env = MazeEnv("A", cfg(episode_steps=5))
    obs, info = env.reset(seed=0, options={"reset_cell": (1, 1)})
    assert obs.dtype == np.float32 and obs.shape == (4,) and info["cell"] == (1, 1) and not info["success"]
    for t in range(5):
        obs, r, term, trunc, info = env.step(np.zeros(2))
        assert r == 0.0 and not term and trunc == (t == 4)
    assert isinstance(info["distance_to_goal"], float) and info["distance_to_goal"] > 7
    env = MazeEnv("A", cfg())
    obs, _ = env.reset(seed=0, options={"reset_cell": (2, 9)})
    agent = ex.MazeExpert(env, DEMOS)
    agent.reset(np.random.default_rng(0))
    for _ in range(50):
        obs, r, term, trunc, info = env.step(agent.act(obs))
        if term:
            break
    assert term and r == 1.0 and info["success"] and info["cell"] == (3, 9)
    assert info["distance_to_goal"] <= 0.45


def rollout(env, agent, seed, steps=None):
    obs, _ = env.reset(seed=seed)
    agent.reset(np.random.default_rng(seed))
    traj, acts = [obs], []
    for _ in range(steps or env.cfg.episode_steps):
        acts.append(agent.act(obs))
        obs, _, term, trunc, info = env.step(acts[-1])
        traj.append(obs)
        if term or trunc:
            break
    return np.array(traj), np.array(acts), info


def test_same_seed_same_trajectory():
    c = cfg()
    env = MazeEnv("C", c)
    a = rollout(env, ex.MazeExpert(env, DEMOS), seed=5)[0]
    b = rollout(env, ex.MazeExpert(env, DEMOS), seed=5)[0]
    other = MazeEnv("C", c)
    d = rollout(other, ex.MazeExpert(other, DEMOS), seed=5)[0]
    assert np.array_equal(a, b) and np.array_equal(a, d)
    assert not np.array_equal(a[0], rollout(env, ex.MazeExpert(env, DEMOS), seed=6)[0][0])


# ---- expert and probe ----
@pytest.mark.parametrize("maze", MAZES)
def test_expert_succeeds_from_task_starts(maze):
    env = MazeEnv(maze, cfg())
    for seed in range(4):
        traj, _, info = rollout(env, ex.MazeExpert(env, DEMOS), seed)
        assert info["success"], (maze, seed, info)


def test_expert_is_a_function_of_the_observation():
    env = MazeEnv("T", cfg())
    policy = ex.grid_policy(env.grid, env.cfg, DEMOS)
    obs = np.array([-4.1, 1.3, 0.4, -0.2], np.float32)
    assert np.array_equal(policy(obs), policy(obs.copy()))
    assert np.array_equal(policy(obs), ex.grid_policy(grid_of("T"), env.cfg, DEMOS)(obs))


def test_region_switch_solves_t_where_a_alone_stalls():
    env = MazeEnv("T", cfg())
    assert rollout(env, ex.switched_expert(env, "A", "B", 5, DEMOS), seed=0)[2]["success"]
    traj, _, info = rollout(env, ex.layout_expert(env, "A", DEMOS), seed=0)
    assert not info["success"] and info["cell"] == (2, 6)     # pushed into T's shut upper gate of column 7


def test_probe_commands_the_same_actions_in_every_maze():
    c = cfg()
    envs = [MazeEnv(m, c, starts="probe") for m in ("A", "T")]
    runs = [rollout(e, ex.MazeExpert(e, DEMOS, probe=True), seed=11, steps=120) for e in envs]
    n = min(len(runs[0][1]), len(runs[1][1]))
    assert n == c.probe_steps and np.array_equal(runs[0][1][:n], runs[1][1][:n])
    assert np.array_equal(runs[0][0][0], runs[1][0][0])        # the same start too


# ---- render and registration ----
def test_render_is_an_rgb_image():
    env = MazeEnv("B", cfg(), render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (7 * 32, 11 * 32, 3) and img.dtype == np.uint8
    u, v = env._pixel(env.data.qpos[:2], 32)
    assert tuple(img[int(v), int(u)]) == (40, 160, 60)


def test_gymnasium_ids():
    c = cfg()
    env = gym.make(maze_ids(c)["T"])            # registered at import, with params.yaml's maze section
    assert env.spec.max_episode_steps == MAZE.env.episode_steps
    assert env.unwrapped.cfg.action_repeat == MAZE.env.action_repeat
    register_envs(c)
    env = gym.make(maze_ids(c)["T"])
    assert env.spec.max_episode_steps == c.episode_steps and env.unwrapped.task == "T"
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs) and env.step(env.action_space.sample())[0].shape == (4,)
    assert gym.make(ENV_ID, task="A").unwrapped.task == "A"


# ---- where the dynamics differ: D's split (domain.py), by replaying (s, a) in each prior maze ----
def test_split_replays_each_transition_in_every_prior_maze():
    from mprrl.domains.maze import domain
    c = types.SimpleNamespace(env=cfg())
    priors = ["A", "B", "C"]                        # U1 (cell (2, 4)) open in A only
    at_u1 = [-1.65, 1.0, 2.0, 0.0]                  # 5 cm west of column 4's face, moving east in row 2
    free = [-4.0, 2.0, 0.0, 0.0]                    # the middle of cell (1, 1)
    obs, act = np.array([at_u1, free], np.float32), np.array([[1.0, 0.0], [0.3, -0.2]], np.float32)
    env = MazeEnv("A", c.env)
    env.reset(seed=0)
    nxt = np.array([env.step_from(o, a) for o, a in zip(obs, act)])
    env.data.qpos[:2], env.data.qvel[:2] = obs[0][:2], obs[0][2:]
    assert np.allclose(env.step(act[0])[0], nxt[0], atol=1e-5)     # replay = the env's own step
    classes = domain.dynamics_classes(c, priors, obs, act, nxt)
    assert classes.tolist() == [[0, 1, 1], [0, 0, 0]]
    mask, names = domain.split(c, priors, obs, act, nxt)
    assert mask.tolist() == [True, False] and names == ("differ", "alike")



# ---- the privileged oracle weights (mprrl_oracle_w): G4's room rule ----
@pytest.mark.parametrize("case, west, east", [("T", "A", "B"), ("C", "B", "A")])   # SPEC section 10's switches
def test_oracle_weights_follow_the_room_boundary(case, west, east):
    """One-hot on the prior whose maze has the target's west wall column while the ball is west of the middle
    room (column 5; its west face at x = 5 - 11/2 = -0.5 m), on the east one from there on, wherever y is; the
    cell the env itself (PointMaze) puts a position in decides the side."""
    from mprrl.domains.maze import domain
    c = types.SimpleNamespace(env=cfg(), cases=MAZE.cases)
    priors = list(MAZE.cases[case])
    weights_of = domain.oracle_weights(c, case)
    env = MazeEnv(case, c.env)
    for x in (-4.4, -1.6, -0.5 - 1e-4, -0.5 + 1e-4, 0.3, 3.9):
        for y in (-2.2, 0.0, 1.7):
            obs = np.array([x, y, 0.7, -0.3], np.float32)
            w = weights_of(obs)
            expected = west if x < -0.5 else east
            assert w.dtype == np.float32 and w.tolist() == [float(p == expected) for p in priors], (x, y)
            assert (env.cell_of(obs[:2])[1] < 5) == (x < -0.5)
    # the start states of the task: the west prior for the episode's first skill
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert weights_of(obs)[priors.index(west)] == 1.0
    # a case with no prior for one of the target's wall columns has no oracle rule
    no_switch = types.SimpleNamespace(env=cfg(), cases={"T": ["C", "B"]})  # neither has T's west gates (1, 0)
    assert domain.oracle_weights(no_switch, "T") is None
