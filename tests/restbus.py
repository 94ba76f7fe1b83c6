"""A restbus for tests: python-can plays the plant and the driver for an
ECU on any python-can bus (vcan0 in tests/vcan, the firmware's SLCAN link
in test_firmware.py), with real Profile 11 counters and CRCs, and records
what the ECU sends, decoded with cantools.

Two timings:
- real time: the plant's frames at their cycle times on the wall clock,
  as a restbus simulator on a bench plays them; for the checks of reaction
  times, and load-sensitive by nature (a host that stalls the sender past
  the ECU's 30 ms timeout puts it in SAFE);
- lockstep (`lockstep=True`, the ECU started with `--lockstep` or the
  image with its `lockstep` argument): each 10 ms tick's frames, then
  PLANT_Sync, and the next tick only once the ECU's ECU_SyncAck for it has
  come, as `hev plant --lockstep` drives it. The ECU's clock is the ticks,
  so a loaded machine slows a test but cannot change what the ECU sees;
  `wait_for`'s timeouts are then simulated seconds. Paced to at most real
  time, so that a test's polling keeps up."""
import os
import pathlib
import sys
import queue
import threading
import time

import can
import cantools

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

DB = cantools.database.load_file(str(pathlib.Path(__file__).resolve().parent.parent / "dbc" / "hev.dbc"), strict=True)

FRAME_ID = {m.name: m.frame_id for m in DB.messages}
# the diagnostic frames (DIAG_*, ISO-TP) carry no E2E
DATA_ID = {m.name: m.dbc.attributes["E2EDataId"].value for m in DB.messages if "E2EDataId" in m.dbc.attributes}
CYCLE_MS = {m.name: m.cycle_time for m in DB.messages}


def _crc_table():
    """CRC-8 SAE J1850 (polynomial 0x1D), one byte at a time."""
    t = []
    for i in range(256):
        r = i
        for _ in range(8):
            r = ((r << 1) ^ 0x1D) & 0xFF if r & 0x80 else (r << 1) & 0xFF
        t.append(r)
    return t


CRC_TABLE = _crc_table()


def protect(data_id, counter, payload):
    """p11.protect with a table: Profile 11's chained calls over the data ID
    and bytes 1..7 (start 0xFF, XOR 0xFF between and after them) are one
    register from 0 with no final XOR. About 1 us a frame against
    crccheck's 22 (natively; ms under emulation), which is what a real-time
    sender has to spend. tests/test_protocol.py checks it against p11."""
    b = bytearray(payload)
    b[1] = (b[1] & 0xF0) | (counter % 15)
    reg = CRC_TABLE[data_id & 0xFF]
    reg = CRC_TABLE[reg ^ (data_id >> 8)]
    for x in b[1:]:
        reg = CRC_TABLE[reg ^ x]
    b[0] = reg
    return bytes(b)


def mode(d):
    """The mode an ECU_ActuatorCommand commands."""
    return str(d["CmdActiveMode"])


def check_plant_timeout(r):
    """The plant falls silent on a lockstep restbus `r`: SAFE within the
    requirement's 100 ms of simulated time (the 30 ms timeout and a step:
    50 ms, the flag read at the next tick), the bridge grounded, no
    throttle, the lamp on; the plant back, Charging again only after the
    200 ms recovery debounce (0.23 s with its step), within 1 s."""
    r.values.update(ThrottlePedal=5.0, BatterySoc=50.0)
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=1.0)
    r.plant_on = False
    d = r.wait_for(lambda d: mode(d) == "SAFE", timeout=0.1)
    assert str(d["MgSwitchCmd"]) == "GROUNDED" and d["EngineThrottleCmd"] == 0
    st = r.wait_for(lambda s: s["FaultPlantTimeout"] == 1, name="ECU_Status", timeout=0.2)
    assert st["MilOn"] == 1
    r.plant_on = True
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=1.0)
    assert r.waited_s >= 0.2, f"back after {r.waited_s} s: inside the recovery debounce"


