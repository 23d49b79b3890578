"""The papers' printed tables, typed in here from the papers (as quoted in SPEC.md), against
the models' parameters and the case settings.

These numbers are deliberately not read from the model specs (codegen/models/*.py) or
the case tables: a value mistyped there (say braun7's thigh r/l 0.323 -> 0.332) changes
the generated model, the Pinocchio builders that read the same parameters, and every
walk consistently, so only an independent copy of the printed table notices.
"""

import numpy as np
import pytest

import bipedsim
from bipedsim.cases import settings_table

# Olensek & Matjacic 2010, Table 1: segment, mass kg, length m, inertia about the mass centre kg m^2
OLENSEK_TABLE_1 = {"foot": (1, 0.15, 0.2), "shank": (5, 0.5, 0.6), "thigh": (7, 0.5, 0.8),
                   "pelvis": (7, 0.15, 0.8), "torso": (35, 0.4, 3.0)}
OLENSEK_HIP_MASS = 10
# Table 2: case, v_d m/s, q_T,d rad, Ldot_st,ankle,v,d m/s; all at cadence 110 steps/min
OLENSEK_TABLE_2 = {"case1": (0.8, 0.0, 0.2), "case2": (0.9, 0.0, 0.2), "case3": (1.0, 0.0, 0.2),
                   "case4": (0.9, 0.1, 0.2), "case5": (0.9, 0.2, 0.2), "case6": (0.9, 0.0, 0.1),
                   "case7": (0.9, 0.0, 0.3)}
OLENSEK_CADENCE = 110

# Braun & Goldfarb 2009, Table I (Winter): body height L = 1.8 m, mass M = 75 kg, I = m r^2;
# segment: l/L, l_c/l, m/M, r/l
BODY_HEIGHT, BODY_MASS = 1.8, 75.0
BRAUN_TABLE_I = {"upper_body": (0.288, 0.626, 0.6780, 0.496), "thigh": (0.245, 0.433, 0.1000, 0.323),
                 "shank": (0.246, 0.433, 0.0465, 0.302), "foot": (0.152, 0.250, 0.0145, 0.475)}
# the foot: toe 0.75 l4 ahead of the ankle, heel 0.25 l4 behind, ankle 0.039 L above the sole
# Table II: per state 1..4, k_d1..k_d4 (N m/rad), b_d1..b_d4 (N m s/rad), theta_l, theta_a (deg); theta_b = 85 deg
BRAUN_TABLE_II = {1: (400, 750, 30, 20, 50, 300, 5, 15, 68, 0), 2: (400, 70, 30, 20, 50, 1, 5, 15, 122, 0),
                  3: (400, 70, 0, 5, 50, 1, 1, 1, 122, 10), 4: (400, 0, 30, 5, 50, 0, 5, 1, None, 0)}
# the three gaits: k_d2 in state 1, theta_b (deg)
BRAUN_GAITS = {"braun-nominal": (750, 85.0), "braun-fast": (800, 82.5), "braun-slow": (655, 87.5)}


def test_olensek8_segments_are_table_1():
    p = bipedsim.load_model("olensek8").params
    for seg, (mass, length, inertia) in OLENSEK_TABLE_1.items():
        assert (p[f"{seg}_mass"], p[f"{seg}_length"], p[f"{seg}_inertia"]) == pytest.approx((mass, length, inertia),
                                                                                            rel=1e-12), seg
        assert p[f"{seg}_com"] == pytest.approx(length / 2, rel=1e-12), seg  # mass at the segment midpoint
    assert p["hip_mass"] == OLENSEK_HIP_MASS
    assert bipedsim.load_model("olensek8").total_mass() == pytest.approx(2 * (1 + 5 + 7) + 10 + 7 + 35, rel=1e-12)


@pytest.mark.parametrize("case", sorted(OLENSEK_TABLE_2))
def test_olensek8_cases_are_table_2(case):
    settings, _ = settings_table(case).resolve(case, {})
    v_d, q_T_d, ankle_rate = OLENSEK_TABLE_2[case]
    assert (settings["v_gait_d"], settings["q_T_d"], settings["Ldot_st_ankle_v_d"],
            settings["cad_gait_d"]) == pytest.approx((v_d, q_T_d, ankle_rate, OLENSEK_CADENCE), rel=1e-12, abs=1e-15)


