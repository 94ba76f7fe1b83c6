"""Not yet collected by pytest (see test_floods.py): the foreign-ID flood.
Run it by hand: ci/vcan-vm -- .venv/bin/python -m pytest -s tests/vcan/pending_foreign_flood.py
Measured 2026-12-14 in the VM: 45,202 frames/s offered for 10.1 s, the ECU
kept its task (1001 commands) but went SAFE with FaultPlantTimeout and
FaultDeadlineMiss."""
import threading
import time

from test_floods import Watch, drops, flood, start, stop


def test_a_foreign_flood_leaves_the_ecu_in_its_mode_with_nothing_dropped(tmp_path):
    w = Watch()
    ecu, plant = start(tmp_path, 16)
    try:
        w.wait_mode("ICE_ONLY", timeout=5)
        t0 = time.monotonic()
        # foreign 11-bit IDs (0x555, 0x7A0) and random 29-bit IDs, 10 s at full rate
        rates = []
        th = threading.Thread(target=lambda: rates.append(flood(10, "-e", "-I", "r", "-L", "8", "-D", "r")))
        th.start()
        rates.append(flood(10, "-I", "555", "-L", "8", "-D", "r"))
        th.join()
        t1 = time.monotonic()
        modes = w.modes(t0, t1)
        status = w.status(t0, t1)
        print(f"flood: {sum(rates):.0f} frames/s offered for {t1 - t0:.1f} s; ECU sent {len(modes)} commands")
        assert len(modes) > 0.5 * 100 * (t1 - t0), f"the ECU kept its 10 ms task: {len(modes)} commands"
        faults = sorted({k for st in status for k, v in st.items() if k.startswith("Fault") and v == 1})
        assert set(modes) == {"ICE_ONLY"}, (sorted(set(modes)), faults)
        assert status and all(s["MilOn"] == 0 and s["DtcCount"] == 0 for s in status), status[-1]
        e_out, e_err = ecu.communicate(timeout=30)
        p_out, p_err = plant.communicate(timeout=60)
        assert ecu.returncode == 0 and plant.returncode == 0, (e_err, p_err)
        print(e_out, p_out)
        assert drops(e_out) == 0 and drops(p_out) == 0, (e_out, p_out)
        assert " 0 DTCs" in e_out, e_out
    finally:
        stop(w, ecu, plant)


