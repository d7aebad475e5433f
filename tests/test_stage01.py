"""Stage 01 on the smoke profile: the shared demo format, the summary, skip on rerun, --force."""
import json
import shutil

import numpy as np
import pandas as pd

from mprrl import config
from mprrl.infra.artifacts import load_npz
from mprrl.domains.peg.shapes import SHAPES
from conftest import run_stage

SMOKE = config.load("smoke")
KEYS = {"obs": (np.float32, 19), "next_obs": (np.float32, 19), "actions": (np.float32, 8),
        "rewards": (np.float32, None), "episode": (np.int32, None), "step": (np.int32, None)}


def test_demo_files_have_the_shared_format(smoke_chain):
    demos = smoke_chain.upto(1) / "demos"
    for shape in SHAPES:
        with np.load(demos / f"{shape}.npz") as f:
            d = {k: f[k] for k in f.files}
        n_ep = SMOKE.demos.per_task
        assert d["lengths"].dtype == np.int32 and d["lengths"].shape == (n_ep,)
        assert d["success"].dtype == bool and d["success"].all()
        assert d["seeds"].dtype == np.int64 and len(set(d["seeds"].tolist())) == n_ep
        N = int(d["lengths"].sum())
        for key, (dtype, width) in KEYS.items():
            assert d[key].dtype == dtype, key
            assert d[key].shape == ((N, width) if width else (N,)), key
        assert np.all(np.abs(d["actions"]) <= 1)
        assert np.all(d["lengths"] <= SMOKE.env.episode_steps)
        np.testing.assert_array_equal(d["episode"], np.repeat(np.arange(n_ep), d["lengths"]))
        np.testing.assert_array_equal(d["step"], np.concatenate([np.arange(n) for n in d["lengths"]]))
        same_ep = d["episode"][1:] == d["episode"][:-1]
        np.testing.assert_array_equal(d["obs"][1:][same_ep], d["next_obs"][:-1][same_ep])
        # the last transition of each episode is the success: depth >= success_depth, bonus paid
        last = np.cumsum(d["lengths"]) - 1
        assert np.all(-d["next_obs"][last, 16] >= SMOKE.env.success_depth - 1e-6)
        assert np.all(d["rewards"][last] > SMOKE.env.success_bonus - 1.0)
        assert (demos / f"{shape}.png").stat().st_size > 1000
    table = pd.read_csv(demos / "summary.csv")
    assert list(table.columns) == ["task", "kind", "demos", "attempts", "failed", "success_rate",
                                   "mean_length", "max_length"]
    assert list(table["task"]) == [s for s in SHAPES for _ in range(2)]
    expert, probe = table[table.kind == "demos"], table[table.kind == "probe"]
    assert np.all(expert["demos"] == SMOKE.demos.per_task)
    assert np.all(expert["attempts"] == expert["demos"] + expert["failed"])
    assert np.all(probe["demos"] == SMOKE.demos.probe_episodes) and np.all(probe["attempts"] == probe["demos"])
    # the probe's episodes start from the same reset seeds in every shape's env, and all are kept
    probe_seeds = [load_npz(demos / f"probe_{s}.npz")["seeds"].tolist() for s in SHAPES]
    assert all(seeds == probe_seeds[0] for seeds in probe_seeds) and len(probe_seeds[0]) == SMOKE.demos.probe_episodes
    assert (demos / "config.yaml").exists()
    assert not list(demos.glob("*.tmp")) and not list(demos.glob(".*.tmp"))


def test_rerun_skips_complete_shapes_and_force_recollects(smoke_chain, tmp_path):
    src = smoke_chain.upto(1) / "demos"
    shutil.copytree(src, tmp_path / "demos")
    args = ["--profile", "smoke", f"artifacts_dir={tmp_path}"]
    before = {s: (tmp_path / "demos" / f"{s}.npz").stat().st_mtime_ns for s in SHAPES}
    out = run_stage("01_collect_demos.py", *args).stdout
    assert all(f"[{s}] complete, skipped" in out for s in SHAPES)
    assert before == {s: (tmp_path / "demos" / f"{s}.npz").stat().st_mtime_ns for s in SHAPES}
    out = run_stage("01_collect_demos.py", *args, "--force", "--task", "square").stdout
    after = {s: (tmp_path / "demos" / f"{s}.npz").stat().st_mtime_ns for s in SHAPES}
    assert "[square] complete, skipped" not in out and f"[square] {SMOKE.demos.per_task} demos kept of" in out
    assert all(after[s] == before[s] for s in SHAPES if s != "square")
    # same seed, same demos: the recollected file is identical to the first one (and, being byte
    # for byte the same, it is not rewritten, so make sees nothing new downstream)
    assert after["square"] == before["square"]
    with np.load(src / "square.npz") as a, np.load(tmp_path / "demos" / "square.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    # a changed setting makes a shape stale (no skip)
    out = run_stage("01_collect_demos.py", *args, "demos.action_noise=0.05", "--task", "circle").stdout
    assert "[circle] complete, skipped" not in out
    assert json.loads((tmp_path / "demos" / "circle.json").read_text())["settings"]["demos"]["action_noise"] == 0.05


def test_failing_expert_leaves_no_demo_file(tmp_path):
    """If too few demos succeed, the stage fails loudly and writes neither the npz nor the summary."""
    proc = run_stage("01_collect_demos.py", f"artifacts_dir={tmp_path}", "env.episode_steps=3",
                     "--profile", "smoke", "--task", "triangle", check=False)
    assert proc.returncode == 1 and "only 0 of" in proc.stderr
    assert not (tmp_path / "demos" / "triangle.npz").exists()
    assert not (tmp_path / "demos" / "summary.csv").exists()


def test_bad_override_exits_2_and_writes_nothing(tmp_path):
    proc = run_stage("01_collect_demos.py", "--profile", "smoke", f"artifacts_dir={tmp_path / 'a'}",
                     "demos.per_task=0", check=False)
    assert proc.returncode == 2 and "demos.per_task" in proc.stderr
    assert not (tmp_path / "a").exists()
