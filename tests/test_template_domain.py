"""A new domain, as a user adds one by the README's "Adding a domain": tests/domains/template has only the
required hooks (no gates, no figures, no oracle weights, no fit channels). The registry finds it through
$MPRRL_DOMAIN_PATH, with no edit to the kit, and stages 01 -> 05 run on it on the smoke profile."""
import os
import subprocess
import sys

import pandas as pd
import pytest
import yaml

from conftest import ROOT, STAGES

TEMPLATE = ROOT / "tests" / "domains"
METHODS = ["mprrl_adaptive", "mprrl_evidence_w_wps", "spirl", "spirl_oracle", "sac", "bc_sac"]
SECTION = {"cases": {"r90": ["r0", "r180"]}, "card_cases": {},
           "env": {"episode_steps": 40, "step_size": 0.05},
           "demos": {"per_task": 6, "max_attempts": 30, "probe_episodes": 4},
           "gates": {"episodes": 2, "expert_min": 0.9, "own_prior_min": 0.8, "non_target_max": None,
                     "non_target_max_ratio": 0.8, "discriminator_min": 0.8}}


def params_with_the_template(tmp_path):
    """params.yaml with a `template:` section, and the smoke profile's methods for it (it has no oracle weights)."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["template"] = {"artifacts_dir": str(tmp_path / "art"), "results_dir": str(tmp_path / "art/results"),
                          **SECTION}
    params["profiles"]["smoke"]["template"] = {"artifacts_dir": str(tmp_path / "art"),
                                               "results_dir": str(tmp_path / "art/results"),
                                               "rl": {"methods": METHODS}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def stage(script, params, *args):
    env = dict(os.environ, MPRRL_DOMAIN_PATH=str(TEMPLATE), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(ROOT / script), "--profile", "smoke", "--params", str(params),
                           "domain=template", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{script}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def template_chain(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("template")
    params = params_with_the_template(tmp_path)
    for n in sorted(STAGES):
        stage(STAGES[n], params)
    return tmp_path / "art"


def test_the_registry_finds_a_domain_on_its_search_path_only():
    code = "from mprrl import domains; print(' '.join(domains.DOMAINS))"
    found = lambda env: subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                                       text=True, check=True).stdout.split()
    assert "template" in found(dict(os.environ, MPRRL_DOMAIN_PATH=str(TEMPLATE)))
    assert "template" not in found({k: v for k, v in os.environ.items() if k != "MPRRL_DOMAIN_PATH"})


def test_stages_01_to_05_run_on_a_domain_with_only_the_required_hooks(template_chain):
    results = pd.read_csv(template_chain / "results" / "results.csv")
    assert set(results["method"]) == set(METHODS) and set(results["case"]) == {"r90"}
    assert (template_chain / "results" / "results.md").read_text().count("|") > 10
    gates = pd.read_csv(template_chain / "results" / "gates.csv")
    assert {"expert", "own prior", "non-target / own"} <= set(gates["gate"])
    demos = pd.read_csv(template_chain / "demos" / "summary.csv")
    assert set(demos["task"]) == {"r0", "r90", "r180"}
