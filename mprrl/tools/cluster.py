"""Stage 04's runs as Ray tasks: `04_train_mprrl.py --launcher ray [--address ADDR]` (make rl RUNNER=ray).

One task per run (case, method, seed), one CPU each, in a fresh worker process. A task calls the stage's
own train_run, the code `make rl` runs, so a run's files are byte for byte those of `make rl`. Ray retries
a task whose worker or node dies (3 times, its default) and the run resumes from its checkpoint.pt; an
error of the run itself (a missing input, say) would fail again, so it is not retried but reported with
the command that reruns that run alone. Complete runs are skipped by fingerprint before anything is
submitted: submitting a finished grid again runs nothing.

Every node must see the kit (code and .venv) and artifacts_dir at the same paths (a shared filesystem).
Each run's output goes to artifacts_dir/logs/rl/<case>.<method>.seed<k>.log, one block per attempt.
"""
import contextlib
import importlib.util
import os
import shlex
import socket
import sys
import time
import traceback
from pathlib import Path

from tqdm import tqdm

from mprrl import config
from mprrl.infra import artifacts, numerics

STAGE = config.ROOT / "04_train_mprrl.py"


def load_stage():
    """The stage script as a module (its name starts with a digit, so `import` cannot load it)."""
    spec = importlib.util.spec_from_file_location("stage04", STAGE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_name(run):
    case, method, k = run
    return f"{case}/{method}/seed{k}"


def log_path(cfg, run):
    return Path(cfg.artifacts_dir) / "logs" / "rl" / (run_name(run).replace("/", ".") + ".log")


def is_complete(stage, cfg, run):
    """train_run's own skip test: complete with today's fingerprint in artifacts_dir or in the run store."""
    try:
        return stage.is_done(cfg, *run)
    except SystemExit:  # a missing input: the run's task reports it
        return False


# ---- the task: runs in a Ray worker ------------------------------------------------------------
def run_one(cfg, run, force, stop_after, cwd):
    """Train one run with the stage's train_run; its output is appended to the run's log."""
    os.chdir(cwd)  # a relative artifacts_dir is the driver's
    log = log_path(cfg, run)
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a", buffering=1) as f, contextlib.redirect_stdout(f), contextlib.redirect_stderr(f):
        start = f.tell()
        print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} {run_name(run)} on {socket.gethostname()}, "
              f"pid {os.getpid()}")
        try:
            import torch
            stage = load_stage()
            torch.set_num_threads(cfg.torch_threads)  # as the stage's main() does
            return stage.train_run(cfg, *run, force=force, stop_after=stop_after)
        except (Exception, SystemExit) as e:  # the stage exits on its own errors: report them as the run's
            if isinstance(e, SystemExit) and not isinstance(e.code, str):
                message = last_line(log, start)  # artifacts.fail printed "error: ..." before exiting
            else:
                message = str(e.code) if isinstance(e, SystemExit) else f"{type(e).__name__}: {e}"
            traceback.print_exc()
            raise RuntimeError(message) from None


def last_line(path, start):
    with open(path) as f:
        f.seek(start)
        lines = [line.strip() for line in f.read().splitlines() if line.strip()]
    return lines[-1] if lines else "(no output)"


# ---- the driver --------------------------------------------------------------------------------
def start_ray(address):
    """Connect to the cluster at `address` (or $RAY_ADDRESS); without one, start Ray on this machine
    with all its cores (Ray counts them)."""
    address = address or os.environ.get("RAY_ADDRESS")
    if not address:  # a private instance listens on loopback only, as Ray does on macOS and Windows
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # read when ray is imported, just below
    import ray
    if address:
        ray.init(address=address, log_to_driver=False, runtime_env={"env_vars": numerics.environment()})
    else:
        ray.init(address="local", include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": numerics.environment()})
    return ray


def cpus_in_use(ray):
    """Busy CPUs of the cluster, i.e. our running tasks (one CPU each) if nothing else runs there."""
    return int(ray.cluster_resources().get("CPU", 0) - ray.available_resources().get("CPU", 0))


def error_text(e):
    cause = getattr(e, "cause", None)  # a RayTaskError carries the run's own exception
    return str(cause) if cause is not None else str(e).strip().splitlines()[0]


def rerun_command(args, run):
    """The stage's command line that runs this one run alone, in this process."""
    case, method, k = run
    params = [] if Path(args.params) == config.PARAMS_PATH else ["--params", args.params]
    return shlex.join([as_typed(sys.executable), as_typed(STAGE), "--profile", args.profile, *params,
                       *args.overrides, "--case", case, "--method", method, "--seed", str(k)])


def as_typed(path):
    """`path` relative to the working directory when it lies inside it."""
    return os.path.relpath(path) if Path(os.path.abspath(path)).is_relative_to(Path.cwd()) else str(path)


def run_grid(cfg, runs, args):
    """Run `runs` as Ray tasks with one progress bar; print a summary and the failed runs. Exit code."""
    if importlib.util.find_spec("ray") is None:
        artifacts.fail("--launcher ray needs Ray: pip install -r requirements-cluster.txt (make rl RUNNER=ray does)")
    stage = load_stage()
    todo = runs if args.force else [r for r in runs if not is_complete(stage, cfg, r)]
    print(f"ray: {len(runs)} runs selected, {len(runs) - len(todo)} complete and up to date (skipped), "
          f"{len(todo)} to run")
    if not todo:
        return 0
    ray = start_ray(args.address)
    print(f"ray: {int(ray.cluster_resources().get('CPU', 0))} CPUs on {len(ray.nodes())} node(s); "
          f"each run's output in {log_path(cfg, todo[0]).parent}/", flush=True)
    task = ray.remote(num_cpus=1, max_calls=1)(run_one)  # max_calls=1: a fresh process per run, as under make
    pending = {}
    for run in todo:
        ref = task.options(name=run_name(run)).remote(cfg, run, args.force, args.stop_after_episodes, os.getcwd())
        pending[ref] = run
    failed, t0 = {}, time.perf_counter()
    bar = tqdm(total=len(todo), desc="runs", unit="run", dynamic_ncols=True, file=sys.stdout)
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=1.0)
        for ref in ready:
            run = pending.pop(ref)
            try:
                ray.get(ref)
            except Exception as e:  # a failed run does not stop the others
                failed[run] = error_text(e)
            bar.update(1)
        running = min(len(pending), cpus_in_use(ray))
        bar.set_postfix(done=bar.n - len(failed), failed=len(failed), running=running)
    bar.close()
    print(f"ray: {len(todo) - len(failed)} of {len(todo)} runs done, {len(failed)} failed, "
          f"in {time.perf_counter() - t0:.0f} s")
    for run, message in failed.items():
        print(f"FAILED {run_name(run)}: " + message.replace("\n", "\n    "))
        print(f"    log:   {log_path(cfg, run)}\n    rerun: {rerun_command(args, run)}")
    return 1 if failed else 0
