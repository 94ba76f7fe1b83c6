"""The Rust side of the DBC checked against independent peers: cantools
(DBC parsing, encoding, decoding), crccheck (CRC-8 SAE J1850) and
python-can (candump log reading)."""
import json
import logging
import random
import subprocess
import warnings

import can
import pytest
import cantools

import p11
from conftest import DBC

RANDOM_VALUES_PER_MESSAGE = 300


def p11_crc(data_id: int, payload: bytes) -> int:
    return p11.crc(data_id, payload)


def test_cantools_parses_the_dbc_without_warnings(caplog):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with caplog.at_level(logging.WARNING):
            db = cantools.database.load_file(str(DBC), strict=True)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(db.messages) == 27
    diag = [m for m in db.messages if m.name.startswith("DIAG_")]
    # SecOC (#31): a cryptographic PDU after each secured frame, and the
    # freshness master's sync; no E2E of their own (the MAC covers them)
    secoc = [m for m in db.messages if m.name.endswith("Auth") or m.name == "ECU_FreshnessSync"]
    pairs = {m.name[: -len("Auth")]: m for m in secoc if m.name.endswith("Auth")}
    assert sorted(pairs) == ["DRIVER_Command", "ECU_ActuatorCommand", "ECU_MgCommand", "PLANT_Battery"]
    for name, pdu in pairs.items():
        authentic = db.get_message_by_name(name)
        assert pdu.senders == authentic.senders and pdu.cycle_time == authentic.cycle_time, name
        assert pdu.frame_id > authentic.frame_id, f"{pdu.name} must lose arbitration to {name}: it follows it"
        assert [(s.name, s.start, s.length) for s in pdu.signals] == [
            ("MessageLink", 0, 4), ("FreshnessValue", 8, 8), ("Authenticator", 16, 24)], name
        assert "E2EDataId" not in pdu.dbc.attributes and "SecOC" in pdu.comment, name
        assert "key" in pdu.comment and "never in this file" in pdu.comment, name
    sync = db.get_message_by_name("ECU_FreshnessSync")
    assert [(s.name, s.start, s.length) for s in sync.signals] == [
        ("TripCounter", 0, 16), ("ResetCounter", 16, 24), ("Authenticator", 40, 24)]
    assert sync.cycle_time == 1000 and "E2EDataId" not in sync.dbc.attributes
    # XCP on CAN (ASAM MCD-1 XCP, Part 3): one ID each way, event frames
    # without E2E (the packets are XCP's), named in the A2L's XCP_ON_CAN
    xcp = [m for m in db.messages if m.name.startswith("XCP_")]
    assert [(m.frame_id, m.senders) for m in xcp] == [(0x7F0, ["CALTOOL"]), (0x7F1, ["ECU"])]
    for m in xcp:
        assert "E2EDataId" not in m.dbc.attributes, m.name
        assert m.dbc.attributes["GenMsgSendType"].value == 1, m.name
        assert "ASAM MCD-1 XCP" in m.comment or "XCP on CAN" in m.comment, m.name
        assert [s.name.split("_")[1] for s in m.signals] == ["Pid"] + [f"Byte{k}" for k in range(1, 8)]
    # ISO-TP's normal addressing, the OBD IDs (ISO 15765-4): physical
    # 0x7E0/0x7E8, functional 0x7DF; event frames without E2E (an ISO-TP
    # frame's bytes are the transport's)
    assert sorted(m.frame_id for m in diag) == [0x7DF, 0x7E0, 0x7E8]
    for m in diag:
        assert "E2EDataId" not in m.dbc.attributes, m.name
        assert m.dbc.attributes["GenMsgSendType"].value == 1, m.name
        assert "ISO 15765-2" in m.comment and "ISO 14229-1" in m.comment, m.name
        assert [s.name.split("_")[1] for s in m.signals] == ["PciLow", "FrameType"] + [f"Byte{k}" for k in range(1, 8)]
    assert {r for m in diag for s in m.signals for r in s.receivers} == {"ECU", "TESTER"}
    for m in db.messages:
        if m in diag or m in xcp:
            continue
        assert m.cycle_time is not None and m.cycle_time > 0, m.name
        if m in secoc:
            continue
        assert m.dbc.attributes["E2EDataId"].value > 0, m.name
        assert m.comment, m.name
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment"
            assert s.minimum is not None and s.maximum is not None


