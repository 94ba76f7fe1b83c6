"""hevrig: the HEV hardware-in-the-loop rig from Python.

The same Rust crates as the `hev` command (ECU firmware core, plant,
DBC-generated protocol), built as an abi3 extension with maturin and PyO3.

    import hevrig

    r = hevrig.run("synergy", set={"vehicle.mass_kg": 1300})
    r.summary["fuel_used_g"]          # a dict of the run's figures
    r.timeseries                      # a polars DataFrame, every 10 ms
    r.to_pandas()                     # the same as pandas

    car = hevrig.Vehicle.load("my-car.toml").with_(vehicle__mass_kg=1400)
    hevrig.run("udds", vehicle=car)

    frames = hevrig.decode("out/synergy.log")   # one row per CAN frame

    table = hevrig.sweep("sweep.toml")           # all cores
    table = hevrig.sweep("sweep.toml", client=distributed.Client(...))

Errors are exceptions of this module, naming the key, file or line:
ParameterError, ScenarioError, SimulationError, TraceError, SweepError,
E2eError, all subclasses of HevError.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
import polars as pl

from . import _native
from ._native import (
    E2eError,
    HevError,
    ParameterError,
    ScenarioError,
    SimulationError,
    SweepError,
    TraceError,
)

__version__ = _native.version()

__all__ = [
    "E2eError",
    "HevError",
    "ParameterError",
    "Protector",
    "Result",
    "ScenarioError",
    "SimulationError",
    "SweepError",
    "TraceError",
    "Vehicle",
    "check",
    "decode",
    "protect",
    "run",
    "sweep",
]

PathLike = Union[str, "os.PathLike[str]"]


def _value(key: str, v: Any) -> str:
    """A value as `--set` takes it, written as the sweeps write theirs (so
    that a run's key is the same from Python, a sweep file or the CLI)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ParameterError(f"{key}: {v} is not a finite number")
        if v == int(v) and abs(v) < 9e15:
            return str(int(v))
        return repr(v)
    if isinstance(v, str):
        return v
    raise ParameterError(f"{key}: {v!r} is not a number or a string")


def _sets(values: Optional[Mapping[str, Any]]) -> list[tuple[str, str]]:
    if values is None:
        return []
    if not isinstance(values, Mapping):
        raise ParameterError(f"set must be a mapping of key to value, not {type(values).__name__}")
    out = []
    for k, v in values.items():
        if not isinstance(k, str):
            raise ParameterError(f"{k!r}: keys are strings such as 'vehicle.mass_kg'")
        out.append((k, _value(k, v)))
    return out


class Vehicle:
    """A vehicle: a file (or the paper's, built in) and overrides, checked
    when made. Immutable: `with_` returns a new one."""

    def __init__(self, path: Optional[PathLike] = None, sets: tuple[tuple[str, str], ...] = ()):
        self._path = None if path is None else os.fspath(path)
        self._sets = tuple(sets)
        self._params = json.loads(_native.vehicle_json(self._path, list(self._sets)))

    @classmethod
    def load(cls, path: Optional[PathLike] = None) -> "Vehicle":
        """A vehicle file (TOML, unit-suffixed keys); None for the paper's."""
        return cls(path)

    @classmethod
    def paper(cls) -> "Vehicle":
        """The paper's vehicle."""
        return cls(None)

    def with_(self, values: Optional[Mapping[str, Any]] = None, /, **kwargs: Any) -> "Vehicle":
        """The vehicle with overrides: `with_({"vehicle.mass_kg": 1300})`, or
        with `__` for the dot, `with_(vehicle__mass_kg=1300)`."""
        new = _sets(values) + _sets({k.replace("__", "."): v for k, v in kwargs.items()})
        for k, _ in new:
            if k.startswith(("scenario.", "calibration.")):
                raise ParameterError(f"{k}: a run's key, not the vehicle's: give it to run(set=...)")
        return Vehicle(self._path, self._sets + tuple(new))

    @property
    def path(self) -> Optional[str]:
        """The file (None: the paper's)."""
        return self._path

    @property
    def sets(self) -> tuple[tuple[str, str], ...]:
        """The overrides, in order."""
        return self._sets

    def __getitem__(self, key: str) -> Any:
        """A parameter by `section.key`."""
        node: Any = self._params
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ParameterError(f"{key}: no such key")
            node = node[part]
        return node

    def to_dict(self) -> dict:
        """Every parameter, by section."""
        return json.loads(json.dumps(self._params))

    def __repr__(self) -> str:
        where = self._path or "the paper's vehicle"
        return f"Vehicle({where}{''.join(f', {k}={v}' for k, v in self._sets)})"


class Result:
    """A closed-loop run: `summary` (dict) and `timeseries` (polars)."""

    def __init__(self, summary: dict, timeseries: Optional[pl.DataFrame]):
        self.summary = summary
        self.timeseries = timeseries

    def to_pandas(self):
        """The time series as a pandas DataFrame (needs pandas and pyarrow)."""
        if self.timeseries is None:
            raise ParameterError("this run was made without a time series (sample_ms=None)")
        return self.timeseries.to_pandas()

    def __repr__(self) -> str:
        s = self.summary
        n = "no" if self.timeseries is None else self.timeseries.height
        return (
            f"Result({s['scenario']}: {s['fuel_used_g']:.2f} g, SOC {s['soc_start_pct']:.1f} -> "
            f"{s['soc_end_pct']:.1f} %, {n} samples)"
        )


def run(
    scenario: str,
    set: Optional[Mapping[str, Any]] = None,
    vehicle: Union[None, PathLike, Vehicle] = None,
    step_ms: Optional[int] = None,
    sample_ms: Optional[int] = 10,
) -> Result:
    """Runs a scenario closed loop: the ECU firmware and the plant on the
    in-process bus, every frame encoded and E2E-checked, as `hev run`.

    `scenario`: engine-drive, recharge, synergy, udds, hwfet, or a scenario
    or cycle file. `set`: overrides by key — a vehicle file's
    `section.key`, `calibration.<field>`, or `scenario.<field>`
    (initial_soc_pct, duration_s, grade_pct, wind_speed_mps).
    `step_ms`: the plant's step, 1 (the reference), 2, 5 or 10 (the
    default, unless `set` has `solver.step_s`), each held to the
    reference's figures (docs/speed.md). `sample_ms`: the time series'
    period, a multiple of the ECU's 10 ms; None for none (the summary
    only, as a sweep takes it: `timeseries` is then None).
    """
    if not isinstance(scenario, (str, os.PathLike)):
        raise ScenarioError(f"scenario must be a name or a path, not {type(scenario).__name__}")
    sets = _sets(set)
    path = None
    if isinstance(vehicle, Vehicle):
        path, sets = vehicle.path, list(vehicle.sets) + sets
    elif vehicle is not None:
        path = os.fspath(vehicle)
    for name, v in (("step_ms", step_ms), ("sample_ms", sample_ms)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
            raise ParameterError(f"{name} must be an integer number of ms, not {v!r}")
        if v is not None and v <= 0:
            raise ParameterError(f"{name}={v}: must be positive")
    summary, names, buffers, n = _native.run(os.fspath(scenario), sets, path, step_ms, sample_ms)
    s = json.loads(summary)
    order = ["key", "scenario", *_native.metrics(), "mode_sequence"]
    if sample_ms is None:
        return Result({k: s[k] for k in order}, None)
    # each column a buffer of n native f64, read in place by numpy
    columns = [pl.Series(name, np.frombuffer(b, dtype=np.float64, count=n)) for name, b in zip(names, buffers)]
    return Result({k: s[k] for k in order}, pl.DataFrame(columns))


def decode(trace_path: PathLike) -> pl.DataFrame:
    """A candump trace (`candump -L`, `hev run --log`) decoded with the DBC:
    one row per frame — time_s, channel, can_id, message, e2e_error (null
    when the frame passed), then one column per signal (null in frames of
    other messages; enumerated signals by their choice name)."""
    numeric, text = _native.decode(os.fspath(trace_path))
    cols = dict(numeric)
    cols.update(text)
    head = ["time_s", "channel", "can_id", "message", "e2e_error"]
    order = head + sorted(k for k in cols if k not in head)
    schema = {k: (pl.Float64 if k in dict(numeric) else pl.String) for k in order}
    df = pl.DataFrame({k: cols[k] for k in order}, schema=schema)
    return df.with_columns(pl.col("can_id").cast(pl.UInt32))


def protect(message: Any, counter: int) -> Any:
    """Fills a python-can Message's alive counter and CRC (AUTOSAR E2E
    Profile 11 with its DBC message's E2EDataId), in place; returns it."""
    data = _native.protect(message.arbitration_id, counter, bytes(message.data))
    message.data = bytearray(data)
    return message


def check(message: Any) -> int:
    """The alive counter of a python-can Message whose E2E CRC is right;
    raises E2eError otherwise (sequence is the receiver's to judge)."""
    return _native.check(message.arbitration_id, bytes(message.data))


class Protector:
    """One alive counter per message, as a sender keeps them: `protect(m)`
    gives each message's frames counters 0, 1, …, 14, 0, …"""

    def __init__(self):
        self._counters: dict[int, int] = {}

    def protect(self, message: Any) -> Any:
        c = self._counters.get(message.arbitration_id, 0)
        self._counters[message.arbitration_id] = (c + 1) % 15
        return protect(message, c)


def sweep(
    spec: PathLike,
    out: PathLike = "out/sweep.parquet",
    client: Any = None,
    jobs: int = 0,
    retries: int = 3,
    checkpoint_s: float = 5.0,
) -> pl.DataFrame:
    """Runs a sweep file (see docs/sweeps.md) into the Parquet table `out`
    and returns the table. Rows already in `out` are kept and their runs
    not made again. Without `client`, on this machine's cores (`jobs`
    threads, 0 = all); with a `distributed.Client`, on its workers, each
    run retried `retries` times if its worker dies. A run that fails is a
    row with its `error`."""
    from ._sweep import sweep_dask  # noqa: PLC0415

    out = Path(out)
    if client is None:
        _native.sweep_local(os.fspath(spec), os.fspath(out), jobs)
    else:
        sweep_dask(Path(spec), out, client, retries=retries, checkpoint_s=checkpoint_s)
    return pl.read_parquet(out)
