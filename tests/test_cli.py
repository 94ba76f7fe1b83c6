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
    assert ok.stdout.count("PASS") == 9 and "FAIL" not in ok.stdout, ok.stdout
    # a 300 %-efficient converter: the power-train balance fails, exit 1
    bad = subprocess.run([hev, "audit", "--vehicle", str(ROOT / "plant/vehicles/broken/tr3.toml")],
                         capture_output=True, text=True)
    assert bad.returncode == 1, bad.stdout + bad.stderr
    failed = [line for line in bad.stdout.splitlines() if line.endswith("FAIL")]
    assert failed and all(line.startswith("power-train balance") for line in failed), bad.stdout
    assert "checks failed" in bad.stderr
    # the converter with the wrong overrun sign fails the engine-braking balance
    bad = subprocess.run([hev, "audit", "--vehicle", str(ROOT / "plant/vehicles/broken/overrun-sign.toml")],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and any("engine braking" in line and line.endswith("FAIL")
                                       for line in bad.stdout.splitlines()), bad.stdout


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
