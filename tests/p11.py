"""The Python peers' Profile 11: the importable helper for restbus scripts
(python/hev_e2e.py), written independently of the Rust code."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "python"))

from hev_e2e import Protector, crc, protect  # noqa: E402,F401
