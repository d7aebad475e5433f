"""The maze family's grids (docs/method.md): built from data, validated, and searched by BFS.

A grid is a list of rows (top to bottom) of 0 (free) / 1 (wall), PointMaze's `maze_map` format.
The family's geometry comes from params.yaml's `env` section as data, never from constants here:
    grid_shape:   [7, 11]          rows, columns (outer walls included)
    wall_columns: [4, 7]           interior wall columns that split the rooms
    gate_rows:    [2, 4]           the rows of each wall column's gates (upper, lower)
    layouts:      {A: [1, 0, 1, 0], ...}  open gates (1 = open), wall column by wall column, each's
                                   gates in gate_rows order: (U1, L1, U2, L2)
    goal_cell:    [3, 9]           (row, col)
    start_column: 1                task starts: the interior cells of this column (rows 1-5), all free
    fins:         [[3, 3], ...]    room cells walled in every maze (between a wall column's gates)
Everything inside the outer walls that is not on a wall column is a room cell (rows 1-5, columns 1-3,
5-6, 8-9 for the default), so the rooms need no keys of their own.
"""
from collections import deque

import numpy as np

NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1))   # up, down, left, right: also the BFS tie-break order


def check_gates(gates, wall_columns, gate_rows):
    """The gate tuple as a tuple of ints; ValueError unless it has one 0/1 per (wall column, gate row)."""
    gates = tuple(gates)
    n = len(wall_columns) * len(gate_rows)
    if len(gates) != n:
        raise ValueError(f"gate tuple {gates} has {len(gates)} entries; expected {n} "
                         f"({len(gate_rows)} gates in each of the wall columns {list(wall_columns)})")
    if any(isinstance(g, str) or g not in (0, 1) for g in gates):
        raise ValueError(f"gate tuple {gates}: every entry must be 0 (shut) or 1 (open)")
    return tuple(int(g) for g in gates)


def check_geometry(shape, wall_columns, gate_rows):
    """ValueError unless every wall column and gate row is strictly inside the outer walls."""
    rows, cols = shape
    if rows < 3 or cols < 3:
        raise ValueError(f"grid_shape {list(shape)}: needs at least 3 x 3 cells (walls + a free cell)")
    for c in wall_columns:
        if not 0 < c < cols - 1:
            raise ValueError(f"wall column {c} is not inside the outer walls (columns 1..{cols - 2})")
    for r in gate_rows:
        if not 0 < r < rows - 1:
            raise ValueError(f"gate row {r} is not inside the outer walls (rows 1..{rows - 2})")


def check_fins(fins, shape, wall_columns):
    """ValueError unless every fin is a room cell: inside the outer walls and off the wall columns."""
    rows, cols = shape
    for r, c in fins:
        if not (0 < r < rows - 1 and 0 < c < cols - 1) or c in wall_columns:
            raise ValueError(f"fin ({r}, {c}) is not a room cell (inside the outer walls, off the wall columns "
                             f"{list(wall_columns)})")


def build_grid(gates, shape, wall_columns, gate_rows, fins=()):
    """The maze's grid: outer walls, full wall columns, the gates of `gates` opened in them, and fins."""
    check_geometry(shape, wall_columns, gate_rows)
    check_fins(fins, shape, wall_columns)
    gates = check_gates(gates, wall_columns, gate_rows)
    rows, cols = shape
    grid = np.ones((rows, cols), dtype=int)
    grid[1:-1, 1:-1] = 0
    grid[:, list(wall_columns)] = 1
    for k, (c, r) in enumerate((c, r) for c in wall_columns for r in gate_rows):
        grid[r, c] = 1 - gates[k]
    for r, c in fins:
        grid[r, c] = 1
    return grid.tolist()


def gate_cells(wall_columns, gate_rows):
    """The (row, col) of every gate, in gate-tuple order."""
    return [(r, c) for c in wall_columns for r in gate_rows]


def check_gate_cell(cell, wall_columns, gate_rows):
    """ValueError unless `cell` is one of the gates (a cell of a wall column at a gate row)."""
    r, c = cell
    if c not in wall_columns:
        raise ValueError(f"gate cell {tuple(cell)} is not in a wall column {list(wall_columns)}")
    if r not in gate_rows:
        raise ValueError(f"gate cell {tuple(cell)} is not at a gate row {list(gate_rows)}")


