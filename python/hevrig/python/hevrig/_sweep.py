"""A sweep on a Dask cluster: each run a task on a worker, keyed by its
run's key, retried when its worker dies; the rows written as they arrive,
so that an interrupted sweep keeps them and a rerun fills only the rest."""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from . import _native
from ._native import SweepError


def run_on_worker(run_json: str, columns: list[str]) -> str:
    """One run, on a worker: its row as JSON (an error row if it failed)."""
    return _native.run_row(run_json, columns)


def sweep_dask(spec: Path, out: Path, client: Any, retries: int = 3, checkpoint_s: float = 5.0) -> tuple[int, int, int]:
    """Runs the sweep's missing rows on `client`'s cluster; returns (kept,
    ran, failed)."""
    from distributed import as_completed  # noqa: PLC0415

    columns, plan = _native.sweep_plan(str(spec))
    keys = [k for k, _ in plan]
    rows = _native.read_table(str(out), columns) if out.exists() else []
    have = {json.loads(r)["key"] for r in rows}
    kept = len(rows)
    todo = [(k, j) for k, j in plan if k not in have]
    if not todo:
        _native.write_table(str(out), columns, keys, rows)
        return kept, 0, 0
    futures = client.map(
        run_on_worker,
        [j for _, j in todo],
        columns=columns,
        key=[f"hevrig-run-{k}" for k, _ in todo],
        retries=retries,
        pure=False,
    )
    ran = failed = 0
    last = time.monotonic()
    try:
        for _, row in as_completed(futures, with_results=True):
            rows.append(row)
            ran += 1
            failed += json.loads(row)["error"] is not None
            if time.monotonic() - last >= checkpoint_s:
                _native.write_table(str(out), columns, keys, rows)
                last = time.monotonic()
    except Exception as e:  # a task lost beyond its retries, a dead cluster
        _native.write_table(str(out), columns, keys, rows)
        raise SweepError(
            f"{spec}: the cluster failed after {ran} of {len(todo)} runs ({type(e).__name__}: {e}); "
            f"the {kept + ran} rows are kept in {out}: run the sweep again to fill the rest"
        ) from e
    finally:
        client.cancel(futures)
    _native.write_table(str(out), columns, keys, rows)
    return kept, ran, failed
