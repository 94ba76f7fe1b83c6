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
        "csv": "1b3e6e5f6c340d973c1baf4a267114d945c259e815269f390e9eeb4c601b077d",
        "log": "826bf397ac3a330aaa5831238106bcdeb81cca27e32488ae01b81d2fbed4c698",
        "lockstep_log": "bc1329bc817a064e0bc155896c7533ecada843c9430b0a781bfc0be55b912b7a",
    },
    "recharge": {
        "csv": "3102d60f8f9bccbab1085c0dc76e7cb63bf0b4956e00a02fd049c04728d293ba",
        "log": "3b8a39e233d0260330b65869ab72db44351f7ce552029c831fe5e905a2cdfe6a",
        "lockstep_log": "395e752d7032d71043c7d860a99748380a6f4222a5becef502d3678924bf5919",
    },
    "synergy": {
        "csv": "b44bab72d825e0bb4e6ad762b44e51a6e02a00e2a7468aac1cbd38873bd8a9dd",
        "log": "159b4cb5ea1878f883465414f9d28ecba6044f59add0d69d4b83841c5296223e",
        "lockstep_log": "8d0516abe3a1abe66a1dc3466ffb95c4ad4fb84c8d5e45cc88bb110843f5beec",
    },
}

# The whole EPA UDDS (1369 s, 136,900 ticks, 1.57 M frames with the handshake).
UDDS = {
    "csv": "77ea49a6980f59519c10d5e9a1c34aeef0aed2568dae3a25a8601a2c3b3ac330",
    "lockstep_log": "a0fb1cf9b601ce9be742791974cedb315fc8cbdae63b54b8c664880503a9fd3c",
}
