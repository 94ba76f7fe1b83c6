"""A restbus for tests: python-can plays the plant and the driver for an
ECU on any python-can bus (vcan0 in tests/vcan, the firmware's SLCAN link
in test_firmware.py), with real Profile 11 counters and CRCs, and records
what the ECU sends, decoded with cantools.

Two timings:
- real time: the plant's frames at their cycle times on the wall clock,
  as a restbus simulator on a bench plays them; for the checks of reaction
  times. On SocketCAN the kernel sends them: each cyclic frame is a task of
  the broadcast manager (CAN_BCM, `send_periodic`) with its 15 Profile 11
  counters as a sequence, so their timing is the kernel's hrtimers and no
  Python thread (the GIL, the receiver, a test's polling) can delay them.
  A Python sender thread under emulation, beside the receiver, was late by
  tens of ms, put the ECU in SAFE for its own timeouts and spoiled every
  attempt of the reaction tests (the CI of stop 37, reproduced). On a
  serial link (SLCAN, the image) a thread sends them, load-sensitive by
  nature;
- lockstep (`lockstep=True`, the ECU started with `--lockstep` or the
  image with its `lockstep` argument): each 10 ms tick's frames, then
  PLANT_Sync, and the next tick only once the ECU's ECU_SyncAck for it has
  come, as `hev plant --lockstep` drives it. The ECU's clock is the ticks,
  so a loaded machine slows a test but cannot change what the ECU sees;
  `wait_for`'s timeouts are then simulated seconds. Paced to at most real
  time, so that a test's polling keeps up."""
import bisect
import collections
import os
import pathlib
import queue
import socket
import sys
import threading
import time

import can
import cantools

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

# What the restbus keeps of its history (the frames received, its ticks,
# lockstep's answer times), s: bounded, so that a soak of an hour holds its
# memory (#32); every test looks back less than this.
HISTORY_S = 120

DB = cantools.database.load_file(str(pathlib.Path(__file__).resolve().parent.parent / "dbc" / "hev.dbc"), strict=True)

FRAME_ID = {m.name: m.frame_id for m in DB.messages}
# the diagnostic frames (DIAG_*, ISO-TP) carry no E2E
DATA_ID = {m.name: m.dbc.attributes["E2EDataId"].value for m in DB.messages if "E2EDataId" in m.dbc.attributes}
CYCLE_MS = {m.name: m.cycle_time for m in DB.messages}
SO_RCVBUFFORCE = 33  # socket.h; not in Python's socket module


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

    @property
    def raw(self):
        """The frame's bytes, as received."""
        return self._data

    def __repr__(self):
        return repr(self.signals())


