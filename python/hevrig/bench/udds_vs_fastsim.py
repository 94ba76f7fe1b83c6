"""hevrig.run("udds") with its time series against FASTSim 3's Prius on UDDS,
in the same process (#33's figure): best of REPEATS each, and the ratio.
hevrig at the fast step (10 ms, the default) and at the 1 ms reference. A
figure, not a check: run it on a quiet machine, RUST_BACKTRACE unset (it
slows FASTSim several-fold). Prints one `key value` pair per line.

    .venv/bin/python python/hevrig/bench/udds_vs_fastsim.py [REPEATS]
"""
import os
import sys
import time

if os.environ.get("RUST_BACKTRACE") not in (None, "", "0"):
    sys.exit("udds_vs_fastsim.py: unset RUST_BACKTRACE first (it slows FASTSim several-fold)")

import warnings  # noqa: E402

import fastsim as fsim  # noqa: E402

import hevrig  # noqa: E402


def best_of(n, f):
    best = float("inf")
    for _ in range(n):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    warnings.filterwarnings("ignore", message="SimDrive.walk is deprecated")  # the same call as fastsim_udds.py
    cyc = fsim.Cycle.from_resource("udds.csv")
    veh = fsim.Vehicle.from_resource("2016_TOYOTA_Prius_Two.yaml")

    def fastsim_udds():
        fsim.SimDrive(veh, cyc).walk()

    fastsim_s = best_of(4 * repeats, fastsim_udds)
    fast_s = best_of(repeats, lambda: hevrig.run("udds"))
    ref_s = best_of(max(1, repeats // 2), lambda: hevrig.run("udds", step_ms=1))
    rows = hevrig.run("udds").timeseries.height
    print(f"fastsim_prius_udds_s {fastsim_s:.4f}")
    print(f"hevrig_udds_fast_s {fast_s:.4f}")
    print(f"hevrig_udds_reference_s {ref_s:.4f}")
    print(f"hevrig_udds_rows {rows}")
    print(f"ratio_fast {fast_s / fastsim_s:.1f}")
    print(f"ratio_reference {ref_s / fastsim_s:.1f}")


if __name__ == "__main__":
    main()
