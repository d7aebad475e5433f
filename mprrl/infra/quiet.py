"""Import a third-party package without the notice it prints on import, and nothing more.

pybullet's C code writes "pybullet build time: ..." to stderr, and Gymnasium-Robotics prints a notice about
its Adroit-hand envs (which the kit does not use) on every import: one line per process, 30-odd per
`make smoke`. Both bypass `warnings`, so file descriptor 2 itself is redirected during the import; the
lines that start with the known notice are dropped and every other line is passed on.
"""
import importlib
import os
import sys
import tempfile


def import_quietly(name, notice):
    """import_module(name), dropping the stderr lines that start with `notice` while it imports."""
    if name in sys.modules:
        return sys.modules[name]
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            return importlib.import_module(name)
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            lines = captured.read().decode(errors="replace").splitlines(keepends=True)
            sys.stderr.write("".join(line for line in lines if not line.startswith(notice)))
            sys.stderr.flush()