def test_prs_profile11_example_with_an_independent_crc():
    assert p11_crc(0x123, bytes(8)) == 0xCC
    assert p11_crc(0x123, bytes([0, 1, 0, 0, 0, 0, 0, 0])) == 0x91


def random_value(sig, rng):
    if sig.choices:
        return rng.choice(list(sig.choices.values()))
    lo, hi = sig.minimum, sig.maximum
    raw_lo = round((lo - sig.offset) / sig.scale)
    raw_hi = round((hi - sig.offset) / sig.scale)
    raw = rng.randint(int(raw_lo), int(raw_hi))
    v = raw * sig.scale + sig.offset
    return min(max(v, lo), hi)


def test_rust_decodes_what_cantools_encodes(hev, db):
    rng = random.Random(1234)
    lines, expected = [], []
    for m in db.messages:
        for _ in range(RANDOM_VALUES_PER_MESSAGE):
            values = {s.name: random_value(s, rng) for s in m.signals}
            data = m.encode(values, strict=True)
            lines.append(f"(1.000000) vcan0 {m.frame_id:03X}#{data.hex().upper()}")
            expected.append((m, data, values))
    out = subprocess.run([hev, "decode", "--json"], input="\n".join(lines), capture_output=True, text=True, check=True)
    rows = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(rows) == len(expected)
    for row, (m, data, values) in zip(rows, expected):
        assert row["name"] == m.name and row["id"] == m.frame_id
        back = m.decode(data, decode_choices=True)
        for name, want in back.items():
            got = row["signals"][name]
            if isinstance(want, str) or hasattr(want, "name"):
                assert got == str(want), (m.name, name, got, want)
            else:
                sig = m.get_signal_by_name(name)
                assert abs(got - float(want)) <= abs(sig.scale) * 1e-6 + 1e-9, (m.name, name, got, want)


