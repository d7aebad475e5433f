from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
