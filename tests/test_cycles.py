"""Drive cycles as a user meets them: `hev cycles` prints the table and
writes a CSV that other tools read; `hev run FILE.csv` follows any trace; a
bad trace is refused naming its file and line (exit 2)."""
import csv
import subprocess


def test_cycles_table_and_csv(hev, tmp_path):
    r = subprocess.run([hev, "cycles", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "EPA combined (55 % city, 45 % highway), hybrid" in r.stdout, r.stdout
    rows = list(csv.DictReader(open(tmp_path / "cycles.csv")))
    by = {(x["cycle"], x["powertrain"]): x for x in rows}
    cars = ("hybrid", "hybrid-ecms", "conventional")
    assert set(by) == {(c, p) for c in ("udds", "hwfet", "epa-combined") for p in cars}
    for c, km in (("udds", 11.99), ("hwfet", 16.51)):
        for p in cars:
            x = by[(c, p)]
            assert abs(float(x["distance_km"]) - km) < 0.1, x
            assert int(x["tracking_violations"]) == 0, x
            # L/100 km and km/L are one figure two ways
            assert abs(float(x["km_per_l"]) * float(x["l_per_100km"]) - 100.0) < 0.1, x
    # the combined figure, recomputed here from the per-cycle rows
    for p in cars:
        want = 0.55 * float(by[("udds", p)]["l_per_100km"]) + 0.45 * float(by[("hwfet", p)]["l_per_100km"])
        assert abs(float(by[("epa-combined", p)]["l_per_100km"]) - want) < 2e-3, (p, want)
    # the hybrid stops its engine at UDDS's stops; the conventional car never does
    assert float(by[("udds", "hybrid")]["share_engine_stop"]) > 0.1
    assert float(by[("udds", "conventional")]["share_engine_stop"]) == 0.0
    assert float(by[("udds", "hybrid")]["corrected_l_per_100km"]) < float(by[("udds", "conventional")]["corrected_l_per_100km"])


def test_run_follows_a_trace_file(hev, tmp_path):
    trace = tmp_path / "hill.csv"
    trace.write_text("time_s,speed_mps\n0,0\n5,0\n15,10\n40,10\n50,0\n60,0\n")
    r = subprocess.run([hev, "run", str(trace), "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "hill: EPA tolerance" in r.stdout and "0 violations" in r.stdout, r.stdout
    rows = list(csv.DictReader(open(tmp_path / "hill.csv")))
    assert abs(float(rows[-1]["time_s"]) - 60.0) < 1e-9
    assert max(float(x["vehicle_speed_kph"]) for x in rows) > 34.0


def test_bad_traces_name_the_file_and_line(hev, tmp_path):
    cases = {
        "back.csv": ("time_s,speed_mps\n0,0\n1,1\n1,2\n", ":4: time 1 s does not increase"),
        "neg.csv": ("time_s,speed_mps\n0,0\n1,-1\n", ":3: negative speed"),
        "nan.csv": ("time_s,speed_mps\n0,0\n1,nan\n", ":3: `speed_mps` is not finite"),
        "col.csv": ("time_s,speed_kph\n0,0\n1,1\n", ":1: missing column `speed_mps`"),
        "empty.csv": ("", ":0: empty file"),
    }
    for name, (text, want) in cases.items():
        p = tmp_path / name
        p.write_text(text)
        for cmd in (["run", str(p)], ["cycles", str(p)]):
            r = subprocess.run([hev, *cmd, "--out", str(tmp_path / "o")], capture_output=True, text=True)
            assert r.returncode == 2, (cmd, r.stdout, r.stderr)
            assert f"{p}{want}" in r.stderr, (cmd, r.stderr)
            assert "panicked" not in r.stderr
