"""Configuration and artifact I/O: bad values fail fast and clearly, writes are atomic."""
import math
import os
from pathlib import Path

import pytest
import yaml

from conftest import store_record
from mprrl.domains import DOMAINS
from mprrl.methods import METHODS, RL_METHODS, alpha_bound
from mprrl.infra import artifacts, run_store
from mprrl.tools import cluster
from mprrl import config
from mprrl.infra import config as machinery
from mprrl.learners import weights
from conftest import ROOT, STAGES, run_stage


def test_default_and_smoke_profiles_resolve():
    default = config.load()
    smoke = config.load("smoke")
    assert default.profile == "default" and smoke.profile == "smoke"
    assert set(default) == set(smoke)  # a profile changes values, never the set of keys
    assert smoke.artifacts_dir != default.artifacts_dir  # smoke never overwrites a full run


def test_overrides_are_typed_and_win_over_profile():
    cfg = config.load("smoke", ["seed=7", "artifacts_dir=/tmp/x"])
    assert cfg.seed == 7 and isinstance(cfg.seed, int)
    assert cfg.artifacts_dir == "/tmp/x"
    assert config.load(overrides={"seed": 9}).seed == 9


@pytest.mark.parametrize("override, message", [
    ("seed=-1", "seed: must be in"),
    ("seed=abc", "seed: expected an integer"),
    ("seed=1.5", "seed: expected an integer"),
    ("no_such_key=1", "unknown key 'no_such_key'"),
    ("rl.no_such_key=1", "unknown key 'rl.no_such_key'"),
    ("artifacts_dir=", "artifacts_dir: expected a non-empty string"),
    ("cases.hexagon=[hexagon, square]", "cannot be one of its priors"),
    ("seed", "not of the form key=value"),
])
def test_bad_override_names_the_key(override, message):
    with pytest.raises(config.ConfigError, match=message.replace("[", r"\[")):
        config.load(overrides=[override])


def test_float_accepts_exponent_strings_and_rejects_words():
    # PyYAML reads `1e-3` (no dot) as a string; a float key must still take it as a number.
    assert config.Float(0, 1)("lr", "1e-3") == pytest.approx(1e-3)
    assert config.Float(0, 1)("lr", 1) == 1.0
    for bad in ["fast", True, float("nan"), [1]]:
        with pytest.raises(config.ConfigError, match="lr: expected"):
            config.Float(0, 1)("lr", bad)
    with pytest.raises(config.ConfigError, match=r"lr: must be in \[0, 1\]"):
        config.Float(0, 1)("lr", "2e0")


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_schema_key_is_in_params_and_vice_versa(domain):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw.pop("profiles")
    shared, sections = machinery._split_domains(raw, "params.yaml", DOMAINS)
    leaves = config.LEAF_MAPPINGS
    assert set(machinery._flatten(shared, leaves) | machinery._flatten(sections[domain], leaves)) == \
        set(config.keys_of(domain))


def test_domain_picks_its_section_and_an_unknown_one_is_refused():
    peg, maze = config.load(), config.load(overrides=["domain=maze"])
    assert (peg.domain, maze.domain) == ("peg", "maze")
    assert peg.artifacts_dir != maze.artifacts_dir and peg.results_dir != maze.results_dir
    assert set(peg.cases) == {"hexagon", "square"} and set(maze.cases) == {"T", "C"}
    with pytest.raises(config.ConfigError, match="domain: must be one of"):
        config.load(overrides=["domain=moon"])
    with pytest.raises(config.ConfigError, match="cases.hexagon"):  # a peg shape is no maze
        config.load(overrides=["domain=maze", "cases.hexagon=[A, B]"])


def test_a_domain_prefixed_override_applies_to_that_domain_only():
    args = ["maze.rl.seeds=7", "peg.rl.seeds=2"]
    assert config.load(overrides=args).rl.seeds == 2
    assert config.load(overrides=args + ["domain=maze"]).rl.seeds == 7
    with pytest.raises(config.ConfigError, match="unknown key 'env.no_such'"):
        config.load(overrides=["peg.env.no_such=1"])


@pytest.mark.parametrize("profile", ["default", "smoke", "v1", "v2"])
def test_every_profile_resolves_for_each_domain_it_runs(profile):
    resolved = [config.load(profile, [f"domain={d}"]) for d in config.profile_domains(profile)]
    assert len({c.artifacts_dir for c in resolved}) == len(resolved)  # domains never share a folder
    assert config.profile_domains("v1") == ["peg"] and config.profile_domains("smoke") == ["peg", "maze"]  # params.yaml's order