class Restbus:
    """Plays the plant and the driver for the ECU: every frame the ECU acts on,
    at its DBC cycle time, with a real Profile 11 counter and CRC. Records
    what the ECU sends, decoded with cantools."""

    # Every cyclic plant frame the ECU receives, as the DBC's receivers say
    # (the lockstep tick excepted): a new input in the DBC is played here too.
    # Not the SecOC cryptographic PDUs (no E2E of their own): this restbus
    # has no keys, and an unprovisioned ECU asks for none (#31).
    PLANT = [m.name for m in DB.messages
             if m.senders == ["PLANT"] and "ECU" in m.receivers and m.cycle_time and m.name != "PLANT_Sync"
             and m.name in DATA_ID]

    SYNC = DB.get_message_by_name("PLANT_Sync")
    ACK = DB.get_message_by_name("ECU_SyncAck")
    # What the receiver records: the ECU's commands, its status, its lockstep answer.
    # the ECU's frames, and its diagnostic responses (DIAG_PhysicalResponse)
    DIAG_RESPONSE = DB.get_message_by_name("DIAG_PhysicalResponse").frame_id
    ECU_IDS = (0x200, 0x210, ACK.frame_id, DIAG_RESPONSE)
    DRIVER = "DRIVER_Command"
    OWN_IDS = tuple(FRAME_ID[n] for n in PLANT + [DRIVER])
    # Lockstep: how long a tick waits for its ECU_SyncAck before it counts
    # as unanswered and the next one goes (an ECU that stopped, a chip in
    # reset: simulated time goes on, as it would for the plant's frames).
    ACK_TIMEOUT_S = 0.5

    XCP_RESPONSE = DB.get_message_by_name("XCP_Response").frame_id

    def __init__(self, bus, lockstep=False, xcp=False, extra_ids=()):
        self.bus = bus
        self.lockstep = lockstep
        # XCP_Response's frames (responses, events, DAQ packets) go to
        # xcp_rx, for a test that plays the XCP master (only if asked: a DAQ
        # list is hundreds of frames a second this receiver need not see)
        self.ecu_ids = self.ECU_IDS + ((self.XCP_RESPONSE,) if xcp else ()) + tuple(extra_ids)
        self.xcp_rx = queue.Queue()
        # real time on SocketCAN: the kernel's broadcast manager sends
        self.kernel_timed = not lockstep and isinstance(bus, can.interfaces.socketcan.SocketcanBus)
        # The kernel filters: this socket sees only the ECU's frames, so a
        # flood on the bus cannot starve the restbus itself. (This
        # restbus's own frames are looked at only through a `watch`: a
        # receiver taking 1,000 frames a second under emulation kept the
        # machine busy enough to stall it 25-60 ms, measured.)
        bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in self.ecu_ids])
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
        self._last_plant_tx = 0.0  # time.time() just after the last plant frame went out (thread)
        self.tick_tx = collections.deque(maxlen=100 * HISTORY_S)  # time.time() as each tick's frames had gone out (thread)
        # kernel-timed: when each frame's task ran (time.time(): started;
        # just before and just after it was stopped, or None), and when the
        # plant's tasks were all stopped
        self.runs = {i: [] for i in self.OWN_IDS}
        self.plant_stopped_at = None
        self.ticks_done = 0  # the sender's completed 10 ms ticks
        self.waited_s = 0.0  # lockstep: how long the last wait_for took, simulated s
        self.acked = -1  # lockstep: the last tick the ECU answered
        self.unanswered = 0  # lockstep: ticks whose ECU_SyncAck never came
        self.tolerate_unanswered = False  # set by a test that takes the ECU off the bus
        self.ack_us = collections.deque(maxlen=100 * HISTORY_S)  # lockstep: PLANT_Sync to ECU_SyncAck, us, per answered tick
        self.sync_counter = 0
        self.ack_seen = threading.Condition()
        self.driver_on = True
        self.corrupt = set()  # message names sent with a bad CRC
        self.counters = {}
        self.encoded = {}
        # (the kernel's receive stamp, time.time()'s epoch; name; Decoded): the
        # last HISTORY_S of them (the ECU sends some 600 a second)
        self.rx = collections.deque(maxlen=1000 * HISTORY_S)
        self.rx_count = 0  # frames received, all told
        self.lock = threading.Lock()
        # One writer at a time: on a serial link (the firmware's SLCAN) a
        # line written by a test between the pieces of a frame's partial
        # write would break both
        self.tx_lock = threading.Lock()
        self.stop = threading.Event()
        self.error = None  # what stopped a thread (its exception), for a failure's message
        sender = self._send_lockstep if lockstep else self._send_kernel if self.kernel_timed else self._send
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
        return self._protected(name, self._payload(name, values), c)

    def _payload(self, name, values):
        """`name`'s signals from `values` (a snapshot), encoded. Encoding
        with cantools is the costly part of a tick under emulation: each
        payload is kept per set of values, so a tick with nothing changed
        is look-ups, a table CRC and sends."""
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
        return data

    def _protected(self, name, payload, counter):
        """`payload` as `name`'s frame with `counter` and its CRC (a bad
        one if `name` is in `corrupt`)."""
        data = protect(DATA_ID[name], counter, payload)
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
            names.append(self.DRIVER)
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
                self._last_plant_tx = time.time()
        with self.lock:  # a deque: not iterated while it is appended to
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
                with self.lock:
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

    def _sequence(self, name, values, first_counter):
        """`name`'s payload from `values` as 15 frames, one per Profile 11
        counter from `first_counter` on: the sequence a broadcast-manager
        task cycles through, a frame per period."""
        payload = self._payload(name, values)
        return [self._protected(name, payload, (first_counter + j) % 15) for j in range(15)]

    def _send_kernel(self):
        """Real time on SocketCAN: one broadcast-manager task per cyclic
        frame, at its DBC cycle time, made, changed (new values, a CRC
        spoiled) and stopped as `values`, `plant_on`, `driver_on` and
        `corrupt` say, looked at every 10 ms. A changed payload keeps the
        task's place in its counter sequence (the kernel goes on from its
        current frame). A task made again goes on one past the counter its
        run should have reached (the frames its run's length makes, as an
        estimate: one more, so that a short stop skips a counter rather
        than repeats one; after a stop past the ECU's timeout any counter
        is accepted)."""
        tasks = {}  # name -> [task, first counter, payload key]
        next_counter = {}
        try:
            while not self.stop.is_set():
                values = tuple(self.values.items())
                wanted = (list(self.PLANT) if self.plant_on else []) + ([self.DRIVER] if self.driver_on else [])
                for name in [n for n in tasks if n not in wanted]:
                    run = self.runs[FRAME_ID[name]][-1]
                    run[1] = time.time()  # it ran on schedule until here
                    task, first, _ = tasks.pop(name)
                    task.stop()
                    # TX_DELETE waits for a send in progress: every frame
                    # of the task is stamped before this
                    run[2] = time.time()
                    sent = round((run[1] - run[0]) * 1000 / CYCLE_MS[name])
                    next_counter[name] = (first + sent + 1) % 15
                if not self.plant_on and self.plant_stopped_at is None:
                    self.plant_stopped_at = max((self.runs[FRAME_ID[n]][-1][2] for n in self.PLANT
                                                 if self.runs[FRAME_ID[n]]), default=time.time())
                if self.plant_on:
                    self.plant_stopped_at = None
                for name in wanted:
                    key = (values, name in self.corrupt)
                    if name in tasks:
                        if tasks[name][2] != key:
                            task, first, _ = tasks[name]
                            task.modify_data(self._sequence(name, values, first))
                            tasks[name][2] = key
                        continue
                    first = next_counter.get(name, 0)
                    # kept here, not by the bus (which would stop it again at shutdown)
                    task = self.bus.send_periodic(self._sequence(name, values, first), CYCLE_MS[name] / 1000,
                                                  store_task=False)
                    tasks[name] = [task, first, key]
                    self.runs[FRAME_ID[name]].append([time.time(), None, None])
                self.ticks_done += 1
                self.stop.wait(0.01)
        finally:
            for task, _, _ in tasks.values():
                task.stop()

    def watch(self):
        """A look at this restbus's own frames as the kernel sent them
        (kernel-timed only): a second socket that takes them from now on,
        held in its receive queue (4 MiB, some seconds of them) and read
        only when asked (`Watch.stamps`), so that watching costs the
        (emulated) machine nothing while a reaction is being timed."""
        assert self.kernel_timed, "a watch looks at the broadcast manager's frames: SocketCAN in real time"
        return Watch(self.bus.channel, self.OWN_IDS)

    def plant_silent_since(self, watch):
        """Once the plant has been stopped (`plant_on` False): when its
        silence began, as the ECU sees it: the kernel's stamp of the oldest
        last frame among the plant's fastest frames (10 ms; their 30 ms
        timeouts are the first to run out), every frame sent before the
        stop read first (a driver frame stamped after it has come)."""
        end = time.monotonic() + 2.0
        while self.plant_stopped_at is None:
            if time.monotonic() > end:
                raise AssertionError(f"the plant's frames did not stop ({self.account()})")
            time.sleep(0.005)
        stamps = watch.stamps(until=self.plant_stopped_at)
        fastest = min(CYCLE_MS[n] for n in self.PLANT)
        last = [stamps[FRAME_ID[n]][-1] for n in self.PLANT if CYCLE_MS[n] == fastest and stamps[FRAME_ID[n]]]
        assert last, "no plant frame was seen before the plant stopped"
        return min(last)

    @property
    def last_plant_tx(self):
        """A thread sender: time.time() just after its last tick's plant
        frames went out (kernel-timed: `plant_silent_since`)."""
        return self._last_plant_tx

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
            if msg is None:
                continue
            if msg.arbitration_id not in self.ecu_ids:
                continue
            if msg.arbitration_id == self.XCP_RESPONSE:
                self.xcp_rx.put((msg.timestamp, bytes(msg.data)))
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
                self.rx_count += 1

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
        with self.lock:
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

    def tx_late_ms(self, t0, t1, watch=None):
        """How late, at worst, this restbus's frames went out within
        [t0, t1] (time.time()'s clock), ms past their cycle: how long the
        sender stalled there. A thread sender: the longest time between two
        ticks (the edges included) less the 10 ms tick. Kernel-timed, from
        a `watch` opened before t0: for each frame, the longest time
        between two of its stamps on the bus (the edges of the window and
        of the task's run included) less its cycle time: a late hrtimer,
        i.e. the whole machine stalled."""
        if watch is None:
            with self.lock:
                ts = [t for t in self.tick_tx if t0 <= t <= t1]
            ts = [t0] + ts + [t1]
            return max(1000 * (b - a) for a, b in zip(ts, ts[1:])) - 10
        assert watch.opened_at <= t0, "the watch opened after the window began"
        stamps = watch.stamps(until=t1)
        late = 0.0
        for name in self.PLANT + [self.DRIVER]:
            i = FRAME_ID[name]
            for start, stop, _ in self.runs[i]:
                lo, hi = max(t0, start), min(t1, stop if stop is not None else t1)
                if lo >= hi:
                    continue
                own = stamps[i]
                inside = own[bisect.bisect_right(own, lo):bisect.bisect_left(own, hi)]
                ts = [lo] + inside + [hi]
                late = max(late, max(1000 * (b - a) for a, b in zip(ts, ts[1:])) - CYCLE_MS[name])
        return late

    def last_before(self, t0, name="ECU_ActuatorCommand"):
        """The last `name` frame stamped before `t0`, decoded (None if none)."""
        with self.lock:
            return next((d for t, n, d in reversed(self.rx) if n == name and t <= t0), None)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(1)