def test_rust_encodes_what_cantools_encodes_byte_for_byte(hev, db):
    rng = random.Random(4321)
    requests, expected = [], []
    for m in db.messages:
        for _ in range(RANDOM_VALUES_PER_MESSAGE):
            values = {s.name: random_value(s, rng) for s in m.signals}
            expected.append(m.encode(values, strict=True))
            requests.append(json.dumps({"name": m.name, "signals": {k: (str(v) if isinstance(v, str) or hasattr(v, "name") else v) for k, v in values.items()}}))
    out = subprocess.run([hev, "encode"], input="\n".join(requests), capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert len(lines) == len(expected)
    for line, want, req in zip(lines, expected, requests):
        data = bytes.fromhex(line.split("#", 1)[1])
        assert data == want, (req, data.hex(), want.hex())


def test_encoder_refuses_bad_values_with_a_reason(hev):
    reqs = [
        {"name": "DRIVER_Command", "signals": {"ThrottlePedal": 100.5}},
        {"name": "DRIVER_Command", "signals": {"ModeRequest": "TURBO"}},
        {"name": "NOPE", "signals": {}},
        {"name": "DRIVER_Command", "signals": {"Nope": 1}},
    ]
    out = subprocess.run([hev, "encode"], input="\n".join(map(json.dumps, reqs)) + "\nnot json", capture_output=True, text=True)
    # any refused line makes the run fail, with the count on stderr
    assert out.returncode == 1, out
    assert "5 line(s) not encoded" in out.stderr
    lines = out.stdout.splitlines()
    assert "ThrottlePedal: 100.5 outside [0, 100]" in lines[0]
    assert "TURBO" in lines[1]
    assert "no message" in lines[2]
    assert "no signal" in lines[3]
    assert lines[4].startswith("line 5:")


def test_cantools_and_python_can_read_the_rigs_trace(hev, db, tmp_path):
    subprocess.run([hev, "run", "synergy", "--out", str(tmp_path), "--log"], check=True, capture_output=True)
    trace = tmp_path / "synergy.log"
    ours = subprocess.run([hev, "decode", "--json", str(trace)], capture_output=True, text=True, check=True)
    rows = [json.loads(x) for x in ours.stdout.splitlines()]
    msgs = list(can.LogReader(str(trace)))
    assert len(msgs) == len(rows) > 10000
    for msg, row in zip(msgs[::7], rows[::7]):
        m = db.get_message_by_frame_id(msg.arbitration_id)
        assert m.name == row["name"]
        decoded = m.decode(msg.data, decode_choices=True, scaling=True)
        for name, v in decoded.items():
            got = row["signals"][name]
            if isinstance(v, (int, float)) and not hasattr(v, "name"):
                assert abs(got - v) <= abs(m.get_signal_by_name(name).scale) * 1e-6 + 1e-9, (m.name, name)
            else:
                assert got == str(v)
        # every frame the rig sends carries a valid Profile 11 CRC
        data_id = m.dbc.attributes["E2EDataId"].value
        assert msg.data[0] == p11_crc(data_id, bytes(msg.data)), m.name
        # and cantools re-encodes it to the same bytes
        assert m.encode(m.decode(msg.data, decode_choices=False), strict=True, scaling=True) == bytes(msg.data)
        assert "e2e_error" not in row and "range_error" not in row


def test_decoder_reports_bad_input_without_crashing(hev):
    lines = [
        "(1.000000) vcan0 7FF#00",  # unknown ID
        "(1.000000) vcan0 00000300#0000000000000000",  # extended, same number as PLANT_Engine
        "(1.000000) vcan0 300#0000",  # wrong DLC
        "garbage",
        "(1.000000) vcan0 300#0000000000000000",  # bad CRC
        "(1.000000) vcan0 100#0000FF0F00000000",  # throttle out of range
    ]
    out = subprocess.run([hev, "decode", "--json"], input="\n".join(lines), capture_output=True, text=True)
    # four lines are not decoded (the bad CRC and the range are flagged, not refused)
    assert out.returncode == 1, out
    assert "4 line(s) not decoded" in out.stderr
    rows = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(rows) == 6
    assert "unknown ID" in rows[0]["error"]
    # one bad line is enough to fail; a UTF-8 character inside the data is an error, not a panic
    ok = subprocess.run([hev, "decode"], input="(1.000000) vcan0 7FF#00\n", capture_output=True, text=True)
    assert ok.returncode == 1 and "1 line(s) not decoded" in ok.stderr
    utf = subprocess.run([hev, "decode"], input="(1.000000) vcan0 123#0\u00e90\n", capture_output=True, text=True)
    assert utf.returncode == 1 and "not hex" in utf.stdout and "panicked" not in utf.stderr, utf
    assert "extended" in rows[1]["error"]
    assert "2 data bytes" in rows[2]["error"]
    assert "expected '('" in rows[3]["error"]
    assert "CRC" in rows[4]["e2e_error"]
    assert "ThrottlePedal" in rows[5]["range_error"]


def test_cantools_decode_command_and_logconvert_read_the_trace(hev, tmp_path):
    import sys

    subprocess.run([hev, "run", "recharge", "--out", str(tmp_path), "--log"], check=True, capture_output=True)
    trace = tmp_path / "recharge.log"
    n = sum(1 for _ in open(trace))
    # the cantools command-line decoder (it reads candump lines)
    out = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DBC)], stdin=open(trace), capture_output=True,
                         text=True, check=True)
    assert out.stdout.count("ECU_ActuatorCommand(") > 1000
    assert "CmdActiveMode: CHARGING" in out.stdout
    assert "Unknown frame id" not in out.stdout
    # python-can's converter to ASC and BLF, read back
    for ext, reader in [("asc", can.ASCReader), ("blf", can.BLFReader)]:
        dst = tmp_path / f"recharge.{ext}"
        subprocess.run([sys.executable, "-m", "can.logconvert", str(trace), str(dst)], check=True, capture_output=True)
        back = list(reader(str(dst)))
        assert len(back) == n, ext
        assert bytes(back[-1].data) == bytes(list(can.LogReader(str(trace)))[-1].data)
    # The trace carries absolute time (default: the run's start), so the ASC
    # header carries today's date, not 1970's.
    import datetime
    today = datetime.datetime.now()
    head = (tmp_path / "recharge.asc").read_text().splitlines()[:3]
    assert any(line.startswith("date ") and today.strftime("%b") in line and str(today.year) in line for line in head), head
    # every frame has its own timestamp, in send order, on channel vcan0
    msgs = list(can.LogReader(str(trace)))
    stamps = [m.timestamp for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert abs(stamps[0] - today.timestamp()) < 3600
    assert {m.channel for m in msgs} == {"vcan0"}


def test_encode_e2e_protects_every_frame_as_the_ecu_and_profile_11_expect(hev, db):
    """`hev encode --e2e | hev decode`: every frame E2E-valid, its CRC equal to
    the independent Profile 11 implementation, one counter sequence per
    message. Without --e2e the same frames are flagged."""
    reqs = []
    for i in range(40):
        reqs.append({"name": "DRIVER_Command", "signals": {"ThrottlePedal": i % 100, "KeyOn": "ON"}})
        if i % 3 == 0:
            reqs.append({"name": "PLANT_Battery", "signals": {"BatterySoc": 50.0 + i}})
    text = "\n".join(map(json.dumps, reqs))
    enc = subprocess.run([hev, "encode", "--e2e"], input=text, capture_output=True, text=True, check=True)
    dec = subprocess.run([hev, "decode", "--json"], input=enc.stdout, capture_output=True, text=True, check=True)
    rows = [json.loads(x) for x in dec.stdout.splitlines()]
    assert len(rows) == len(reqs) and all("e2e_error" not in r for r in rows), rows[:3]
    counters = {}
    for line in enc.stdout.splitlines():
        frame = line.split()[-1]
        msg_id, data = int(frame.split("#")[0], 16), bytes.fromhex(frame.split("#")[1])
        m = db.get_message_by_frame_id(msg_id)
        assert data[0] == p11.crc(m.dbc.attributes["E2EDataId"].value, data), m.name
        counters.setdefault(msg_id, []).append(data[1] & 0x0F)
    for msg_id, seq in counters.items():
        assert seq == [k % 15 for k in range(len(seq))], (hex(msg_id), seq[:20])
    plain = subprocess.run([hev, "encode"], input=text, capture_output=True, text=True, check=True)
    dec = subprocess.run([hev, "decode", "--json"], input=plain.stdout, capture_output=True, text=True, check=True)
    assert all("e2e_error" in json.loads(x) for x in dec.stdout.splitlines()[1:])


def test_the_python_e2e_helper_protects_frames_hev_decode_accepts(hev, db, tmp_path):
    """python/hev_e2e.py, as a restbus script would use it: python-can
    Messages protected with one counter sequence per message pass the rig's
    own E2E check in `hev decode`; a flipped byte is caught by both."""
    from p11 import Protector

    e2e = Protector(db)
    msgs = []
    for i in range(30):
        for name, sig in (("DRIVER_Command", {"ThrottlePedal": i, "KeyOn": "ON"}), ("DRIVER_Environment", {"RoadGrade": i / 10})):
            m = db.get_message_by_name(name)
            full = {s.name: 0 for s in m.signals}
            full.update(sig)
            raw = can.Message(arbitration_id=m.frame_id, is_extended_id=False, data=m.encode(full, strict=True))
            msgs.append(e2e.protect(raw))
    assert all(e2e.crc_ok(m) for m in msgs)
    assert [m.data[1] & 0x0F for m in msgs[0::2]][:16] == [*range(15), 0], "one counter sequence per message"
    lines = "".join(f"({k}.000000) vcan0 {m.arbitration_id:03X}#{bytes(m.data).hex().upper()}\n" for k, m in enumerate(msgs))
    out = subprocess.run([hev, "decode", "--json"], input=lines, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    rows = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(rows) == len(msgs) and not [r for r in rows if "e2e_error" in r], rows[:3]
    bad = bytearray(msgs[5].data)
    bad[3] ^= 0x01
    flipped = can.Message(arbitration_id=msgs[5].arbitration_id, is_extended_id=False, data=bytes(bad))
    assert not e2e.crc_ok(flipped)
    line = f"(0.000000) vcan0 {flipped.arbitration_id:03X}#{bytes(flipped.data).hex().upper()}\n"
    out = subprocess.run([hev, "decode", "--json"], input=line, capture_output=True, text=True)
    assert "CRC mismatch" in json.loads(out.stdout)["e2e_error"]
    with pytest.raises(KeyError, match="0x7FF is not a message"):
        e2e.protect(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=bytes(8)))


def test_the_restbus_table_crc_is_profile_11s():
    """tests/restbus.py protects its frames with a table-driven CRC (a
    real-time sender's budget); it must equal p11's (crccheck) on every
    counter and on random data IDs and payloads, and a corrupted byte must
    change it."""
    import restbus  # noqa: PLC0415

    rng = random.Random(11)
    for _ in range(2000):
        data_id, counter = rng.randrange(1 << 16), rng.randrange(15)
        payload = bytes(rng.randrange(256) for _ in range(8))
        got = restbus.protect(data_id, counter, payload)
        assert got == p11.protect(data_id, counter, payload), (hex(data_id), counter, payload.hex())
        flipped = bytes([got[0], got[1], got[2] ^ 0x01]) + got[3:]
        assert restbus.protect(data_id, counter, flipped)[0] != got[0]
