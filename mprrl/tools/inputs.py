"""The input store's command line (mprrl/infra/input_store.py): `python -m mprrl.tools.inputs save|restore`."""
import sys

from mprrl import config
from mprrl.infra import input_store


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    action = argv.pop(0) if argv else None
    if action in ("-h", "--help"):
        print(input_store.__doc__)
        return
    if action not in ("save", "restore"):
        print(f"usage: python -m mprrl.tools.inputs save|restore [--profile P] [key=value ...]; not {action!r}",
              file=sys.stderr)
        sys.exit(2)
    _, cfg = config.from_cli(config.make_parser(input_store.__doc__), argv)
    try:
        with input_store.locked(cfg):
            done = input_store.save(cfg) if action == "save" else input_store.restore(cfg)
    except input_store.CorruptStoredInput as e:
        print(f"error: {e}; `git checkout -- {input_store.root(cfg)}` restores the committed copy, or remove the folder and "
              "remake it (make gates)", file=sys.stderr)
        sys.exit(1)
    where = f"{cfg.artifacts_dir} -> {input_store.root(cfg)}" if action == "save" else f"{input_store.root(cfg)} -> {cfg.artifacts_dir}"
    print(f"input store, {action} ({where}): " + (", ".join(done) if done else "nothing to do"))


if __name__ == "__main__":
    main()