class Watch:
    """This restbus's own frames on a socket of their own, read only when
    asked: the kernel stamps and queues them meanwhile. A context manager."""

    RCVBUF = 4 << 20

    def __init__(self, channel, ids):
        self.bus = can.interface.Bus(interface="socketcan", channel=channel, receive_own_messages=False,
                                     can_filters=[{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids])
        try:  # past rmem_max as root (the VM), else as much as it allows
            self.bus.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, self.RCVBUF)
        except OSError:
            self.bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.RCVBUF)
        self.opened_at = time.time()  # every frame it holds was stamped after this
        self.seen = {i: [] for i in ids}
        self.latest = 0.0

    def stamps(self, until, timeout=2.0):
        """The kernel's stamps of each frame ID taken so far, read until a
        frame stamped after `until` has come (all frames before it are then
        in: one queue, in order)."""
        end = time.monotonic() + timeout
        while self.latest <= until:
            if time.monotonic() > end:
                raise AssertionError(f"no frame of the restbus's stamped after {until:.3f} within {timeout} s")
            msg = self.bus.recv(0.05)
            # (a frame of another ID may be queued between the socket's
            # bind and its filters)
            if msg is not None and msg.arbitration_id in self.seen:
                self.seen[msg.arbitration_id].append(msg.timestamp)
                self.latest = msg.timestamp
        return self.seen

    def close(self):
        self.bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
