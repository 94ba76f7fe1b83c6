"""#32: `hev ecu` killed with SIGKILL at random instants while a tester
writes its records (the VIN by 0x2E, as fast as the ECU answers; the fault
memory, as the silent plant sets its timeout DTC) never loses one. Each
kill comes 0 to 3 ms after a positive response to a write, while the ECU's
writer thread has that record in flight. Its
records are files written whole to a temporary file, fsynced, renamed over
the old one and the folder fsynced (host/src/storage.rs), off the 10 ms task
(QueuedStorage, as an AUTOSAR NvM queues its jobs).

After each kill a new `hev ecu` starts on the same folder, and udsoncan
reads back:
- a VIN the tester wrote (a torn or mixed record would not decode: the VIN
  would read as unset), and no older than the last one acknowledged 0.5 s
  before the kill (a queued write reaches the disk within 30 ms at worst,
  as measured in this VM);
- no P062F (FaultMemoryInvalid) or P0602 (CalibrationInvalid): the fault
  memory and the calibration still decode."""
import random
import signal
import time

import udsoncan

from conftest import start_ecu
from hevrig import uds
from test_diag import kernel_client

KILLS = 25


def vin(n):
    """The n-th VIN the tester writes: digits only after the prefix (no I, O, Q)."""
    return f"1HEVRXG{n:010d}"


def test_sigkill_during_record_writes_never_loses_a_record(tmp_path):
    rng = random.Random(32)
    acked = []  # (n, monotonic time the ECU's positive response came)
    n = 0
    for kill in range(KILLS + 1):
        p = start_ecu(tmp_path)
        try:
            with kernel_client(timeout=1.0) as c:
                if kill > 0:
                    got = c.read_data_by_identifier_first(uds.did("Vin"))
                    written = {vin(k): k for k, _ in acked}
                    assert got in written, f"after kill {kill}: the VIN {got!r} was never written (lost or torn)"
                    safe = [k for k, t in acked if t < killed_at - 0.5]
                    assert not safe or written[got] >= safe[-1], (
                        f"after kill {kill}: VIN #{written[got]} read back, #{safe[-1]} was acknowledged "
                        "0.5 s before the kill")
                    dtcs = {d.id for d in c.get_dtc_by_status_mask(0xFF).service_data.dtcs}
                    invalid = {k for k, (_, name, _) in uds.dtcs().items()
                               if name in ("FaultMemoryInvalid", "CalibrationInvalid")}
                    assert len(invalid) == 2, uds.dtcs()
                    assert not dtcs & invalid, f"after kill {kill}: a record did not decode: {[hex(d) for d in dtcs]}"
                if kill == KILLS:
                    break
                c.change_session(udsoncan.services.DiagnosticSessionControl.Session.extendedDiagnosticSession)
                # writes for a while, then the kill 0-3 ms after a positive
                # response: while the ECU's writer thread has that VIN's
                # record in flight (it starts on the response)
                until = time.monotonic() + rng.uniform(0.1, 0.5)
                while True:
                    c.write_data_by_identifier(uds.did("Vin"), vin(n))
                    acked.append((n, time.monotonic()))
                    n += 1
                    if time.monotonic() > until:
                        break
                time.sleep(rng.uniform(0.0, 0.003))
                killed_at = time.monotonic()
                p.send_signal(signal.SIGKILL)
            assert p.wait(5) == -signal.SIGKILL
        finally:
            if p.poll() is None:
                p.kill()
                p.wait(5)
    print(f"{KILLS} kills during {n} VIN writes: every restart read a written VIN, no record lost")
    assert n >= 3 * KILLS, f"only {n} writes: the kills did not land among writes"
