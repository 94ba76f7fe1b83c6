"""XCP on CAN (#30) with the peers a calibration engineer has: pyxcp as the
master (tests/vcan/xcp_peer.py, in its own process), the A2L `hev a2l`
writes read by pya2ldb for every address."""
import collections
import json
import os
import pathlib
import subprocess
import sys
import time

import pytest

from conftest import HEV

HERE = pathlib.Path(__file__).resolve().parent
TYPES = {"UBYTE": "U8", "UWORD": "U16", "ULONG": "U32", "FLOAT32_IEEE": "F32"}
LAYOUTS = {"RL_UBYTE": "U8", "RL_UWORD": "U16", "RL_ULONG": "U32", "RL_FLOAT32": "F32"}

A2l = collections.namedtuple("A2l", "path measurements characteristics epk")


@pytest.fixture(scope="module")
def a2l(tmp_path_factory):
    """`hev a2l`, parsed by pya2ldb: every MEASUREMENT and CHARACTERISTIC
    with its address, extension and type, and the EPK."""
    import pya2l
    from pya2l import model
    path = tmp_path_factory.mktemp("a2l") / "hevrig.a2l"
    subprocess.run([str(HEV), "a2l", "-o", str(path)], check=True)
    s = pya2l.import_a2l(str(path), in_memory=True, remove_existing=True)
    meas = {m.name: {"name": m.name, "addr": m.ecu_address.address, "ext": m.ecu_address_extension.extension,
                     "type": TYPES[m.datatype]} for m in s.query(model.Measurement)}
    chars = {c.name: {"addr": c.address, "ext": c.ecu_address_extension.extension,
                      "type": LAYOUTS[getattr(c.deposit, "name", c.deposit)], "min": c.lowerLimit, "max": c.upperLimit}
             for c in s.query(model.Characteristic)}
    return A2l(path, meas, chars, s.query(model.ModPar).first().epk.identifier)


def peer(plan, tmp_path, timeout=240):
    """Runs pyxcp on `plan`; what it saw."""
    p, o = tmp_path / "plan.json", tmp_path / "peer-out.json"
    p.write_text(json.dumps(plan))
    o.unlink(missing_ok=True)
    r = subprocess.run([sys.executable, str(HERE / "xcp_peer.py"), "-c", str(HERE / "xcp_conf.py")],
                       env={**os.environ, "HEV_XCP_PLAN": str(p), "HEV_XCP_OUT": str(o)}, capture_output=True,
                       text=True, timeout=timeout, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return json.loads(o.read_text())


def test_pyxcp_connects_reads_the_epk_of_the_a2l_and_uploads_a_measurement_at_its_address(restbus, a2l, tmp_path):
    assert len(a2l.measurements) >= 20, list(a2l.measurements)
    restbus.values["BatterySoc"] = 61.5
    restbus.wait_for(lambda d: True)
    time.sleep(0.2)
    out = peer({"steps": [{"do": "upload", **a2l.measurements["Soc"]},
                          {"do": "upload", **a2l.measurements["ActiveMode"]}]}, tmp_path)
    assert (out["byte_order"].endswith("INTEL"), out["max_cto"], out["max_dto"]) == (True, 8, 8), out
    assert out["epk"] == a2l.epk, (out["epk"], a2l.epk)
    assert out["a2l_name"] == "hevrig"
    soc, mode_ = out["steps"]
    assert soc["ok"] and soc["value"] == 61.5, soc
    assert mode_["ok"] and mode_["value"] == 2, "CHARGING (ActiveMode's value 2)"


# Not here yet (#30 goes on): the download, the pages and the store
# through pyxcp (written, red at its first run in the VM, not yet
# diagnosed), and pyxcp's DAQ (0.29.20): six values at 10 ms crashed its
# process (SIGSEGV in its extension) under the VM, three values ran (3 s,
# each sample 10 ms after the last on the slave's stamps). The same
# behaviour is shown in process by ecu/tests/xcp.rs (21 values, every ODT,
# stamps 10 ms apart; download, pages, store and restart).