def test_unknown_profile_and_bad_profile_key(tmp_path):
    with pytest.raises(config.ConfigError, match="unknown profile 'nope'"):
        config.load("nope")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["profiles"]["smoke"]["typo_key"] = 1
    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(params))
    with pytest.raises(config.ConfigError, match=r"profile 'smoke' \(domain peg\): unknown key 'typo_key'"):
        config.load("smoke", params_path=bad)


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_rejects_bad_params_file_before_writing(stage, tmp_path):
    script = STAGES[stage]
    if not (ROOT / script).exists():
        pytest.skip(f"{script} not written yet")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["seed"] = "zero"  # wrong type in the file itself
    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(params))
    out = tmp_path / "art"
    proc = run_stage(script, "--params", bad, f"artifacts_dir={out}", f"results_dir={out}/r", check=False)
    assert proc.returncode == 2, proc.stderr
    assert "seed: expected an integer" in proc.stderr
    assert not out.exists()
    proc = run_stage(script, f"artifacts_dir={out}", f"results_dir={out}/r", "seed=-3", check=False)
    assert proc.returncode == 2 and "seed: must be in" in proc.stderr
    assert not out.exists()


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "a.npz"

    def broken(tmp):
        Path(tmp).write_bytes(b"half a file")
        raise KeyboardInterrupt  # as if the stage were interrupted mid-write

    with pytest.raises(KeyboardInterrupt):
        artifacts.atomic_write(target, broken)
    assert os.listdir(tmp_path) == []
    artifacts.save_npz(target, x=[1, 2, 3])
    assert artifacts.load_npz(target)["x"].tolist() == [1, 2, 3]
    assert sorted(os.listdir(tmp_path)) == ["a.npz", "a.npz.sha256"]  # the file and its digest, no temporary


def test_require_names_the_artifact_and_its_stage(tmp_path):
    missing = tmp_path / "skills" / "hexagon" / "skill_model.pt"
    with pytest.raises(SystemExit) as err:
        artifacts.require(missing)
    assert str(missing) in str(err.value) and "02_train_vae_priors.py" in str(err.value)


def test_rewriting_identical_bytes_keeps_the_file_time(tmp_path):
    # make reruns later stages when a file's time changes; a stage that rewrites the same table
    # (because an unrelated parameter changed) must not trigger that.
    path = artifacts.write_text(tmp_path / "summary.csv", "a,b\n1,2\n")
    os.utime(path, ns=(1, 1))
    artifacts.write_text(path, "a,b\n1,2\n")
    assert path.stat().st_mtime_ns == 1
    artifacts.write_text(path, "a,b\n1,3\n")
    assert path.stat().st_mtime_ns > 1 and path.read_text() == "a,b\n1,3\n"


# Keys renamed since a recorded experiment ran (old name -> new name; the value is the same).
RENAMED = {"demos.per_shape": "demos.per_task"}
# Keys added after an experiment was run, with the value that reproduces it (None: read by nothing it runs).
V2_NEW_KEYS = {"domain": "peg", "card_cases": {}, "skills.decoder": "open_loop", "plots.bootstrap_reps": None,
               "plots.improvement_references": ["mprrl_adaptive"],
               "demos.expert": "spiral", "env.peg_mount_yaw": 0.0,
               "demos.rim_height": None, "demos.search_radius": None, "demos.descend_yaw_tolerance": None,
               "demos.rim_yaw_tolerance": None, "rl.alpha_target": "divergence", "rl.multi_prior_max_alpha": None,
               "skills.fit_min_channel_sum": None, "env.observe_setpoint": False, "demos.probe": "spiral",
               **{f"demos.probe_{k}": None for k in ("force", "sweep_amplitude", "sweep_rate", "yaw_stiffness")},
               "rl.residual_hidden": None,  # of methods no v1/v2 grid has
               "skills.model_restarts": 1, "skills.selection_episodes": None,  # one training per model
               **{f"rl.{k}": None for keys in weights.RULE_KEYS.values() for k in keys}}
V1_NEW_KEYS = {"env.hole_estimate_error": 0.0, "demos.probe_episodes": None, "plots.prior_rollout_episodes": None,
               "rl.skill_time_limit_done": False, "rl.policy_min_log_std": -2.0, "rl.matmul_precision": "fp32",
               "rl.skill_alpha_lr": 3.0e-3, "plots.video_every": None, "plots.video_width": None, **V2_NEW_KEYS}


