"""The command line as a user meets it: version, exit codes."""
import hashlib
import subprocess

from conftest import DBC, ROOT


def test_version_names_the_commit_and_the_dbc(hev):
    out = subprocess.run([hev, "--version"], capture_output=True, text=True, check=True).stdout
    assert out.startswith("hev 0."), out
    assert hashlib.sha256(DBC.read_bytes()).hexdigest()[:16] in out, out
    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    assert head.returncode == 0, head.stderr
    # built from the checked-out commit (ci/test builds it just before)
    assert out.split("commit ")[1].split(",")[0].removesuffix("-dirty") == head.stdout.strip(), (out, head.stdout)


def test_bad_usage_and_bad_input_exit_2_failures_exit_1(hev, tmp_path):
    assert subprocess.run([hev, "ecu", "--can", "vcan0", "--duration-s", "1e20"], capture_output=True).returncode == 2
    assert subprocess.run([hev, "run", "nosuch-scenario"], capture_output=True).returncode == 2
    assert subprocess.run([hev, "run", "--set", "vehicle.mass_kg=-1", "synergy"], capture_output=True).returncode == 2
    r = subprocess.run([hev, "ecu", "--can", "nosuch0", "--duration-s", "1"], capture_output=True, text=True)
    assert r.returncode == 1 and "ip link add dev nosuch0 type vcan" in r.stderr, r.stderr


