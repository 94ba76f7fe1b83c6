"""A whole drive cycle on the bus: the EPA's UDDS (1369 s: 17 stops with
the engine stopped, launches in ICE only; 136,900 ticks) in lockstep
between `hev plant` and `hev ecu` on vcan0, two processes, byte for byte
the in-process run: its trace is pinned (tests/pins.py) to the digest of
`hev run udds --log --handshake`, which tests/test_digests.py holds the
in-process bus to, and so is its CSV."""
import hashlib
import subprocess

from conftest import CHANNEL, HEV, RssSampler
from pins import T0, UDDS
from test_rig import ecu_proc, stop


def test_the_whole_udds_in_lockstep_on_vcan0_is_the_in_process_run_byte_for_byte(tmp_path):
    ecu = ecu_proc(tmp_path, "--lockstep")
    bus_log, bus_csv = tmp_path / "bus.log", tmp_path / "bus.csv"
    plant = subprocess.Popen([str(HEV), "plant", "udds", "--can", CHANNEL, "--lockstep", "--t0", str(T0),
                              "--log", str(bus_log), "--csv", str(bus_csv)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    rss = RssSampler(plant=plant.pid, ecu=ecu.pid)
    stdout, stderr = plant.communicate(timeout=1500)
    rss.close()
    stop(ecu)
    assert plant.returncode == 0, stderr
    assert " 0 ticks unanswered" in stdout, stdout
    # Neither process keeps the run: its memory is flat after the first
    # quarter. (The plant kept every tick's sample and mode until #32: it
    # grew by about 40 MiB over the cycle.)
    for name in ("plant", "ecu"):
        assert rss.growth_kib(name) < 2048, f"hev {name} grew by {rss.growth_kib(name)} KiB: {rss.samples[name]}"
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    assert digest(bus_csv) == UDDS["csv"], "the run's CSV differs from the in-process one"
    if digest(bus_log) != UDDS["lockstep_log"]:
        # say where: the in-process trace with the handshake, line by line
        ref = tmp_path / "inproc"
        subprocess.run([str(HEV), "run", "udds", "--out", str(ref), "--log", "--handshake", "--t0", str(T0)],
                       check=True, capture_output=True, timeout=900)
        with open(bus_log) as a, open(ref / "udds.log") as b:
            first = next(((n, x, y) for n, (x, y) in enumerate(zip(a, b), 1) if x != y), None)
        raise AssertionError(f"the bus trace is not the pinned one; first difference from the in-process trace: {first}")
    # what the cycle must have shown (the summary's mode sequence, from the
    # ECU's commands): the engine stopped at stops, launches in ICE only
    assert "ENGINE_STOP > ICE_ONLY" in stdout, stdout
