"""Infrastructure: config, artifacts, cluster. Importing it pins the CPU numerics (infra/numerics.py)."""
from infra import numerics  # noqa: F401  (first: before numpy and torch load)