class Decoded:
    """A received frame's signals, decoded with cantools when first read
    (then kept): the receiving thread only stores the bytes. Decoding every
    frame as it came in held Python's lock in the receiver for most of a
    tick under emulation, and the real-time sender, which needs that lock,
    then missed the ECU's 30 ms timeouts on a loaded machine."""

    __slots__ = ("_m", "_data", "_d")

    def __init__(self, m, data):
        self._m, self._data, self._d = m, data, None

    def signals(self):
        if self._d is None:
            self._d = self._m.decode(self._data, decode_choices=True)
        return self._d

    def __getitem__(self, key):
        return self.signals()[key]

    def __repr__(self):
        return repr(self.signals())


class Restbus:
    """Plays the plant and the driver for the ECU: every frame the ECU acts on,
    at its DBC cycle time, with a real Profile 11 counter and CRC. Records
    what the ECU sends, decoded with cantools."""

    # Every cyclic plant frame the ECU receives, as the DBC's receivers say
    # (the lockstep tick excepted): a new input in the DBC is played here too.
    PLANT = [m.name for m in DB.messages
             if m.senders == ["PLANT"] and "ECU" in m.receivers and m.cycle_time and m.name != "PLANT_Sync"]

    SYNC = DB.get_message_by_name("PLANT_Sync")
    ACK = DB.get_message_by_name("ECU_SyncAck")
    # What the receiver records: the ECU's commands, its status, its lockstep answer.
    # the ECU's frames, and its diagnostic responses (DIAG_PhysicalResponse)
    DIAG_RESPONSE = DB.get_message_by_name("DIAG_PhysicalResponse").frame_id
    ECU_IDS = (0x200, 0x210, ACK.frame_id, DIAG_RESPONSE)
    # Lockstep: how long a tick waits for its ECU_SyncAck before it counts
    # as unanswered and the next one goes (an ECU that stopped, a chip in
    # reset: simulated time goes on, as it would for the plant's frames).
    ACK_TIMEOUT_S = 0.5

    def __init__(self, bus, lockstep=False):
        self.bus = bus
        self.lockstep = lockstep
        # The kernel filters: this socket sees only the ECU's frames, so a
        # flood on the bus cannot starve the restbus itself.
        bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in self.ECU_IDS])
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
        self.diag_rx = queue.Queue()  # the ECU's diagnostic frames, for diag_stack
        self.last_plant_tx = 0.0  # time.time() just after the last plant frame went out
        self.tick_tx = []  # time.time() as each tick's frames had gone out
        self.ticks_done = 0  # the sender's completed 10 ms ticks
        self.waited_s = 0.0  # lockstep: how long the last wait_for took, simulated s
        self.acked = -1  # lockstep: the last tick the ECU answered
        self.unanswered = 0  # lockstep: ticks whose ECU_SyncAck never came
        self.tolerate_unanswered = False  # set by a test that takes the ECU off the bus
        self.ack_us = []  # lockstep: PLANT_Sync to ECU_SyncAck, us, per answered tick
        self.sync_counter = 0
        self.ack_seen = threading.Condition()
        self.driver_on = True
        self.corrupt = set()  # message names sent with a bad CRC
        self.counters = {}
        self.encoded = {}
        self.rx = []  # (the kernel's receive stamp, time.time()'s epoch; name; Decoded)
        self.lock = threading.Lock()
        # One writer at a time: on a serial link (the firmware's SLCAN) a
        # line written by a test between the pieces of a frame's partial
        # write would break both
        self.tx_lock = threading.Lock()
        self.stop = threading.Event()
        self.error = None  # what stopped a thread (its exception), for a failure's message
        sender = self._send_lockstep if lockstep else self._send
        self.threads = [threading.Thread(target=self._guarded, args=(f,), daemon=True) for f in (sender, self._recv)]
        for t in self.threads:
            t.start()

    def frame(self, name, values=None):
        """`name` with the current values (or `values`, a snapshot of
        them), its next counter and its CRC (a bad one if it is in
        `corrupt`)."""
        values = tuple(self.values.items()) if values is None else values
        c = self.counters.get(name, 0)
        self.counters[name] = (c + 1) % 15
        # Encoding with cantools is the costly part of a tick under
        # emulation: each payload is kept per set of values, so a tick with
        # nothing changed is look-ups, a table CRC and sends.
        key = (name, values)
        data = self.encoded.get(key)
        if data is None:
            m = DB.get_message_by_name(name)
            given = dict(values)
            sig = {}
            for s in m.signals:
                if s.name in given:
                    sig[s.name] = given[s.name]
                elif s.choices:
                    sig[s.name] = list(s.choices.values())[0]
                else:
                    sig[s.name] = 0
            data = self.encoded[key] = m.encode(sig, strict=True)
        data = protect(DATA_ID[name], c, data)
        if name in self.corrupt:
            data = bytes([data[0] ^ 0x5A]) + data[1:]
        return can.Message(arbitration_id=FRAME_ID[name], is_extended_id=False, data=data)

    def send(self, msg):
        with self.tx_lock:
            self.bus.send(msg)

    def diag_stack(self, **params):
        """A userspace ISO-TP stack (the can-isotp package) on this
        restbus's bus: the tester's end (0x7E0 out, 0x7E8 in), sharing the
        link with the restbus's frames (one reader: the restbus's receiver
        hands it the ECU's diagnostic frames). For udsoncan's
        PythonIsoTpConnection, over a link that is one serial line (SLCAN)."""
        import isotp

        def rxfn(timeout):
            try:
                m = self.diag_rx.get(timeout=timeout)
            except queue.Empty:
                return None
            return isotp.CanMessage(arbitration_id=m.arbitration_id, data=bytes(m.data), dlc=m.dlc)

        def txfn(m):
            self.send(can.Message(arbitration_id=m.arbitration_id, data=bytes(m.data), is_extended_id=False))

        address = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=0x7E0, rxid=self.DIAG_RESPONSE)
        return isotp.TransportLayer(rxfn=rxfn, txfn=txfn, address=address, params={"tx_padding": 0xCC, **params})

    def write_raw(self, data):
        """Bytes onto an SLCAN link (a command, junk), between whole frames."""
        with self.tx_lock:
            self.bus.serialPortOrig.write(data)

    def _guarded(self, run):
        try:
            run()
        except Exception as e:  # noqa: BLE001
            if not self.stop.is_set():
                self.error = f"{run.__name__} stopped: {type(e).__name__}: {e}"
                raise

    def tick_frames(self, ms):
        """The frames of the tick at `ms`: the plant's due ones (while it is
        on), and the driver's every 20 ms (while it drives)."""
        names = []
        if self.plant_on:
            names += [n for n in self.PLANT if ms % CYCLE_MS[n] == 0]
        if self.driver_on and ms % 20 == 0:
            names.append("DRIVER_Command")
        return names

    def sync(self, tick):
        """PLANT_Sync for `tick`, with its own counter and CRC."""
        m = self.SYNC
        data = m.encode({"PLANT_Sync_Crc": 0, "PLANT_Sync_Counter": 0, "SyncTick": tick, "SyncStep": 10}, strict=True)
        data = protect(DATA_ID[m.name], self.sync_counter, data)
        self.sync_counter = (self.sync_counter + 1) % 15
        return can.Message(arbitration_id=m.frame_id, is_extended_id=False, data=data)

    def _send_tick(self, ms):
        """The frames due at `ms`, from one snapshot of the values."""
        values = tuple(self.values.items())
        for n in self.tick_frames(ms):
            self.send(self.frame(n, values))
            if n in self.PLANT:
                self.last_plant_tx = time.time()
        self.tick_tx.append(time.time())

    def _send_lockstep(self):
        t0 = time.monotonic()
        k = 0
        while not self.stop.is_set():
            k += 1
            ms = k * 10
            self._send_tick(ms)
            t_sync = time.monotonic()
            self.send(self.sync(k))
            with self.ack_seen:
                answered = self.ack_seen.wait_for(lambda: self.acked >= k or self.stop.is_set(),
                                                  timeout=self.ACK_TIMEOUT_S)
            if answered and self.acked >= k:
                self.ack_us.append(int(1e6 * (time.monotonic() - t_sync)))
            elif not self.stop.is_set():
                self.unanswered += 1
            self.ticks_done = k
            # never ahead of the wall clock; behind it, simply slower
            delay = t0 + ms / 1000 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                t0 -= delay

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
            self._send_tick(ms)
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
            if msg is None or msg.arbitration_id not in self.ECU_IDS:
                continue
            if msg.arbitration_id == self.DIAG_RESPONSE:
                self.diag_rx.put(msg)
                continue
            m = DB.get_message_by_frame_id(msg.arbitration_id)
            if m is self.ACK:
                data = bytes(msg.data)
                if len(data) == 8 and protect(DATA_ID[m.name], data[1] & 0x0F, data) == data:
                    with self.ack_seen:
                        self.acked = max(self.acked, m.decode(data)["SyncTickEcho"])
                        self.ack_seen.notify_all()
                continue
            with self.lock:
                self.rx.append((msg.timestamp, m.name, Decoded(m, bytes(msg.data))))

    def last(self, name="ECU_ActuatorCommand"):
        with self.lock:
            for t, n, d in reversed(self.rx):
                if n == name:
                    return d
        return None

    def wait_for(self, pred, timeout=5.0, name="ECU_ActuatorCommand"):
        """The last `name` frame once it satisfies `pred`; `timeout` is in
        seconds of the wall clock in real time, of ticks in lockstep (where
        a guard of the wall clock, far above it, catches a stopped sender)."""
        wall_end = time.monotonic() + (60 + 20 * timeout if self.lockstep else timeout)
        tick0 = self.ticks_done
        tick_end = tick0 + round(100 * timeout)
        while True:
            done = self.ticks_done
            over = time.monotonic() > wall_end or (self.lockstep and done > tick_end)
            d = self.last(name)  # after `done`: the frames of every tick counted are in
            if d is not None and pred(d):
                self.waited_s = (done - tick0) / 100  # lockstep: simulated s, to within a tick
                return d
            if over or self.error:
                break
            time.sleep(0.01)
        raise AssertionError(f"timed out after {timeout} s ({self.account()}); last {name}: {self.last(name)}; "
                             f"last ECU_Status: {self.last('ECU_Status')}")

    def ack_stats(self):
        """Lockstep: PLANT_Sync to ECU_SyncAck, us (p50, p99, max)."""
        a = sorted(self.ack_us)
        if not a:
            return "no tick answered"
        return f"PLANT_Sync to ECU_SyncAck p50 {a[len(a) // 2]} us, p99 {a[len(a) * 99 // 100]} us, max {a[-1]} us"

    def account(self):
        """The sender's account, for a failure's message."""
        why = f"; {self.error}" if self.error else ""
        if self.lockstep:
            return f"lockstep: {self.ticks_done} ticks sent, {self.unanswered} unanswered{why}"
        return f"real time: {self.ticks_done} ticks{why}"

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
        end = time.monotonic() + (2.0 + n * self.ACK_TIMEOUT_S if self.lockstep else 2.0)
        while self.ticks_done < target:
            if time.monotonic() > end:
                raise AssertionError(f"the restbus sender stopped ticking ({self.account()})")
            time.sleep(0.005)

    def tx_gap_ms(self, t0, t1):
        """The longest time between two ticks' frames going out within
        [t0, t1] (time.time()'s clock), the edges included: how long this
        sender stalled there."""
        with self.lock:
            ts = [t for t in self.tick_tx if t0 <= t <= t1]
        ts = [t0] + ts + [t1]
        return max(1000 * (b - a) for a, b in zip(ts, ts[1:]))

    def last_before(self, t0, name="ECU_ActuatorCommand"):
        """The last `name` frame stamped before `t0`, decoded (None if none)."""
        with self.lock:
            return next((d for t, n, d in reversed(self.rx) if n == name and t <= t0), None)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(1)
