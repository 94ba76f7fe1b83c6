"""Runs per second of a sweep of 200 short runs (#16's figure): on this
machine's cores (rayon, in process) and on a dask.distributed LocalCluster
of one single-threaded worker process per core, with the cluster's overhead
per run. A figure, not a check: run it on a quiet machine,
RUST_BACKTRACE unset.

    .venv/bin/python python/hevrig/bench/sweep_throughput.py [RUNS] [DURATION_S]
"""
import os
import sys
import tempfile
import time
from pathlib import Path

import hevrig


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    duration_s = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
    cores = os.cpu_count() or 1
    d = Path(tempfile.mkdtemp())
    spec = d / "sweep.toml"
    masses = ", ".join(str(1000 + i) for i in range(runs))
    spec.write_text(f'scenarios = ["engine-drive"]\n[set]\n"scenario.duration_s" = {duration_s}\n'
                    f'[grid]\n"vehicle.mass_kg" = [{masses}]\n')

    t = time.perf_counter()
    one = hevrig.run("engine-drive", set={"scenario.duration_s": duration_s})
    single_s = time.perf_counter() - t

    t = time.perf_counter()
    local = hevrig.sweep(spec, out=d / "local.parquet")
    local_s = time.perf_counter() - t

    from distributed import Client, LocalCluster  # noqa: PLC0415

    t = time.perf_counter()
    cluster = LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    start_s = time.perf_counter() - t
    t = time.perf_counter()
    dask = hevrig.sweep(spec, out=d / "dask.parquet", client=client)
    dask_s = time.perf_counter() - t
    client.close()
    cluster.close()
    assert dask.equals(local), "the cluster's table differs from the local one"

    print(f"{runs} runs of engine-drive, {duration_s:g} s simulated each, {cores} cores")
    print(f"one run alone:                  {single_s * 1e3:8.1f} ms")
    print(f"local (rayon, {cores} threads):       {local_s:8.2f} s  {runs / local_s:8.1f} runs/s")
    print(f"LocalCluster ({cores} processes):     {dask_s:8.2f} s  {runs / dask_s:8.1f} runs/s"
          f"  (cluster start {start_s:.1f} s, not counted)")
    overhead_ms = (dask_s - local_s) / runs * cores * 1e3
    print(f"cluster overhead per run:       {overhead_ms:8.1f} ms of a worker's time "
          f"((cluster - local) x cores / runs)")


if __name__ == "__main__":  # the workers are spawned: they import this file
    main()