# Keys no stage reads (gate G7's admission rule: mprrl/domains/maze/health.py, on development runs): new since a committed
# folder, they change none of its results.
NO_STAGE_READS = {"gates.weight_agreement_min"}
# Keys of diagnostics added since a committed folder: it lacks their rows, and no number it holds depends on them
# (the peg's yaw oracle, issue 28: a gate row, the privileged rows' weights and the w_oracle_agreement column).
ADDED_DIAGNOSTICS = {"gates.yaw_oracle_episodes"}
# Keys added since a folder was made, at the value that does what the code did before them (one training per
# skill model; the selection episodes are read only with restarts).
NEUTRAL_NEW_KEYS = {"skills.model_restarts": 1}
ONLY_WITH_RESTARTS = {"skills.selection_episodes"}
WHERE = ("profile", "artifacts_dir", "results_dir")  # keys that say where a run writes, not what it computes
# Keys that only one method reads (stage 04 leaves them out of every other run's fingerprint): new since a committed
# grid without that method, they change none of its results.
# Settings only some methods read: {key: those methods}. A grid without them may predate the key.
_WPS = {m for m, spec in METHODS.items() if spec.start == "weighted_prior"}
METHOD_ONLY_KEYS = {"rl.residual_hidden": _WPS,
                    **{f"rl.{k}": {m for m, spec in METHODS.items()
                                   if k in weights.RULE_KEYS.get(spec.weights, ())}
                       for keys in weights.RULE_KEYS.values() for k in keys}}


def recorded_config(folder):
    """The flattened config.yaml a committed results folder (relative to the repo) was made with."""
    return machinery._flatten(yaml.safe_load((config.ROOT / folder / "config.yaml").read_text()), config.LEAF_MAPPINGS)


# v3's grids predate the new weight rules and the weighted-prior start: their keys, read by methods v3 did not run.
V3_NEW_KEYS = {"rl.residual_hidden": None, **{f"rl.{k}": None for keys in weights.RULE_KEYS.values() for k in keys},
               "skills.model_restarts": 1, "skills.selection_episodes": None,  # one training per model
               "plots.improvement_references": ["mprrl_adaptive"]}


@pytest.mark.parametrize("profile, domain, folder, new_keys", [
    ("v1", None, "results/v1", V1_NEW_KEYS), ("v2", None, "results/v2", V2_NEW_KEYS),
    ("v3", "peg", "results/v3/peg", V3_NEW_KEYS), ("v3", "maze", "results/v3/maze", V3_NEW_KEYS)])
def test_a_recorded_profile_resolves_to_the_config_its_results_were_made_with(profile, domain, folder, new_keys):
    """The `v1`, `v2` and `v3` profiles are those experiments exactly: every key recorded in the folder's
    config.yaml (but where it writes) resolves to the recorded value, and each newer key to its neutral value."""
    overrides = [f"domain={domain}"] if domain else []
    recorded = {RENAMED.get(k, k): v for k, v in recorded_config(folder).items()}
    resolved = machinery._flatten(config.load(profile, overrides).to_dict(), config.LEAF_MAPPINGS)
    assert {k: v for k, v in resolved.items() if k in recorded and k not in WHERE} == \
           {k: v for k, v in recorded.items() if k not in WHERE}
    added = set(resolved) - set(recorded) - set(WHERE)
    gates = {k for k in added if k.startswith("gates.")}  # measured before any run: they change no run
    assert added - gates <= set(new_keys), f"new keys without a {profile} value here: {added - gates - set(new_keys)}"
    for key in added - gates:
        if new_keys[key] is not None:
            assert resolved[key] == new_keys[key], key
    assert config.load(profile, overrides).results_dir == folder


def test_v1_runs_the_v1_methods():
    assert config.load("v1").rl.methods == ["mprrl_adaptive", "mprrl_hardmax", "mprrl_uniform", "spirl",
                                            "spirl_oracle", "sac", "bc_sac"]


def test_every_method_is_described_once():
    assert set(RL_METHODS) == set(METHODS) >= set(config.load().rl.methods)
    for name, spec in METHODS.items():
        assert spec.learner in ("skill", "flat") and spec.what, name
        if spec.weights in ("adaptive", "hardmax"):
            assert spec.discriminator in ("demos", "dynamics"), name


# The committed results of today's defaults, and the overrides each was made with (beyond where it writes).
CURRENT_RESULTS = [("default", "maze", "results/maze", []),
                   ("v3", "peg", "results/v3/peg/yaw60", ["peg.env.init_yaw_range=1.047"])]
RUN_STORES = [("peg", "results/peg"), ("maze", "results/maze")]  # the default profile's (mprrl/infra/run_store.py)


