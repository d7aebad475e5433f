"""Golden digests: the smoke chain of both domains makes the same bytes as when the digests were taken.

A change that must not move a number (a refactor, a comment, a move between files) leaves every digest here as it
is: each task's demos, every tensor of every skill model and discriminator, and each RL run's progress.csv and
eval.csv, for every method of the smoke profile. The pinned CPU numerics make them the same on any CPU.

A change that moves numbers on purpose takes new digests, and says why in its commit:
    python tests/test_golden.py <peg smoke artifacts dir> <maze smoke artifacts dir>
(the dirs `make smoke` fills: artifacts_smoke/peg artifacts_smoke/maze).
"""
import hashlib
import json
import sys
from pathlib import Path

import pytest

from conftest import saved_tensors

GOLDEN = Path(__file__).with_name("golden_smoke.json")


def tensor_digest(path):
    """SHA-256 over a .pt file's tensors, by name: the numbers, not torch.save's container."""
    h = hashlib.sha256()
    for name, tensor in sorted(saved_tensors(path).items()):
        h.update(name.encode())
        h.update(str(tensor.dtype).encode())
        h.update(tensor.detach().contiguous().cpu().numpy().tobytes())
    return h.hexdigest()


def digests(art):
    """{relative path: digest} of what the smoke chain in `art` made that carries numbers."""
    art, out = Path(art), {}
    for path in sorted((art / "demos").glob("*.npz")):
        out[str(path.relative_to(art))] = hashlib.sha256(path.read_bytes()).hexdigest()
    for stage in ("skills", "discriminator"):
        for path in sorted((art / stage).glob("*/*.pt")):
            out[str(path.relative_to(art))] = tensor_digest(path)
    for path in sorted((art / "rl").glob("*/*/seed*/*.csv")):
        if path.name in ("progress.csv", "eval.csv"):
            out[str(path.relative_to(art))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def assert_golden(domain, art):
    expected = json.loads(GOLDEN.read_text())[domain]
    found = digests(art)
    assert found.keys() == expected.keys(), (sorted(set(expected) ^ set(found)))[:10]
    moved = sorted(k for k in expected if found[k] != expected[k])
    assert not moved, f"{len(moved)} of {len(expected)} artifacts of the {domain} smoke chain moved: {moved[:10]}"


def test_peg_smoke_chain_makes_the_golden_bytes(smoke_chain):
    assert_golden("peg", smoke_chain.upto(4))


def test_maze_smoke_chain_makes_the_golden_bytes(maze_smoke_chain):
    assert_golden("maze", maze_smoke_chain.upto(4))


def test_the_golden_file_covers_every_method_of_the_smoke_profile():
    from mprrl import config
    golden = json.loads(GOLDEN.read_text())
    for domain in ("peg", "maze"):
        cfg = config.load("smoke", [f"domain={domain}"])
        runs = {tuple(k.split("/")[1:3]) for k in golden[domain] if k.startswith("rl/")}
        assert runs == {(case, m) for case in cfg.cases for m in cfg.rl.methods}, domain


if __name__ == "__main__":
    peg, maze = sys.argv[1:3]
    GOLDEN.write_text(json.dumps({"peg": digests(peg), "maze": digests(maze)}, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")
