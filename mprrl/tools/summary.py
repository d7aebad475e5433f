"""The block that ends `make all` and `make smoke`: each domain's results.md, how many of its gates hold,
and the wall time of the whole run.

  python -m mprrl.tools.summary --profile smoke --started 1766260000 [--domains peg maze] [key=value ...]
"""
import argparse
import time
from pathlib import Path

import pandas as pd

from mprrl import config

# Profiles whose gates are expected to fail, and why (the gates' thresholds are set for the default profile).
GATES_EXPECTED_TO_FAIL = {"smoke": "expected on the smoke profile's tiny data"}


def domain_lines(profile, overrides, domain):
    """One domain's lines: its results.md, and how many of its gates hold (or what is missing)."""
    cfg = config.load(profile, [*overrides, f"domain={domain}"])
    results, gates = Path(cfg.results_dir) / "results.md", Path(cfg.results_dir) / "gates.csv"
    if gates.exists():
        holds = pd.read_csv(gates)["holds"].astype(bool)
        gate_text = f"{holds.sum()} of {len(holds)} gates hold"
        if not holds.all() and profile in GATES_EXPECTED_TO_FAIL:
            gate_text += f" (the failures are {GATES_EXPECTED_TO_FAIL[profile]})"
        gate_text += f": {gates.with_suffix('.md')}"
    else:
        gate_text = f"no gates: {gates} missing (03b_check_gates.py makes it)"
    return [f"  {domain}: {results}" + ("" if results.exists() else " (missing: 05_eval_plots.py makes it)"),
            f"  {' ' * len(domain)}  {gate_text}"]


def wall_time(seconds):
    minutes, seconds = divmod(round(seconds), 60)
    return f"{minutes} min {seconds} s" if minutes else f"{seconds} s"


def summary(profile, domains, overrides=(), started=None):
    took = f" in {wall_time(time.time() - started)} (wall time)" if started is not None else ""
    lines = [f"==== profile {profile}: done{took}; results:"]
    for domain in domains:
        lines += domain_lines(profile, overrides, domain)
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", metavar="key=value", help="the run's dotted overrides")
    parser.add_argument("--profile", default="default")
    parser.add_argument("--domains", nargs="+", default=None, help="the domains run (default: the profile's)")
    parser.add_argument("--started", type=float, default=None, help="when the run started (seconds since the epoch)")
    args = parser.parse_intermixed_args()
    print(summary(args.profile, args.domains or config.profile_domains(args.profile), args.overrides, args.started))


if __name__ == "__main__":
    main()
