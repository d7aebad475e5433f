"""Where the artifacts are: one home for the name of every file one stage writes and another reads, and for the
folders they sit in under artifacts_dir."""
from pathlib import Path

SKILL_MODEL = "skill_model.pt"      # stage 02: a case's (or a target's oracle) skill VAE and priors
BC_POLICY = "bc_policy.pt"          # stage 02: the BC policy bc_sac starts from
DISCRIMINATOR = "discriminator.pt"  # stage 03: a case's demo or dynamics discriminator
CHECKPOINT = "checkpoint.pt"        # stage 04: everything a run needs to resume or to act


def skills_dir(cfg, model):
    """artifacts_dir/skills/<model>: a case's model (named by its target) or an oracle's (oracle_<target>)."""
    return Path(cfg.artifacts_dir) / "skills" / model


def discriminator_path(cfg, case, kind):
    """A case's discriminator (stage 03): the demo-trained one (kind "demos") or the dynamics one ("dynamics")."""
    return Path(cfg.artifacts_dir) / "discriminator" / (case if kind == "demos" else f"{case}_dynamics") / \
        DISCRIMINATOR


def run_dir(cfg, case, method, k):
    """artifacts_dir/rl/<case>/<method>/seed<k>: one RL run's tables and checkpoint (stage 04)."""
    return Path(cfg.artifacts_dir) / "rl" / case / method / f"seed{k}"