def check_free(grid, cell, what):
    """ValueError unless `cell` is inside the grid and free; `what` names it in the message."""
    r, c = cell
    if not (0 <= r < len(grid) and 0 <= c < len(grid[0])):
        raise ValueError(f"{what} {tuple(cell)} is outside the {len(grid)} x {len(grid[0])} grid")
    if grid[r][c] != 0:
        raise ValueError(f"{what} {tuple(cell)} is a wall cell")
    return int(r), int(c)


def free_cells(grid):
    """Every free (row, col), row-major: a fixed order, so a seed draws the same cell every time."""
    return [(r, c) for r, row in enumerate(grid) for c, v in enumerate(row) if v == 0]


def start_cells(grid, column):
    """The task starts: every interior cell of `column`, top to bottom; ValueError if one is a wall."""
    return [check_free(grid, (r, column), "start cell") for r in range(1, len(grid) - 1)]


def common_free_cells(grids):
    """Cells free in every grid (the rooms of the family): probe starts identical across mazes."""
    sets = [set(free_cells(g)) for g in grids]
    return sorted(set.intersection(*sets))


def beside_walls(cells, wall_columns):
    """The cells of `cells` in a column next to a wall column: where a push meets a gate."""
    return [(r, c) for r, c in cells if any(abs(c - w) == 1 for w in wall_columns)]


def bfs_distance(grid, goal):
    """Shortest 4-connected path length (cells) from every cell to `goal`; inf for walls / unreachable."""
    goal = check_free(grid, goal, "goal cell")
    dist = np.full((len(grid), len(grid[0])), np.inf)
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for dr, dc in NEIGHBOURS:
            n = (r + dr, c + dc)
            if 0 <= n[0] < dist.shape[0] and 0 <= n[1] < dist.shape[1] and grid[n[0]][n[1]] == 0 \
                    and dist[n] == np.inf:
                dist[n] = dist[r, c] + 1
                queue.append(n)
    return dist


def next_cell(dist, cell):
    """The neighbour of `cell` one step closer to the goal (ties: up, down, left, right).

    Works from any cell, also one that is a wall or cut off in this grid (an expert driven into
    another maze): it then heads for the reachable neighbour nearest the goal. The goal cell and a
    cell with no reachable neighbour return themselves (hold).
    """
    r, c = cell
    if dist[r, c] == 0:
        return (r, c)
    best, best_d = (r, c), dist[r, c]
    for dr, dc in NEIGHBOURS:
        n = (r + dr, c + dc)
        if 0 <= n[0] < dist.shape[0] and 0 <= n[1] < dist.shape[1] and dist[n] < best_d:
            best, best_d = n, dist[n]
    return best


def path_to_goal(dist, cell, max_len=1000):
    """The cells from `cell` to the goal following next_cell (for tests and plots)."""
    path = [tuple(cell)]
    while dist[path[-1]] > 0 and len(path) < max_len:
        n = next_cell(dist, path[-1])
        if n == path[-1]:
            break
        path.append(n)
    return path


def family_grids(env_cfg):
    """{maze name: grid} of every layout in env_cfg.layouts."""
    return {name: maze_grid(name, env_cfg) for name in env_cfg.layouts}


def maze_grid(task, env_cfg):
    """The grid of maze `task` (a name in env_cfg.layouts), with the goal and start column checked."""
    if task not in env_cfg.layouts:
        raise ValueError(f"unknown maze {task!r}; expected one of {sorted(env_cfg.layouts)}")
    grid = build_grid(env_cfg.layouts[task], env_cfg.grid_shape, env_cfg.wall_columns, env_cfg.gate_rows,
                      env_cfg.fins)
    check_free(grid, env_cfg.goal_cell, "goal cell")
    start_cells(grid, env_cfg.start_column)
    check_connected(grid, env_cfg.goal_cell, task)
    return grid


def check_connected(grid, goal, task):
    """ValueError unless the goal is reachable from every free cell (demos start in every one)."""
    dist = bfs_distance(grid, tuple(goal))
    cut = [cell for cell in free_cells(grid) if np.isinf(dist[cell])]
    if cut:
        raise ValueError(f"maze {task}: no way to the goal from cells {cut} (check fins and gates)")
