"""Generates the engine tables of plant/vehicles/paper.toml.

The paper gives only "a look-up table of engine torque versus engine speed and
throttle position" (Fig. 3, not legible) and two appendix figures that
contradict each other (175 kW @ 5000 rpm needs 334 N.m, not 200 N.m). This map
keeps the torque figure, 200 N.m @ 4000 rpm, and is built from three stated
parts so that anyone can regenerate or change it:

- full-load (WOT) brake torque over speed, peak 200 N.m at 4000 rpm;
- part throttle limited by the air the throttle lets through (choked flow):
  indicated power P_i = P_i,max * A(throttle), indicated torque P_i / omega,
  never above the full-load indicated torque;
- friction torque 6 + 0.003 * rpm N.m (Chen-Flynn-like, linear in speed).

Brake torque = indicated - friction. Run: python3 plant/tools/engine_map.py
"""
import math

SPEED_RPM = [0, 600, 800, 1000, 1200, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 5000, 5500, 6000, 6500, 7000, 7500]
WOT_BRAKE_NM = [120, 135, 140, 146, 152, 160, 172, 182, 190, 196, 200, 197, 188, 174, 156, 134, 108, 80]
THROTTLE_PCT = [0, 2, 5, 10, 15, 20, 30, 40, 60, 80, 100]
# Effective open area of the throttle, as a fraction of wide open (0 %: the
# idle bypass air).
AREA = [0.004, 0.007, 0.012, 0.030, 0.055, 0.085, 0.16, 0.25, 0.45, 0.70, 1.0]


BSFC_SPEED_RPM = [600, 1000, 1500, 2000, 3000, 4000, 5000, 6000, 7000]
BSFC_TORQUE_NM = [5, 10, 20, 40, 60, 80, 100, 140, 200]
LHV_J_PER_KG = 43e6


def friction_nm(rpm):
    return 6.0 + 0.003 * rpm


def main():
    wot_ind = [t + friction_nm(n) for n, t in zip(SPEED_RPM, WOT_BRAKE_NM)]
    p_i_max = max(t * n * math.pi / 30 for n, t in zip(SPEED_RPM, wot_ind))
    rows = []
    for a in AREA:
        row = []
        for n, t_ind_wot in zip(SPEED_RPM, wot_ind):
            if n == 0:
                row.append(0.0)  # a stopped engine makes no torque
                continue
            w = n * math.pi / 30
            t_ind = min(t_ind_wot, p_i_max * a / w)
            row.append(round(t_ind - friction_nm(n), 1))
        rows.append(row)
    print("speed_axis_rpm = %s" % SPEED_RPM)
    print("throttle_axis_pct = %s" % THROTTLE_PCT)
    print("torque_map_nm = [")
    for th, row in zip(THROTTLE_PCT, rows):
        print("  %s, # %d %%" % (row, th))
    print("]")
    print("# P_i,max = %.0f W" % p_i_max)
    # Fuel map: Willans line. Fuel power = indicated power / eta_i, with an
    # indicated efficiency that is best in mid speeds; LHV of petrol 43 MJ/kg.
    print("bsfc_speed_axis_rpm = %s" % BSFC_SPEED_RPM)
    print("bsfc_torque_axis_nm = %s" % BSFC_TORQUE_NM)
    print("bsfc_map_g_per_kwh = [")
    for t in BSFC_TORQUE_NM:
        row = []
        for n in BSFC_SPEED_RPM:
            eta_i = 0.38 - 0.04 * ((n - 3000) / 3000) ** 2
            row.append(round(3.6e9 / (LHV_J_PER_KG * eta_i) * (t + friction_nm(n)) / t, 1))
        print("  %s, # %g N.m" % (row, t))
    print("]")


if __name__ == "__main__":
    main()
