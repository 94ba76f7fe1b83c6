"""Behaviour pinned byte for byte: SHA-256 digests of runs' CSVs and candump
traces, one table for both suites.

- `log`: `hev run NAME --log` (ECU + plant on the in-process bus);
- `lockstep_log`: the bus of the two-process lockstep, `hev plant --lockstep`
  against `hev ecu --lockstep` on vcan0 (tests/vcan), which the in-process
  bus gives too with `hev run --log --handshake` (tests/test_digests.py): the
  two are held to the same digest, so each suite checks its half;
- `csv`: the run's CSV, the same from every one of them.

All runs start their traces at T0. A refactoring leaves these unchanged; a
change meant to move results (physics, calibration, frame layout) updates
them in the same commit and says why.
"""
T0 = 1765000000  # 2025-12-06 05:46:40 UTC

PAPER = {
    "engine-drive": {
        "csv": "f0b5ab6d9367654953a7266928254465b4a299dc2b4f76acf591c9ed21f0da64",
        "log": "bd4c16127ec8b26cfe226713e01f1b90991c065f4eeeb255b3ba0f4b0bbd20c9",
        "lockstep_log": "6e4b6bca61af2bacf55693d5284fb627a1b04d8815f8f41c6290e9012c623619",
    },
    "recharge": {
        "csv": "20ad175b601df7a2ac3bd358987ec5a7f17fdb3106bbad97a6468ebeae3890b6",
        "log": "83d57d2095c517cc90172f97c11d87ce8dce20e23b9f6aae83653d93ffb8eabe",
        "lockstep_log": "f053fdc008d4fb7550c7c32cb3415b44afbe2f00469f7a86b5b081cc01440913",
    },
    "synergy": {
        "csv": "7d68df9e5c0f131003b0e5d1b27b96e6936bc6495d968964a337c78b2322a8e9",
        "log": "159b4cb5ea1878f883465414f9d28ecba6044f59add0d69d4b83841c5296223e",
        "lockstep_log": "8d0516abe3a1abe66a1dc3466ffb95c4ad4fb84c8d5e45cc88bb110843f5beec",
    },
}

# The whole EPA UDDS (1369 s, 136,900 ticks, 1.57 M frames with the handshake).
# The CSV was re-pinned when the actuators' lag stopped at its target instead
# of on a subnormal (plant/src/model/lag.rs): 105,754 cells of this CSV moved
# (57,043 of its 136,901 rows), each from a subnormal (|x| < 2.2e-308 N or
# N m: a released band's force and torque) to zero; every other cell and the
# trace are the same bits.
UDDS = {
    "csv": "87842ff6085a1539400684162a1368bfad4ae9791a1b0eb4ffd2cad6104bebbc",
    "lockstep_log": "ee3b5396597874f41b5cbde6bc09f29e54cbffc9aaaf3f53008e5ea66d1236ea",
}
