"""The Python package hevrig (#16), as an engineer uses it: runs equal to
`hev run`, named exceptions for bad keys and values, traces as dataframes,
E2E for restbus scripts, and sweeps locally, with `hev sweep`, and on a real
dask.distributed LocalCluster of two worker processes, one of them killed
mid-sweep."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import can
import polars as pl
import pytest

import hevrig

sys.path.insert(0, os.path.dirname(__file__))
import p11  # noqa: E402  (Profile 11 written independently, on crccheck)

PAPER_RUNS = ["engine-drive", "recharge", "synergy"]


@pytest.fixture(scope="module")
def hev_runs(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("hev-run")
    subprocess.run([hev, "run", "all", "--out", str(out), "--log", "--t0", "1765000000"], check=True,
                   capture_output=True)
    return out


@pytest.fixture(scope="module")
def hev_runs_fast(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("hev-run-fast")
    subprocess.run([hev, "run", "all", "--out", str(out), "--step-ms", "10"], check=True, capture_output=True)
    return out


@pytest.mark.parametrize("name, step_ms", [*((n, 1) for n in PAPER_RUNS), *((n, None) for n in PAPER_RUNS)])
def test_a_run_equals_hev_run(name, step_ms, hev_runs, hev_runs_fast):
    """At the reference step, `hev run`'s own (the vehicle file's 1 ms); by
    default, the fast step's, `hev run --step-ms 10`'s (#33)."""
    r = hevrig.run(name, step_ms=step_ms)
    csv = (hev_runs if step_ms == 1 else hev_runs_fast) / f"{name}.csv"
    header = csv.read_text().split("\n", 1)[0].split(",")
    expected = pl.read_csv(csv, schema={c: pl.Float64 for c in header})
    assert r.timeseries.columns == expected.columns
    assert r.timeseries.height == expected.height
    # the CSV prints every float in its shortest round-trip form: equal bits
    assert r.timeseries.equals(expected), "the dataframe differs from hev run's CSV"
    assert r.summary["fuel_used_g"] == expected["fuel_used_g"][-1]
    assert r.summary["soc_end_pct"] == expected["soc_pct"][-1]
    assert r.summary["scenario"] == name
    assert r.to_pandas().shape == (expected.height, len(expected.columns))


def test_the_time_series_at_the_period_asked_or_none():
    """#33: every k-th tick's sample, the same values; None: no series and
    the same summary (what a sweep takes)."""
    full = hevrig.run("engine-drive", set={"scenario.duration_s": 4})
    coarse = hevrig.run("engine-drive", set={"scenario.duration_s": 4}, sample_ms=100)
    bare = hevrig.run("engine-drive", set={"scenario.duration_s": 4}, sample_ms=None)
    assert full.timeseries.height == 401 and coarse.timeseries.height == 41
    assert coarse.timeseries.equals(full.timeseries.gather_every(10))
    assert bare.timeseries is None and bare.summary == full.summary == coarse.summary
    assert "no samples" in repr(bare)
    for bad in (15, 0, -10, 2.5):
        with pytest.raises(hevrig.ParameterError, match="sample_ms"):
            hevrig.run("engine-drive", set={"scenario.duration_s": 1}, sample_ms=bad)


def test_overrides_change_the_run_and_the_vehicle_api():
    base = hevrig.run("engine-drive", set={"scenario.duration_s": 5})
    heavy = hevrig.run("engine-drive", set={"scenario.duration_s": 5, "vehicle.mass_kg": 2400})
    assert base.timeseries.height == heavy.timeseries.height == 501
    v_base = base.timeseries["vehicle_speed_kph"][-1]
    v_heavy = heavy.timeseries["vehicle_speed_kph"][-1]
    assert v_heavy < 0.8 * v_base, (v_base, v_heavy)
    car = hevrig.Vehicle.paper().with_(vehicle__mass_kg=2400)
    assert car["vehicle.mass_kg"] == 2400.0
    assert hevrig.Vehicle.paper()["vehicle.mass_kg"] == 1200.0, "with_ returns a new vehicle"
    via_vehicle = hevrig.run("engine-drive", set={"scenario.duration_s": 5}, vehicle=car)
    assert via_vehicle.timeseries.equals(heavy.timeseries)
    assert via_vehicle.summary["key"] == heavy.summary["key"], "the same parameters, the same key"


@pytest.mark.parametrize(
    "call, exc, needle",
    [
        (lambda: hevrig.run("synergy", set={"vehicle.mas_kg": 1}), hevrig.ParameterError, "vehicle.mas_kg"),
        (lambda: hevrig.run("synergy", set={"vehicle.mass_kg": -5}), hevrig.ParameterError, "mass_kg"),
        (lambda: hevrig.run("synergy", set={"vehicle.mass_kg": float("nan")}), hevrig.ParameterError, "mass_kg"),
        (lambda: hevrig.run("synergy", set={"vehicle.mass_kg": "heavy"}), hevrig.ParameterError, "mass_kg"),
        (lambda: hevrig.run("synergy", set={"calibration.soc_target_pct": "x"}), hevrig.ParameterError,
         "calibration.soc_target_pct"),
        (lambda: hevrig.run("synergy", set={"scenario.initial_soc_pct": 120}), hevrig.ParameterError,
         "initial_soc_pct"),
        (lambda: hevrig.run("synergy", set={"scenario.name": "x"}), hevrig.ParameterError, "scenario.name"),
        (lambda: hevrig.run("no-such-run"), hevrig.ScenarioError, "no-such-run"),
        (lambda: hevrig.run("synergy", set=[("vehicle.mass_kg", 1)]), hevrig.ParameterError, "mapping"),
        (lambda: hevrig.run("synergy", step_ms=3), hevrig.ParameterError, "plant step 3 ms"),
        (lambda: hevrig.run("synergy", step_ms=2.5), hevrig.ParameterError, "step_ms"),
        (lambda: hevrig.run("synergy", step_ms=5, set={"solver.step_s": 0.002}), hevrig.ParameterError,
         "plant step given twice"),
        (lambda: hevrig.Vehicle.load("/nonexistent/car.toml"), hevrig.ParameterError, "/nonexistent/car.toml"),
        (lambda: hevrig.Vehicle.paper().with_(vehicle__mass_kg="heavy"), hevrig.ParameterError, "mass_kg"),
        (lambda: hevrig.Vehicle.paper()["vehicle.nope"], hevrig.ParameterError, "vehicle.nope"),
        (lambda: hevrig.decode("/nonexistent.log"), hevrig.TraceError, "/nonexistent.log"),
        (lambda: hevrig.sweep("/nonexistent.toml"), hevrig.SweepError, "/nonexistent.toml"),
    ],
)
def test_bad_keys_and_values_raise_named_exceptions(call, exc, needle):
    with pytest.raises(exc) as e:
        call()
    assert needle in str(e.value)
    assert isinstance(e.value, hevrig.HevError)


def test_a_trace_decodes_to_one_row_per_frame(hev, hev_runs, tmp_path):
    log = hev_runs / "synergy.log"
    df = hevrig.decode(log)
    lines = log.read_text().splitlines()
    assert df.height == len(lines)
    assert df["e2e_error"].null_count() == df.height, "every frame of hev run passes E2E"
    first = json.loads(subprocess.run([hev, "decode", "--json", str(log)], capture_output=True, text=True,
                                      check=True).stdout.splitlines()[0])
    row = df.row(0, named=True)
    assert row["message"] == first["name"] and row["can_id"] == first["id"]
    assert row["time_s"] == pytest.approx(first["t"], abs=1e-6)
    for k, v in first["signals"].items():
        assert row[k] == v, k
    bad = tmp_path / "bad.log"
    bad.write_text(lines[0] + "\n(1.0) vcan0 1G3#00\n")
    with pytest.raises(hevrig.TraceError, match="bad.log:2"):
        hevrig.decode(bad)


def test_e2e_helpers_agree_with_an_independent_profile_11(db):
    m = db.get_message_by_name("DRIVER_Command")
    data = m.encode({s.name: 0 for s in m.signals} | {"ThrottlePedal": 30, "ModeRequest": "SYNERGY",
                                                      "KeyOn": "ON"}, strict=True)
    e2e = hevrig.Protector()
    data_id = m.dbc.attributes["E2EDataId"].value
    for k in range(20):
        msg = e2e.protect(can.Message(arbitration_id=m.frame_id, data=data, is_extended_id=False))
        assert bytes(msg.data) == p11.protect(data_id, k % 15, bytes(data)), k
        assert hevrig.check(msg) == k % 15
    msg.data[3] ^= 0x01
    with pytest.raises(hevrig.E2eError, match="CRC"):
        hevrig.check(msg)
    with pytest.raises(hevrig.E2eError, match="0x7FF"):
        hevrig.check(can.Message(arbitration_id=0x7FF, data=bytes(8)))
    with pytest.raises(hevrig.E2eError, match="8-byte"):
        hevrig.protect(can.Message(arbitration_id=m.frame_id, data=bytes(5)), 0)


SWEEP = """
scenarios = ["engine-drive", "recharge"]
[set]
"scenario.duration_s" = {duration}
[grid]
"vehicle.mass_kg" = [{masses}]
"""


def write_sweep(tmp_path, masses, duration=1, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(SWEEP.format(duration=duration, masses=", ".join(str(m) for m in masses)))
    return p


def test_a_local_sweep_is_resumable_and_keeps_failed_runs_as_rows(hev, tmp_path):
    spec = write_sweep(tmp_path, [1100, 1300, -5])
    out = tmp_path / "t.parquet"
    t = hevrig.sweep(spec, out=out)
    assert t.height == 6 and t["key"].n_unique() == 6
    assert t["scenario"].to_list() == ["engine-drive"] * 3 + ["recharge"] * 3
    failed = t.filter(pl.col("error").is_not_null())
    assert failed["vehicle.mass_kg"].to_list() == [-5.0, -5.0]
    assert all("mass_kg" in e for e in failed["error"]), failed["error"].to_list()
    ok = t.filter(pl.col("error").is_null())
    assert ok["fuel_used_g"].min() > 0
    # each row equals the single run with the same parameters
    one = hevrig.run("recharge", set={"scenario.duration_s": 1, "vehicle.mass_kg": 1300})
    row = t.filter(pl.col("key") == one.summary["key"]).row(0, named=True)
    assert row["fuel_used_g"] == one.summary["fuel_used_g"]
    # resumable: drop two rows, rerun: only those two are made
    from hevrig import _native

    columns, plan = _native.sweep_plan(str(spec))
    rows = _native.read_table(str(out), columns)
    _native.write_table(str(out), columns, [k for k, _ in plan], rows[:4])
    assert _native.sweep_local(str(spec), str(out), 0) == (4, 2, 1), "kept 4, made recharge at 1300 and at -5 kg"
    again = pl.read_parquet(out)
    assert again.equals(t)
    # hev sweep gives the same table, and a rerun makes nothing
    cli_out = tmp_path / "cli.parquet"
    p = subprocess.run([hev, "sweep", str(spec), "--out", str(cli_out)], capture_output=True, text=True, check=True)
    assert "6 made (2 failed" in p.stdout, p.stdout
    assert pl.read_parquet(cli_out).equals(t)
    p = subprocess.run([hev, "sweep", str(spec), "--out", str(cli_out)], capture_output=True, text=True, check=True)
    assert "6 kept" in p.stdout and "0 made" in p.stdout, p.stdout
    # another sweep's table is refused, naming it
    other = tmp_path / "other.toml"
    other.write_text('scenarios = ["recharge"]\n[grid]\n"psd.ring_to_sun_ratio" = [2.0]\n')
    p = subprocess.run([hev, "sweep", str(other), "--out", str(cli_out)], capture_output=True, text=True)
    assert p.returncode != 0 and "written by another sweep" in p.stderr, p.stderr


def test_a_bad_sweep_file_is_refused_by_the_cli_naming_the_key(hev, tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('scenarios = ["recharge"]\n[grid]\n"vehicle.mas_kg" = [1]\n')
    p = subprocess.run([hev, "sweep", str(spec), "--out", str(tmp_path / "x.parquet")], capture_output=True,
                       text=True)
    assert p.returncode == 2 and "vehicle.mas_kg: no such key" in p.stderr, p.stderr
    assert not (tmp_path / "x.parquet").exists()


@pytest.fixture
def cluster():
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(c)
    yield client
    client.close()
    c.close()


def test_a_dask_sweep_equals_the_local_one_even_when_a_worker_is_killed(cluster, hev, tmp_path):
    client = cluster
    # 2 x 20 runs of 20 s: long enough that a worker is killed mid-sweep
    spec = write_sweep(tmp_path, list(range(1000, 2000, 50)), duration=20)
    local = hevrig.sweep(spec, out=tmp_path / "local.parquet")
    assert local.height == 40 and local["error"].null_count() == 40

    on_dask = hevrig.sweep(spec, out=tmp_path / "dask.parquet", client=client)
    assert on_dask.equals(local)
    # the CLI's --dask, through this venv's Python
    p = subprocess.run([hev, "sweep", str(spec), "--out", str(tmp_path / "cli.parquet"), "--dask",
                        client.scheduler.address], capture_output=True, text=True,
                       env={**os.environ, "HEV_PYTHON": sys.executable})
    assert p.returncode == 0, p.stderr
    assert "40 runs made (0 failed)" in p.stdout, p.stdout
    assert pl.read_parquet(tmp_path / "cli.parquet").equals(local)

    # again, killing one worker process once five runs are done
    result = {}
    t = threading.Thread(target=lambda: result.update(table=hevrig.sweep(
        spec, out=tmp_path / "killed.parquet", client=client, checkpoint_s=0.2)))
    t.start()

    def done_runs(dask_scheduler):
        return sum(1 for k, ts in dask_scheduler.tasks.items() if str(k).startswith("hevrig-run-")
                   and ts.state == "memory")

    end = time.monotonic() + 120
    while client.run_on_scheduler(done_runs) < 5:
        assert time.monotonic() < end, "the sweep made no progress"
        assert t.is_alive() or "table" in result
        time.sleep(0.05)
    pids = client.run(os.getpid)  # worker address -> its process
    addr, victim = sorted(pids.items())[0]
    running = client.run_on_scheduler(
        lambda dask_scheduler, a: len(dask_scheduler.workers[a].processing), a=addr)
    os.kill(victim, signal.SIGKILL)
    assert running >= 1, "the killed worker was running a run (which the scheduler must give to another)"
    t.join(300)
    assert not t.is_alive(), "the sweep did not finish after a worker died"
    table = result["table"]
    assert table.height == 40 and table["key"].n_unique() == 40, "no row lost or duplicated"
    assert table.equals(local)
    assert victim not in client.run(os.getpid).values(), "the nanny restarted the killed worker"


def test_a_cycles_drivability_is_hev_cycles(hev, tmp_path):
    """The drivability figures a sweep row and hevrig carry are the cycle
    result's (`hev cycles`, cycles.json) for the same run."""
    import json
    subprocess.run([hev, "cycles", "udds", "--out", str(tmp_path)], check=True, capture_output=True)
    record = json.load(open(tmp_path / "cycles.json"))
    d = next(r["result"]["drivability"] for r in record["runs"] if r["result"]["powertrain"] == "hybrid")
    s = hevrig.run("udds").summary
    for key in ("peak_jerk_mps3", "peak_jerk_1s_mps3", "over_comfort_s", "reverse_s", "min_speed_kph",
                "mode_changes_per_km", "band_applications_per_km"):
        assert s[key] == d[key], (key, s[key], d[key])
    assert s["max_slip_rpm"] == max(abs(a["slip_rpm"]) for a in d["band_applications"])
    assert abs(s["band_friction_kj"] - sum(a["friction_energy_j"] for a in d["band_applications"]) / 1000) < 1e-9
