"""Infrastructure: config machinery, artifacts, digests, the CPU numerics, the run and input stores.

It imports nothing of the kit above it. Importing it pins the CPU numerics (mprrl/infra/numerics.py)."""
from mprrl.infra import numerics  # noqa: F401  (first: before numpy and torch load)
