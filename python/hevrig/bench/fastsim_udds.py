"""FASTSim 3 (NREL) on UDDS, timed, for ci/perf's side-by-side row (#15).

FASTSim is quasi-static at the cycle's 1 s steps: a whole UDDS is 1,369
steps, where the rig takes 1,369,000 plant steps of 1 ms and 136,900 ECU
steps, every frame encoded and checked. The figures compare cost per
simulated second and per step, not accuracy.

Run with RUST_BACKTRACE unset: FASTSim's error handling captures backtraces
when it is set, which makes it several times slower. Prints one line per
vehicle: `fastsim VEHICLE steps N best_s S us_per_step U x_real_time X`.
"""
import os
import sys
import time

if os.environ.get("RUST_BACKTRACE") not in (None, "", "0"):
    sys.exit("fastsim_udds.py: unset RUST_BACKTRACE first (it slows FASTSim several-fold)")

import fastsim as fsim  # noqa: E402

REPEATS = 20
cyc = fsim.Cycle.from_resource("udds.csv")
for name in ("2016_TOYOTA_Prius_Two.yaml", "2012_Ford_Fusion.yaml"):
    veh = fsim.Vehicle.from_resource(name)
    best = float("inf")
    for _ in range(REPEATS):
        sd = fsim.SimDrive(veh, cyc)
        t = time.perf_counter()
        sd.walk()
        best = min(best, time.perf_counter() - t)
    steps = cyc.len() - 1
    print(f"fastsim {name.removesuffix('.yaml')} steps {steps} best_s {best:.6f} "
          f"us_per_step {best / steps * 1e6:.3f} x_real_time {steps / best:.0f}")
