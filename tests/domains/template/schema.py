"""The template domain's own keys of params.yaml: only what its env needs. It imports nothing heavy."""
from mprrl.infra.config import Float, Int

TASKS = ("r0", "r90", "r180")  # a point pushed to the goal; each task turns the action by its angle (degrees)
SCHEMA = {
    "env.episode_steps": Int(1, 10000),
    "env.step_size": Float(0.001, 1.0),
}
