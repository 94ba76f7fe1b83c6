"""A restbus for tests: python-can plays the plant and the driver for an
ECU on any python-can bus (vcan0 in tests/vcan, the firmware's SLCAN link
in test_firmware.py), with real Profile 11 counters and CRCs, and records
what the ECU sends, decoded with cantools."""
import os
import pathlib
import sys
import threading
import time

import can
import cantools

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import p11  # noqa: E402

DB = cantools.database.load_file(str(pathlib.Path(__file__).resolve().parent.parent / "dbc" / "hev.dbc"), strict=True)


class Restbus:
    """Plays the plant and the driver for the ECU: every frame the ECU acts on,
    at its DBC cycle time, with a real Profile 11 counter and CRC. Records
    what the ECU sends, decoded with cantools."""

    # Every cyclic plant frame the ECU receives, as the DBC's receivers say
    # (the lockstep tick excepted): a new input in the DBC is played here too.
    PLANT = [m.name for m in DB.messages
             if m.senders == ["PLANT"] and "ECU" in m.receivers and m.cycle_time and m.name != "PLANT_Sync"]

    def __init__(self, bus):
        self.bus = bus
        # The kernel filters: this socket sees only the ECU's frames, so a
        # flood on the bus cannot starve the restbus itself.
        bus.set_filters([{"can_id": 0x200, "can_mask": 0x7FF, "extended": False},
                         {"can_id": 0x210, "can_mask": 0x7FF, "extended": False}])
        self.values = {
            "ThrottlePedal": 0.0,
            "ModeRequest": "AUTO",
            "KeyOn": "ON",
            "EngineSpeed": 800.0,
            "VehicleSpeed": 0.0,
            "BatterySoc": 50.0,
            "BatteryVoltage": 180.0,
            "BatteryDischargeLimit": 100.0,
            "BatteryChargeLimit": 60.0,
        }
        self.plant_on = True
        self.last_plant_tx = 0.0  # time.time() just after the last plant frame went out
        self.ticks_done = 0  # the sender's completed 10 ms ticks
        self.driver_on = True
        self.corrupt = set()  # message names sent with a bad CRC
        self.counters = {}
        self.encoded = {}
        self.rx = []  # (the kernel's receive stamp, time.time()'s epoch; name; decoded)
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._send, daemon=True), threading.Thread(target=self._recv, daemon=True)]
        for t in self.threads:
            t.start()

    def frame(self, name):
        m = DB.get_message_by_name(name)
        sig = {}
        for s in m.signals:
            if s.name in self.values:
                sig[s.name] = self.values[s.name]
            elif s.choices:
                sig[s.name] = list(s.choices.values())[0]
            else:
                sig[s.name] = 0
        # cantools' encoding is the costly part of a tick under emulation:
        # each payload is encoded once per set of values (the counter and
        # CRC are filled per frame below)
        key = (name, tuple(sorted((k, str(v)) for k, v in sig.items())))
        data = self.encoded.get(key)
        if data is None:
            data = self.encoded[key] = m.encode(sig, strict=True)
        c = self.counters.get(name, 0)
        self.counters[name] = (c + 1) % 15
        data = p11.protect(m.dbc.attributes["E2EDataId"].value, c, data)
        if name in self.corrupt:
            data = bytes([data[0] ^ 0x5A]) + data[1:]
        return can.Message(arbitration_id=m.frame_id, is_extended_id=False, data=data)

    def _send(self):
        # This thread plays the plant's 10 ms frames for a 30 ms timeout:
        # real-time scheduling, as a restbus simulator runs, so that the
        # other processes of the (emulated, loaded) machine do not stall it.
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        except (PermissionError, AttributeError):
            pass
        t0 = time.monotonic()
        k = 0
        while not self.stop.is_set():
            k += 1
            ms = k * 10
            names = []
            if self.plant_on:
                names += [n for n in self.PLANT if ms % DB.get_message_by_name(n).cycle_time == 0]
            if self.driver_on and ms % 20 == 0:
                names.append("DRIVER_Command")
            for n in names:
                self.bus.send(self.frame(n))
                if n in self.PLANT:
                    self.last_plant_tx = time.time()
            self.ticks_done = k
            delay = t0 + ms / 1000 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.010:
                # more than a tick behind (a loaded machine, a link slower
                # than the frames): the cycles missed are not sent late in
                # a burst, as a cyclic sender on a bus does not send a cycle
                # twice; a burst would queue stale values ahead of new ones
                k = int((time.monotonic() - t0) / 0.010)

    def _recv(self):
        while not self.stop.is_set():
            msg = self.bus.recv(0.1)
            if msg is None or msg.arbitration_id not in (0x200, 0x210):
                continue
            m = DB.get_message_by_frame_id(msg.arbitration_id)
            with self.lock:
                self.rx.append((msg.timestamp, m.name, m.decode(msg.data, decode_choices=True)))

    def last(self, name="ECU_ActuatorCommand"):
        with self.lock:
            for t, n, d in reversed(self.rx):
                if n == name:
                    return d
        return None

    def wait_for(self, pred, timeout=5.0, name="ECU_ActuatorCommand"):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            d = self.last(name)
            if d is not None and pred(d):
                return d
            time.sleep(0.01)
        raise AssertionError(f"timed out; last {name}: {self.last(name)}")

    def first_after(self, t0, pred, timeout=1.0, name="ECU_ActuatorCommand"):
        """The first `name` frame stamped by the kernel after `t0` (time.time()'s
        clock) that satisfies `pred`, as (stamp, decoded); waits for it."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                hit = next(((t, d) for t, n, d in self.rx if n == name and t > t0 and pred(d)), None)
            if hit is not None:
                return hit
            time.sleep(0.01)
        raise AssertionError(f"no {name} after the event within {timeout} s; last: {self.last(name)}")

    def wait_ticks(self, n):
        """Until the sender has completed `n` more ticks: one whole tick has
        then begun after any flag set before the call."""
        target = self.ticks_done + n
        end = time.monotonic() + 2.0
        while self.ticks_done < target:
            if time.monotonic() > end:
                raise AssertionError("the restbus sender stopped ticking")
            time.sleep(0.005)

    def last_before(self, t0, name="ECU_ActuatorCommand"):
        """The last `name` frame stamped before `t0`, decoded (None if none)."""
        with self.lock:
            return next((d for t, n, d in reversed(self.rx) if n == name and t <= t0), None)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(1)
