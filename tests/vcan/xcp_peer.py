"""pyxcp, the XCP master calibration tools are built on, against `hev ecu`
on vcan0 (#30). tests/vcan/test_xcp.py runs it in a process of its own
(pyxcp's configuration reads the command line: `-c xcp_conf.py`). What
to do comes in a JSON plan (HEV_XCP_PLAN: addresses from the A2L, parsed
by pya2ldb in the test), what it saw goes out as JSON (HEV_XCP_OUT)."""
import json
import os
import struct
import sys
import time

from pyxcp.cmdline import ArgumentParser
from pyxcp.daq_stim import DaqList, DaqToCsv
from pyxcp.types import XcpResponseError

FMT = {"U8": "<B", "U16": "<H", "U32": "<I", "F32": "<f"}


def error_of(e):
    code = e.get_error_code()
    return getattr(code, "name", str(code))


def main():
    with open(os.environ["HEV_XCP_PLAN"]) as f:
        plan = json.load(f)
    out = {"steps": []}
    policy = None
    if "daq" in plan:
        meas = [(m["name"], m["addr"], m["ext"], m["type"]) for m in plan["daq"]]
        # pyxcp's own online policy: a CSV per DAQ list (task_10ms.csv in
        # the working folder), a line per sample: pyxcp's receive time (ns),
        # the slave's timestamp (ns), the values
        policy = DaqToCsv([DaqList(name="task_10ms", event_num=0, stim=False, enable_timestamps=True,
                                   measurements=meas, priority=0, prescaler=1)])
    with ArgumentParser(description="hev XCP peer").run(policy=policy) as x:
        x.connect()
        out["byte_order"] = str(x.slaveProperties.byteOrder)
        out["max_cto"], out["max_dto"] = x.slaveProperties.maxCto, x.slaveProperties.maxDto
        out["epk"] = x.identifier(0)
        out["a2l_name"] = x.identifier(1)
        for step in plan["steps"]:
            did = {"do": step["do"]}
            try:
                if step["do"] == "upload":
                    raw = x.shortUpload(struct.calcsize(FMT[step["type"]]), step["addr"], step["ext"])
                    did["value"] = struct.unpack(FMT[step["type"]], bytes(raw))[0]
                elif step["do"] == "download":
                    x.setMta(step["addr"], step["ext"])
                    x.download(struct.pack(FMT[step["type"]], step["value"]))
                elif step["do"] == "page":
                    x.setCalPage(0x02, 0, step["page"])
                elif step["do"] == "store":
                    x.setRequest(0x01, 0)
                elif step["do"] == "daq":
                    policy.setup()
                    policy.start()
                    time.sleep(step["seconds"])
                    policy.stop()
                    policy.finalize()
                    with open("task_10ms.csv") as f:
                        next(f)
                        did["rows"] = [[0, *(float(v) for v in line.split(","))] for line in f if line.strip()]
                did["ok"] = True
            except XcpResponseError as e:
                did["ok"], did["error"] = False, error_of(e)
            out["steps"].append(did)
        x.disconnect()
    with open(os.environ["HEV_XCP_OUT"], "w") as f:
        json.dump(out, f)
    # pyxcp's listener threads can keep the interpreter from exiting
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
