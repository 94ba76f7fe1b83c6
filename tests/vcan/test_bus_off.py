"""#32: `hev ecu` follows its CAN controller's state from the socket's error
frames (CAN_RAW_ERR_FILTER; linux/can/error.h). On a real interface the
kernel's driver sends them (bus-off, error-passive, the restart that
`ip link set can0 type can restart-ms 100` makes); vcan has no controller,
so python-can sends them here, as that driver would. In bus-off the ECU
sends nothing and sets U0001-88 (high-speed CAN bus off); after the restart
it sends again, and udsoncan reads the DTC, healed. Error-passive: it goes
on sending (ISO 11898-1:2015, 12.1.4)."""
import threading
import time

import can

from conftest import CHANNEL, open_bus, start_ecu
from hevrig import uds
from test_diag import kernel_client

ECU_IDS = {0x200, 0x201, 0x210}  # ECU_ActuatorCommand, ECU_MgCommand, ECU_Status
CAN_ERR_CRTL, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x004, 0x040, 0x100
CAN_ERR_CRTL_TX_PASSIVE = 0x20


class EcuFrames:
    """When each of the ECU's frames went by (the kernel's stamps)."""

    def __init__(self):
        self.bus = can.interface.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False,
                                     can_filters=[{"can_id": i, "can_mask": 0x7FF} for i in ECU_IDS])
        self.stamps, self.lock, self.stop = [], threading.Lock(), threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.is_set():
            m = self.bus.recv(0.02)
            if m is not None and not m.is_error_frame:
                with self.lock:
                    self.stamps.append(m.timestamp)

    def between(self, t0, t1):
        with self.lock:
            return [t for t in self.stamps if t0 <= t < t1]

    def wait_for_one_after(self, t0, timeout=1.0):
        end = time.time() + timeout
        while time.time() < end:
            got = self.between(t0, float("inf"))
            if got:
                return got[0]
            time.sleep(0.01)
        raise AssertionError(f"no ECU frame within {timeout} s after {t0}")

    def close(self):
        self.stop.set()
        self.t.join()
        self.bus.shutdown()


def error_frame(bus, cls, data=bytes(8)):
    """An error frame as the kernel's CAN driver sends it: CAN_ERR_FLAG, its
    classes in the ID, details in the data."""
    bus.send(can.Message(arbitration_id=cls, is_error_frame=True, is_extended_id=False, dlc=8, data=data))
    return time.time()


def test_an_error_frame_saying_bus_off_silences_the_ecu_until_the_controller_restarts(tmp_path, capsys):
    p = start_ecu(tmp_path)
    watch, bus = EcuFrames(), open_bus()
    try:
        t = watch.wait_for_one_after(time.time())
        # error-passive: it still sends
        t = error_frame(bus, CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_TX_PASSIVE, 0, 0, 0, 0, 0, 0]))
        watch.wait_for_one_after(t + 0.05)
        # bus-off: after the next pass of its loop (10 ms, and a margin for
        # the emulated machine), nothing
        t_off = error_frame(bus, CAN_ERR_BUSOFF)
        time.sleep(0.5)  # a window in which nothing must come
        silent = watch.between(t_off + 0.1, t_off + 0.5)
        sent_before = watch.between(t_off - 0.5, t_off)
        assert len(sent_before) > 10 and silent == [], (len(sent_before), len(silent))
        # the controller restarted (restart-ms): it sends again
        t_on = error_frame(bus, CAN_ERR_RESTARTED)
        first = watch.wait_for_one_after(t_on)
        print(f"silent for {1000 * (t_on - t_off):.0f} ms of bus-off; the first frame {1000 * (first - t_on):.1f} ms "
              "after the restart")
        assert first - t_on < 0.3
        with kernel_client(timeout=2.0) as c:
            dtcs = {d.id: d for d in c.get_dtc_by_status_mask(0xFF).service_data.dtcs}
        bus_off = next(k for k, (_, name, _) in uds.dtcs().items() if name == "CanBusOff")
        assert bus_off == 0xC00188, hex(bus_off)  # U0001, failure type 0x88 (bus off)
        st = dtcs[bus_off].status
        # ISO 14229-1 D.2: it failed this cycle, and is no longer failing
        assert st.test_failed_this_operation_cycle and st.confirmed and not st.test_failed, st.get_byte()
    finally:
        watch.close()
        bus.shutdown()
        p.terminate()
        p.wait(5)
    # what it said on stderr (passed on to this test's output by conftest's thread)
    said = ""
    for _ in range(200):
        said += capsys.readouterr().out
        if "BusOff -> ErrorActive" in said:
            break
        time.sleep(0.01)
    for change in ("ErrorActive -> ErrorPassive", "ErrorPassive -> BusOff", "BusOff -> ErrorActive"):
        assert f"hev ecu: CAN controller {change}" in said, said
