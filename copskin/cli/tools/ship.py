"""``python -m copskin.cli.tools.ship RUN OUT [--checkpoint CKPT]``: ship a trained policy into
the repository (what is written: :mod:`copskin.rl.ship`)."""

from __future__ import annotations

import argparse

from copskin.rl.ship import ship

__all__ = ["main"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m copskin.cli.tools.ship",
                                description="Ship a trained policy into the repository: policies/<task>/<obs>/")
    p.add_argument("run", metavar="RUN")
    p.add_argument("out", metavar="OUT")
    p.add_argument("--checkpoint", default=None)
    a = p.parse_args(argv)
    try:
        r = ship(a.run, a.out, a.checkpoint)
    except (ValueError, FileNotFoundError) as exc:
        p.error(str(exc))
    print(f"shipped {a.run} ({r['checkpoint']}) to {r['dir']}: {len(r['files'])} files, {r['bytes'] / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