def test_audit_passes_the_papers_vehicle_and_fails_a_broken_one(hev):
    ok = subprocess.run([hev, "audit"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert ok.stdout.count("PASS") == 17 and "FAIL" not in ok.stdout, ok.stdout
    # a 300 %-efficient converter: the power-train balance fails, exit 1
    bad = subprocess.run([hev, "audit", "--vehicle", str(ROOT / "plant/vehicles/broken/tr3.toml")],
                         capture_output=True, text=True)
    assert bad.returncode == 1, bad.stdout + bad.stderr
    failed = [line for line in bad.stdout.splitlines() if line.endswith("FAIL")]
    assert any(line.startswith("power-train balance") for line in failed), bad.stdout
    assert all(line.startswith(("power-train balance", "torque converter")) for line in failed), bad.stdout
    assert "checks failed" in bad.stderr
    # the converter with the wrong overrun sign fails the engine-braking balance
    bad = subprocess.run([hev, "audit", "--vehicle", str(ROOT / "plant/vehicles/broken/overrun-sign.toml")],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and any("engine braking" in line and line.endswith("FAIL")
                                       for line in bad.stdout.splitlines()), bad.stdout
    # #32: a converter that makes energy only near coupling: the sum of the
    # losses hides it, the converter's own balance does not
    bad = subprocess.run([hev, "audit", "--vehicle", str(ROOT / "plant/vehicles/broken/tr-near-coupling.toml")],
                         capture_output=True, text=True)
    failed = [line for line in bad.stdout.splitlines() if line.endswith("FAIL")]
    assert bad.returncode == 1 and len(failed) == 1 and failed[0].startswith("torque converter"), bad.stdout


def test_cargo_install_puts_a_working_hev_on_a_path(tmp_path):
    """The README's install line, into a scratch root (reusing the build)."""
    root = tmp_path / "root"
    r = subprocess.run(["cargo", "install", "--path", "hev", "--locked", "--offline", "--root", str(root),
                        "--target-dir", str(ROOT / "target")], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    out = subprocess.run([str(root / "bin" / "hev"), "--version"], capture_output=True, text=True, check=True).stdout
    assert out.startswith("hev 0."), out


def summary(hev, tmp_path, *args):
    """The run's summary line (hev run's stdout, the row of the run)."""
    r = subprocess.run([hev, "run", "engine-drive", "--out", str(tmp_path), *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return next(line for line in r.stdout.splitlines() if line.startswith("engine-drive"))


def test_set_takes_a_toml_array_and_it_changes_the_run(hev, tmp_path):
    base = summary(hev, tmp_path)
    # a converter that does not multiply torque: the launch is slower, less distance in 40 s
    flat = summary(hev, tmp_path, "--set", "torque_converter.torque_ratio=[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]")
    assert flat != base, (base, flat)
    # the same values written as floats are the same run
    assert summary(hev, tmp_path, "--set", "torque_converter.torque_ratio=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, "
                   "1.0, 1.0, 1.0, 1.0, 1.0, 1.0]") == flat


def test_a_bad_set_names_the_argument_not_a_file_the_user_never_wrote(hev, tmp_path):
    for arg, why in [("torque_converter.torque_ratio=[1.0, 2.0", "not a TOML value"),
                     ("torque_converter.torque_ratio=2.0", "expected an array"),
                     ("torque_converter.torque_ratio=[2.2, 2.0]", "with --set torque_converter.torque_ratio")]:
        r = subprocess.run([hev, "audit", "--set", arg], capture_output=True, text=True)
        assert r.returncode == 2, (arg, r.stdout, r.stderr)
        assert f"--set {arg}" in r.stderr and why in r.stderr, (arg, r.stderr)
        assert "line " not in r.stderr, (arg, r.stderr)


def test_the_diagnostics_doc_is_the_ecus_table(hev):
    """docs/diagnostics.md is what the ECU's tables (made from
    dbc/diagnostics.toml) print: a DID or DTC changed in the file and not in
    the doc fails here."""
    out = subprocess.run([hev, "diag", "dids", "--markdown"], capture_output=True, text=True, check=True).stdout
    assert out == (ROOT / "docs" / "diagnostics.md").read_text(), "regenerate: hev diag dids --markdown > docs/diagnostics.md"


def test_hev_diag_in_process_reads_writes_and_exits_as_the_others(hev):
    run = lambda *a: subprocess.run([hev, "diag", "--in-process", "synergy", *a], capture_output=True, text=True)
    r = run("--at", "3", "read", "ActiveMode", "VehicleSpeed", "SoftwareVersion")
    assert r.returncode == 0, r.stderr
    lines = dict(line.split(" = ", 1) for line in r.stdout.splitlines())
    assert lines["ActiveMode (0x0100)"] == "SYNERGY (4)", r.stdout
    assert float(lines["VehicleSpeed (0x0103)"].split()[0]) > 1.0 and lines["VehicleSpeed (0x0103)"].endswith(" km/h")
    version = subprocess.run([hev, "--version"], capture_output=True, text=True).stdout
    assert lines["SoftwareVersion (0xF195)"].strip('"').split()[-1] in version
    # a calibration write: in range it is written and read back; out of range the ECU refuses (exit 1)
    r = run("write", "ChargeCurrent", "50")
    assert r.returncode == 0 and r.stdout.strip() == "ChargeCurrent (0x021E) = 50 A", (r.stdout, r.stderr)
    r = run("write", "ChargeCurrent", "500")
    assert r.returncode == 1 and "NRC 0x31 (requestOutOfRange)" in r.stderr, r.stderr
    # what the user gets wrong: exit 2, naming it
    r = run("read", "NoSuchDid")
    assert r.returncode == 2 and "no data identifier \"NoSuchDid\"" in r.stderr, r.stderr
    r = run("write", "Soc", "50")
    assert r.returncode == 2 and "read only" in r.stderr, r.stderr
    r = run("write", "ChargeCurrent", "lots")
    assert r.returncode == 2 and "is not a number" in r.stderr, r.stderr
    assert subprocess.run([hev, "diag", "read", "Soc"], capture_output=True).returncode == 2


def test_hev_diag_reads_a_dtc_with_its_freeze_frame_and_clears_it(hev):
    """In process: every frame to the ECU lost for 200 ms at 5 s of the
    Synergy run, then the DTCs read 1 s later: lost communication with the
    powertrain (U0100-87), healed, confirmed, with the freeze frame of its
    first occurrence."""
    r = subprocess.run([hev, "diag", "--in-process", "synergy", "--blackout", "5:5.2", "--at", "6", "dtcs"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    first = next(i for i, line in enumerate(out) if line.startswith("U0100-87 PlantTimeout: status 0x"))
    status = int(out[first].split("status 0x")[1][:2], 16)
    assert status & 0x08 and status & 0x20 and not status & 0x01, out[first]  # confirmed, failed since clear, not failing now
    assert "confirmedDTC" in out[first] and "testFailed," not in out[first]
    ff = out[first + 1]
    assert ff.startswith("  freeze frame: EcuTime 5") and "ActiveMode SYNERGY (4)" in ff, ff
    assert "occurrences 1, aging 0 of 40" in out[first + 2], out[first + 2]
    # without the blackout: no DTC; a bad window is bad usage
    r = subprocess.run([hev, "diag", "--in-process", "synergy", "--at", "6", "dtcs"], capture_output=True, text=True)
    assert r.returncode == 0 and "no DTCs" in r.stdout, r.stdout
    assert subprocess.run([hev, "diag", "--in-process", "synergy", "--blackout", "5:4", "dtcs"],
                          capture_output=True).returncode == 2