@pytest.mark.parametrize("profile, domain, folder, overrides", CURRENT_RESULTS)
def test_committed_results_of_the_defaults_are_not_stale(profile, domain, folder, overrides):
    """A folder of committed results was made with what the default profile resolves to today: a changed
    setting means remaking it. Gates-only folders (no grid's results.md yet) skip rl.* and plots.*, which the
    gates do not read."""
    recorded = recorded_config(folder)
    resolved = machinery._flatten(config.load(profile, [f"domain={domain}", *overrides]).to_dict(), config.LEAF_MAPPINGS)
    skip = WHERE
    if not (config.ROOT / folder / "results.md").exists():
        skip += ("rl.", "plots.")
    unread = {k for k, methods in METHOD_ONLY_KEYS.items() if k not in recorded
              and not methods & set(recorded.get("rl.methods", []))} | ((NO_STAGE_READS | ADDED_DIAGNOSTICS) - set(recorded))
    unread |= {k for k, v in NEUTRAL_NEW_KEYS.items() if k not in recorded and resolved.get(k) == v}
    unread |= ONLY_WITH_RESTARTS - set(recorded) if resolved.get("skills.model_restarts") == 1 else set()
    differ = {k: (recorded.get(k), resolved.get(k)) for k in set(recorded) | set(resolved)
              if not k.startswith(skip) and k not in unread and recorded.get(k) != resolved.get(k)}
    assert not differ, f"{folder} was made with other settings (recorded, today): {differ}"


@pytest.mark.parametrize("domain, folder", RUN_STORES)
def test_committed_run_store_of_the_defaults_is_not_stale(domain, folder):
    """Every run in a committed run store (<folder>/runs, mprrl/infra/run_store.py) was made by today's code and
    params.yaml: its stored settings-and-code fingerprint equals today's. The models' half of the fingerprint
    needs artifacts CI does not have; stage 04 checks the whole one before it counts a stored run as done.
    A store declared a record of an earlier commit (results/<domain>/record.json) is stale as a whole: no run of it
    counts as today's, so a grid never mixes the two."""
    stage = cluster.load_stage()
    cfg = config.load(overrides=[f"domain={domain}", f"results_dir={ROOT / folder}"])
    stale = run_store.stale_runs(cfg, stage.settings_fingerprint, RL_METHODS)
    if store_record(domain):
        assert len(stale) == len(run_store.stored_runs(cfg)) > 0, f"{folder}/runs: some runs are today's"
        return
    assert not stale, f"{len(stale)} stored run(s) of {folder}/runs are stale (rerun them): {stale[:5]}"


def test_the_alpha_bound_binds_the_multi_prior_methods_only():
    """multi_prior_max_alpha bounds every method with one prior per task; SPiRL and the oracle (one prior) keep
    SPiRL's unbounded alpha (or max_alpha, which bounds every skill-space method, as v1's 10)."""
    rl = config.load().rl
    assert rl.max_alpha is None and rl.multi_prior_max_alpha == 1.0
    bounded = {m for m in RL_METHODS if METHODS[m].learner == "skill"
               and alpha_bound(rl, m) < math.inf}
    assert bounded == {m for m in RL_METHODS if METHODS[m].priors == "per_task"}
    assert alpha_bound(rl, "mprrl_hardmax_pp") == 1.0 and alpha_bound(rl, "spirl") == math.inf
    v1 = config.load("v1").rl
    assert {alpha_bound(v1, m) for m in v1.methods if METHODS[m].learner == "skill"} == {10.0}
    assert alpha_bound(config.load(overrides=["rl.max_alpha=0.5"]).rl, "mprrl_adaptive") == 0.5


def test_a_privileged_method_in_a_domain_without_oracle_weights_is_a_config_error(monkeypatch):
    """Caught where the config resolves (so the Makefile's guard stops before any stage), and each domain's schema
    says truly whether its domain.py has the hook (both have it: the peg is patched to lack it)."""
    from mprrl import domains
    import mprrl.domains.peg.schema
    methods = ["domain=peg", "rl.methods=[mprrl_adaptive, mprrl_oracle_w_wps]"]
    assert "mprrl_oracle_w_wps" in config.load("default", methods).rl.methods
    monkeypatch.setattr(domains.peg.schema, "ORACLE_WEIGHTS", False)
    with pytest.raises(config.ConfigError, match="oracle weights"):
        config.load("default", methods)
    monkeypatch.undo()
    for name in DOMAINS:
        assert domains.has_oracle_weights(name) == hasattr(domains.get(name), "oracle_weights"), name