def test_braun7_segments_are_table_1():
    p = bipedsim.load_model("braun7").params
    for seg, (l_L, lc_l, m_M, r_l) in BRAUN_TABLE_I.items():
        length, mass = l_L * BODY_HEIGHT, m_M * BODY_MASS
        assert p[f"{seg}_mass"] == pytest.approx(mass, rel=1e-12), seg
        assert p[f"{seg}_inertia"] == pytest.approx(mass * (r_l * length) ** 2, rel=1e-12), seg
        if seg == "foot":  # the foot has no length parameter: its toe and heel split l4
            assert (p["foot_toe"], p["foot_heel"]) == pytest.approx((0.75 * length, 0.25 * length), rel=1e-12)
            assert p["ankle_height"] == pytest.approx(0.039 * BODY_HEIGHT, rel=1e-12)
        else:
            assert p[f"{seg}_length"] == pytest.approx(length, rel=1e-12), seg
            assert p[f"{seg}_com"] == pytest.approx(lc_l * length, rel=1e-12), seg


@pytest.mark.parametrize("case", sorted(BRAUN_GAITS))
def test_braun7_gains_are_table_2(case):
    s, _ = settings_table(case).resolve(case, {})
    k_hip_1, theta_b = BRAUN_GAITS[case]
    assert s["theta_b"] == theta_b and s["k_hip_s1"] == k_hip_1
    for state, (k1, k2, k3, k4, b1, b2, b3, b4, theta_l, theta_a) in BRAUN_TABLE_II.items():
        got = (s["k_body"], s[f"k_hip_s{state}"], s[f"k_knee_s{state}"], s[f"k_ankle_s{state}"], s["b_body"],
               s[f"b_hip_s{state}"], s[f"b_knee_s{state}"], s[f"b_ankle_s{state}"], s[f"theta_a_s{state}"])
        want = (k1, k2 if state != 1 else k_hip_1, k3, k4, b1, b2, b3, b4, theta_a)
        assert got == want, (case, state)
        if theta_l is not None:  # state 4 has none
            assert s[f"theta_l_s{state}"] == theta_l, (case, state)


# RABBIT (Chevallereau et al. 2003, Table 1; Westervelt et al. 2007, Table 6.3): segment, mass kg,
# length m, mass centre m from its proximal joint (torso: above the hip; femur: below the hip;
# tibia: below the knee), inertia about the mass centre kg m^2
RABBIT_TABLE = {"torso": (12.0, 0.625, 0.2, 1.33), "femur": (6.8, 0.4, 0.163, 0.47),
                "tibia": (3.2, 0.4, 0.128, 0.2)}


def test_rabbit_segments_are_the_printed_table():
    model = bipedsim.load_model("rabbit")
    p = model.params
    for seg, values in RABBIT_TABLE.items():
        got = tuple(p[f"{seg}_{k}"] for k in ("mass", "length", "com", "inertia"))
        assert got == pytest.approx(values, rel=1e-12), seg
    # where the mass centres sit, by the energies of the model itself (not its parameter names):
    # standing straight on the left toe, hip at the legs' length; potential energy g sum m_i z_i
    (mt, lt, ct, it), (mf, lf, cf, i_f), (ms, ls, cs, i_s) = (RABBIT_TABLE[k] for k in ("torso", "femur", "tibia"))
    q = np.zeros(model.n)
    hip = lf + ls
    q[model.coordinates.index("z_hip")] = hip
    z_com = mt * (hip + ct) + 2 * mf * (hip - cf) + 2 * ms * (ls - cs)
    assert model.potential_energy(q) == pytest.approx(p["gravity"] * z_com, rel=1e-12)
    assert model.total_mass() == pytest.approx(mt + 2 * mf + 2 * ms, rel=1e-12)
    # the torso turning about the still hip at 1 rad/s: (I + m c^2) / 2
    qd = np.zeros(model.n)
    qd[model.coordinates.index("q_torso")] = 1.0
    assert model.kinetic_energy(q, qd) == pytest.approx(0.5 * (it + mt * ct ** 2), rel=1e-12)
    # a tibia turning about its still knee: (I + m c^2) / 2
    qd[:] = 0.0
    qd[model.coordinates.index("q_left_tibia")] = 1.0
    assert model.kinetic_energy(q, qd) == pytest.approx(0.5 * (i_s + ms * cs ** 2), rel=1e-12)
