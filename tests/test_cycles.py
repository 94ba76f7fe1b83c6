"""Drive cycles as a user meets them: `hev cycles` prints the table and
writes a CSV that other tools read; `hev run FILE.csv` follows any trace; a
bad trace is refused naming its file and line (exit 2)."""
import csv
import json
import math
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
    # the drivability figures, recomputed here from each run's samples CSV
    # by an implementation of their definitions apart from the Rust one
    record = json.load(open(tmp_path / "cycles.json"))
    for run in record["runs"]:
        d = run["result"]["drivability"]
        mine = drivability(tmp_path / run["samples_csv"])
        name = run["samples_csv"]
        assert abs(mine["peak_jerk_mps3"] - d["peak_jerk_mps3"]) < 1e-6 * max(1.0, d["peak_jerk_mps3"]), (name, mine, d)
        assert abs(mine["peak_jerk_time_s"] - d["peak_jerk_time_s"]) < 1e-6, (name, mine, d)
        assert abs(mine["reverse_s"] - d["reverse_s"]) < 1e-6, (name, mine, d)
        apps = d["band_applications"]
        assert len(apps) == len(mine["applications"]), (name, len(apps), len(mine["applications"]))
        for a, (band, t, slip, e) in zip(apps, mine["applications"]):
            assert (a["band"], round(a["time_s"], 6), round(a["slip_rpm"], 6)) == (band, round(t, 6), round(slip, 6)), (name, a)
            # the CSV's values are printed to 17 digits, the energy summed anew
            assert abs(a["friction_energy_j"] - e) < 1e-6 * max(1.0, e), (name, a, e)
        row = by[(run["result"]["cycle"], run["result"]["powertrain"])]
        assert abs(float(row["peak_jerk_mps3"]) - d["peak_jerk_mps3"]) < 0.01, row


def drivability(path):
    """sim/src/drivability.rs's definitions: jerk as the speed's second
    difference at 0.1 s spacing; backwards below -0.01 m/s; each band
    application from its force rising above 1 N, its slip the stopped
    element's speed then, its friction energy the trapezoidal integral of
    |T·ω| while applied."""
    rows = list(csv.DictReader(open(path)))
    t = [float(r["time_s"]) for r in rows]
    v = [float(r["vehicle_speed_kph"]) / 3.6 for r in rows]
    dt = t[1] - t[0]
    h = round(0.1 / dt)
    span = h * dt
    jerk = [(v[k + h] - 2 * v[k] + v[k - h]) / span**2 if h <= k < len(v) - h else 0.0 for k in range(len(v))]
    peak = 0
    for k in range(len(v)):
        if abs(jerk[k]) > abs(jerk[peak]):
            peak = k
    apps = []
    for band, force, torque, speed in (("sun", "sun_band_force_n", "sun_band_torque_nm", "sun_speed_rpm"),
                                       ("ring", "ring_band_force_n", "ring_band_torque_nm", "ring_speed_rpm")):
        cur = None
        prev = None
        for r in rows:
            applied = float(r[force]) > 1.0
            if applied and cur is None:
                cur = [band, float(r["time_s"]), float(r[speed]), 0.0]
            elif applied:
                p0 = abs(float(prev[torque]) * float(prev[speed]) * math.pi / 30.0)
                p1 = abs(float(r[torque]) * float(r[speed]) * math.pi / 30.0)
                cur[3] += 0.5 * (p0 + p1) * (float(r["time_s"]) - float(prev["time_s"]))
            elif cur is not None:
                apps.append(tuple(cur))
                cur = None
            prev = r
        if cur is not None:
            apps.append(tuple(cur))
    apps.sort(key=lambda a: a[1])
    return {
        "peak_jerk_mps3": abs(jerk[peak]),
        "peak_jerk_time_s": t[peak] if jerk[peak] != 0 else 0.0,
        "reverse_s": sum(1 for x in v if x < -0.01) * dt,
        "applications": apps,
    }


def test_the_plant_step_and_the_time_series_as_asked(hev, tmp_path):
    """#33: `hev cycles` runs the 10 ms plant step unless told otherwise, its
    series at the period and in the format asked (Parquet read by polars),
    or none; the summary is the same whatever the series; the 1 ms reference
    is `--step-ms 1`; a step or a period that is not allowed is a usage
    error naming it."""
    import polars as pl

    def cycles(out, *args):
        r = subprocess.run([hev, "cycles", "udds", "--out", str(tmp_path / out), *args], capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        return r, {x["powertrain"]: x for x in csv.DictReader(open(tmp_path / out / "cycles.csv"))}

    r, parquet = cycles("p", "--series", "parquet", "--sample-ms", "100")
    assert "plant step 10 ms" in r.stderr, r.stderr
    t = pl.read_parquet(tmp_path / "p" / "udds-hybrid.parquet")
    assert t.height == 13691 and t.columns[0] == "time_s", t.shape
    steps = t["time_s"].diff().drop_nulls()
    assert (steps - 0.1).abs().max() < 1e-9, steps.describe()
    assert abs(t["fuel_used_g"][-1] - float(parquet["hybrid"]["fuel_g"])) <= 0.005  # cycles.csv: 2 decimals
    _, none = cycles("n", "--series", "none")
    assert not list((tmp_path / "n").glob("udds-*")), list((tmp_path / "n").iterdir())
    assert none == parquet, "the summary does not depend on the series"
    r, reference = cycles("r", "--step-ms", "1", "--series", "none")
    assert "plant step 1 ms" in r.stderr, r.stderr
    for car in ("hybrid", "conventional"):
        fast, ref = float(none[car]["fuel_g"]), float(reference[car]["fuel_g"])
        assert abs(fast - ref) < 0.005 * ref, (car, fast, ref)
    # two runs, not one twice (the hybrid's differ by 3 mg, under cycles.csv's 10 mg)
    assert none["conventional"]["fuel_g"] != reference["conventional"]["fuel_g"]
    for args, needle in ((["--step-ms", "3"], "plant step 3 ms"), (["--sample-ms", "15"], "15 ms"),
                         (["--step-ms", "5", "--set", "solver.step_s=0.002"], "plant step given twice")):
        r = subprocess.run([hev, "cycles", "udds", "--out", str(tmp_path / "x"), *args], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2 and needle in r.stderr, (args, r.returncode, r.stderr)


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
