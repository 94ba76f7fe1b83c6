"""`python -m hevrig sweep SPEC [--out FILE] [--dask ADDRESS] [--jobs N]`:
what `hev sweep --dask` runs."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import HevError, _native
from ._sweep import sweep_dask


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m hevrig")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("sweep", help="run a sweep file into a Parquet table")
    s.add_argument("spec", type=Path)
    s.add_argument("--out", type=Path, default=Path("out/sweep.parquet"))
    s.add_argument("--dask", help="a Dask scheduler's address, tcp://HOST:PORT")
    s.add_argument("--jobs", type=int, default=0, help="threads for a local sweep (0: all cores)")
    a = p.parse_args(argv)
    t0 = time.monotonic()
    try:
        if a.dask:
            from distributed import Client  # noqa: PLC0415

            with Client(a.dask) as client:
                kept, ran, failed = sweep_dask(a.spec, a.out, client)
        else:
            kept, ran, failed = _native.sweep_local(str(a.spec), str(a.out), a.jobs)
    except HevError as e:
        print(f"hevrig sweep: {e}", file=sys.stderr)
        return 2
    wall = time.monotonic() - t0
    where = f"on {a.dask}" if a.dask else "locally"
    print(f"hevrig sweep {where}: {kept} rows kept, {ran} runs made ({failed} failed) in {wall:.1f} s; table {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
