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

# Every digest below was re-pinned when the step's Jacobian took the engine's
# and the converter's slopes from their maps' own cells (their derivatives)
# instead of central and forward differences over 0.5 and 0.05 rad/s
# (plant/src/model/engine.rs, converter.rs): the torques are the same
# functions, the implicit damping is not. The paper runs' CSVs moved by at
# most 0.19 rpm, 2.3 N m (recharge's launch, 0.26 s) and 0.2 mg of fuel;
# UDDS's fuel by 0.1 g (841.1 -> 841.2 g), its 70 mode switches the same, one
# engine start 20 ms earlier (1098.88 s); `hev audit` the same to 5 digits.
# The CSVs (not the traces: every candump byte the same) again when the step's
# arithmetic took products for quotients on its critical path (the solve by
# its pivots' reciprocals, the slip by one reciprocal, rpm by 30/pi, the
# friction law's k/w_th and the SOC's coulombs worked out once) and tanh's
# series below |x| = 0.1 (plant/src/model/friction.rs): each cell within
# 3e-13 of its column's largest value.

# Every digest again when the fuel was integrated at the point the engine's
# work is booked at (its applied torque at the step's midpoint speed) instead
# of the step's start (plant/src/model/mod.rs, #33): only the fuel columns of
# the CSVs moved (the paper runs' fuel by at most 0.5 mg, UDDS's 840.32 ->
# 840.04 g) and, in the traces, only PLANT_Energy frames (0x306: 4, 8 and 6
# of the paper runs' 38,000, 19,000 and 38,000 frames, 13,176 of UDDS's
# 1,574,350); every other cell and frame is the same bits. With it a 10 ms
# plant step gives UDDS's fuel within 0.0003 % of the 1 ms step's (0.63 %
# before).

PAPER = {
    "engine-drive": {
        "csv": "9977bf9667f5c568336c6b00cf06bb3341208ff34ca715e22e595ee7257a7e59",
        "log": "125b9f7d49618fbd6afb684f46bb3385c2733d4932a01569fb643359b090c3d5",
        "lockstep_log": "c1ed8ae029c08c0c2931a43001553ceb808d3d7e7cd1284ae3f0edb08ebe0c41",
    },
    "recharge": {
        "csv": "f9d3dfe19ccae4701126d178187fc1f3c9420020945d976fd1b478c986561940",
        "log": "af7039bc472197f1fc6b75ff55e0557cfc43d246ff380aa85fceeb9e84f10f09",
        "lockstep_log": "1b7316ea160065910c5fe55b46a088a45d94847f553da73bc397fede22267123",
    },
    "synergy": {
        "csv": "ab4ddd6a60585427081fb399284bc2c551c0db7d9757165e7b37e888fb4b6c6c",
        "log": "002ded5ede3db72c2460ed34f4b98ece6c9ab6133d4b7303331dd62c5c0784ef",
        "lockstep_log": "ae04973e655f594d7a1fabae7c2b4918049333a2e9adfa5c2a17d9281e206f54",
    },
}

# The whole EPA UDDS (1369 s, 136,900 ticks, 1.57 M frames with the handshake).
# The CSV was re-pinned when the actuators' lag stopped at its target instead
# of on a subnormal (plant/src/model/lag.rs): 105,754 cells of this CSV moved
# (57,043 of its 136,901 rows), each from a subnormal (|x| < 2.2e-308 N or
# N m: a released band's force and torque) to zero; every other cell and the
# trace are the same bits.
# Both again when the ECU stopped lurching (#34): Charging only after the car
# has been at rest 2 s, the engine stopped only after 0.5 s at rest, a brake
# lifted for 0.3 s before a launch, the MG bringing the sun to rest before
# the sun band closes out of Charging or Synergy, and the cycle driver's last
# metre of a stop braked by the speed alone. UDDS: 841.2 -> 840.3 g, 70 ->
# 30 mode switches, the two Charging entries on a rolling car gone, the
# largest jerk 45.5 -> 9.8 m/s^3. The paper's three runs are the same bits.
UDDS = {
    "csv": "2683a38a71e12d4f7210c334232de25e6a26e8f870606b1b61ef8bc5c82a709a",
    "lockstep_log": "8e728c40376a786abd37e640b9e914c6b325f7442d36a73a57a1fb97533ed08a",
}
