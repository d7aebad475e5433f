"""The stages' artifacts, loaded with their digests checked: the learners take what is loaded (a state dict, the
arrays), and a missing or corrupt file stops the stage here with one line naming it and the stage that makes it."""
from pathlib import Path

from mprrl.infra import artifacts
from mprrl.learners import demo_data, nets

def skill_model(path):
    """skill_model.pt as nets.skill_model_from makes it: dict(vae, priors, prior_shapes, horizon, latent_dim)."""
    return nets.skill_model_from(artifacts.load_torch(path, artifacts.MADE_BY["skills"]))


def bc_policy(path):
    """bc_policy.pt -> SquashedGaussianActor (trainable, train mode: bc_sac fine-tunes it)."""
    return nets.bc_policy_from(artifacts.load_torch(path, artifacts.MADE_BY["skills"]))


def discriminator(path):
    """discriminator.pt -> (Discriminator (frozen), prior_shapes): logits column i is prior_shapes[i]."""
    return nets.discriminator_from(artifacts.load_torch(path, artifacts.MADE_BY["discriminator"]))


def demos(cfg, name):
    """The demo arrays of one task, or its probe episodes (name = probe_<task>)."""
    return artifacts.load_npz(demo_data.demo_path(cfg, name), artifacts.MADE_BY["demos"])


def checkpoint(path, verify_only=False):
    """A complete stage-04 run's checkpoint.pt, its digest checked (stage 04's layout: ckpt["agent"] holds the
    learner's state_dicts, ckpt["buffer"]["data"] the replay fields); verify_only: check it, load nothing."""
    try:
        if verify_only:
            artifacts.checked_bytes(path)
            return None
        return artifacts.load_torch_checked(path)
    except artifacts.CorruptArtifact as e:
        case, method, seed = Path(path).parts[-4:-1]  # artifacts_dir/rl/<case>/<method>/seed<k>/checkpoint.pt
        artifacts.fail(f"{e}; rerun that run: 04_train_mprrl.py --case {case} --method {method} "
                       f"--seed {seed.removeprefix('seed')} --force")
