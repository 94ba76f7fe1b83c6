"""`hev report --from TRACE`: a recorded trace decoded with the DBC and
plotted, with each message's traffic. The counts and periods are checked
against python-can's own reading of the same trace."""
import collections
import csv
import subprocess

import can


def test_report_from_a_trace_counts_what_python_can_reads(hev, tmp_path):
    subprocess.run([hev, "run", "recharge", "--out", str(tmp_path), "--log"], check=True, capture_output=True)
    trace = tmp_path / "recharge.log"
    msgs = list(can.LogReader(str(trace)))
    # a line that is not a frame and a frame of no DBC message, as a bench trace may hold
    with open(trace, "a") as f:
        f.write("not a candump line\n(1765000099.000000) vcan0 7FF#00\n")
    r = subprocess.run([hev, "report", "--from", str(trace), "--out", str(tmp_path / "rep")], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert "2 line(s) not decoded" in r.stderr and "not in the DBC" not in r.stderr, r.stderr
    assert "7FF: unknown" in r.stderr.replace("ID ", ""), r.stderr
    assert (tmp_path / "rep" / "trace.png").stat().st_size > 10_000
    by_id = collections.defaultdict(list)
    for m in msgs:
        by_id[m.arbitration_id].append(m.timestamp)
    rows = {int(x["id"], 16): x for x in csv.DictReader(open(tmp_path / "rep" / "traffic.csv"))}
    assert set(rows) == set(by_id)
    for i, ts in by_id.items():
        x = rows[i]
        assert int(x["count"]) == len(ts), x
        period = 1000 * (ts[-1] - ts[0]) / (len(ts) - 1)
        assert abs(float(x["mean_period_ms"]) - period) < 1e-3, (x, period)
        # in process every message keeps its DBC cycle time
        assert abs(float(x["mean_period_ms"]) - int(x["dbc_cycle_ms"])) < 0.01, x
        assert int(x["e2e_failures"]) == 0, x


def test_report_from_a_bad_trace_says_why(hev, tmp_path):
    r = subprocess.run([hev, "report", "--from", str(tmp_path / "nosuch.log"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "nosuch.log" in r.stderr, r.stderr
    junk = tmp_path / "junk.log"
    junk.write_text("hello\n(1.000000) vcan0 123#00\n")
    r = subprocess.run([hev, "report", "--from", str(junk), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 1 and "no frame of the DBC" in r.stderr and "panicked" not in r.stderr, r.stderr
