"""Measuring a gait: normal walking's bands, the olensek8 targets and the paper's trend windows,
on hand-made cycles whose answers are known, and on a short real run."""

import json

import numpy as np
import pytest

import bipedsim
from bipedsim import analysis, human_gait
from bipedsim.cases import settings_table, walker_for
from bipedsim.cli import main
from bipedsim.olensek import fidelity, trends
from bipedsim.walking import StepRecord, WalkResult

O8_Q = ("qL1", "qL2", "qL3", "qR1", "qR2", "qR3", "qP", "qT", "xH", "zH")
O8_U = ("TL1", "TL2", "TL3", "TR1", "TR2", "TR3", "TT")
MASS, G = 76.0, 10.0  # body mass and gravity of the hand-made results: weight 760 N
PCT = np.arange(0.0, 100.0001, 0.5)  # one cycle of 1 s, a sample every 0.5 %


def o8_phase(pct):
    """Fig. 10's phases: DS 0-5 %, left SS 5-50 %, DS 50-55 %, left swing 55-100 %."""
    return np.select([pct < 5, pct < 50, pct < 55], ["ds_right", "ss_left", "ds_left"], "ss_right")


def o8_result(knee, ankle, hip, Fz_left, Fx_left=None, torques=None, steps=(), pct=PCT):
    """An olensek8 WalkResult over one cycle with the left leg's eq. (33) angles (deg), the
    left foot's forces (BW) and the torques given; the right foot carries no force."""
    n = len(pct)
    q = np.zeros((n, 10))
    r = np.radians
    q[:, 1] = r(knee)  # qL3 = 0: knee = qL2 - qL3
    q[:, 0] = q[:, 1] - r(ankle + 90.0)  # ankle = qL2 - qL1 - 90
    q[:, 7] = r(hip)  # hip = qT - qL3
    q[:, 9] = 1.0
    F = np.zeros((n, 4))
    F[:, 1] = Fz_left * MASS * G
    F[:, 0] = (np.zeros(n) if Fx_left is None else Fx_left) * MASS * G
    phase = o8_phase(pct)
    contact = np.column_stack([phase != "ss_right", phase != "ss_left"])
    t = pct / 100.0
    return WalkResult(
        model="olensek8", case="hand", status="walking", reason="", coordinates=O8_Q, inputs=O8_U, t=t,
        x=np.hstack([q, np.zeros_like(q)]), phase=phase, torques=np.zeros((n, 7)) if torques is None else torques,
        forces=F, events=[], steps=list(steps), settings={"v_gait_d": 1.0, "cad_gait_d": 110.0},
        params={"gravity": G}, wall_time=1.0,
        extra={"weight": MASS * G, "in_contact": contact, "reference_x": t,
               "strikes": [{"t": 0.0, "k": 0, "leg": "left", "state": [0.0]},
                           {"t": 1.0, "k": 2, "leg": "left", "state": [0.0]}]})


def mid(name, pct=PCT):
    return human_gait.NORMAL_WALKING[name].mid_line(pct)


def test_mid_line_passes_through_the_events_and_wraps():
    knee = human_gait.NORMAL_WALKING["knee_flexion"]
    assert knee.mid_line([0, 15, 40, 60, 71.5]) == pytest.approx([2.5, 17.5, 5.5, 37.5, 62.5])
    assert knee.mid_line(27.5) == pytest.approx((17.5 + 5.5) / 2)
    # periodic: from the swing peak (71.5 %, 62.5) to the next contact (100 %, 2.5)
    assert knee.mid_line(85.75) == pytest.approx((62.5 + 2.5) / 2)
    assert knee.mid_line(100.0) == pytest.approx(2.5)
    hip = human_gait.NORMAL_WALKING["hip_moment"]  # no event at 0: 0 % lies between mid-swing and the peak
    assert hip.mid_line(0.0) == pytest.approx(0.8 * 20 / 27.5)
    assert human_gait.NORMAL_WALKING["vertical_force"].mid_line(80.0) == 0.0  # off the ground


def test_comparison_of_a_hand_made_cycle():
    """Each quantity = its mid-line + a known offset: event values are mid + offset, the RMS the offset."""
    off = {"knee_flexion": 3.0, "ankle_dorsiflexion": -4.0, "hip_flexion": 0.0, "vertical_force": 0.0,
           "horizontal_force": 0.02, "ankle_moment": 0.5, "knee_moment": -0.25, "hip_moment": 0.1}
    v = {k: mid(k) + o for k, o in off.items()}
    T = np.zeros((len(PCT), 7))
    T[:, 0] = v["ankle_moment"] * MASS  # T_L1 is plantarflexor
    T[:, 1] = -v["knee_moment"] * MASS  # T_L2 a knee flexor
    T[:, 2] = v["hip_moment"] * MASS  # T_L3 a hip extensor
    res = o8_result(v["knee_flexion"], v["ankle_dorsiflexion"], v["hip_flexion"], v["vertical_force"],
                    v["horizontal_force"], T)
    c = human_gait.compare(res)
    for name, o in off.items():
        q = c["quantities"][name]
        assert q["rms_to_mid_line"] == pytest.approx(abs(o), abs=1e-9), name
        for e in q["events"]:
            assert e["model"] == pytest.approx(e["mid"] + o, abs=1e-9), (name, e["event"])
    knee = {e["event"]: e for e in c["quantities"]["knee_flexion"]["events"]}
    assert knee["swing peak"]["model"] == pytest.approx(65.5) and not knee["swing peak"]["inside"]
    assert knee["contact"]["model"] == pytest.approx(5.5) and not knee["contact"]["inside"]  # band 0-5
    ankle = {e["event"]: e["inside"] for e in c["quantities"]["ankle_dorsiflexion"]["events"]}
    assert ankle["contact"] and not ankle["loading"]  # -4 in [-5, 5]; -10 not in [-7, -5]
    humps = c["quantities"]["vertical_force"]["humps"]  # the mid-line's own: 1.15, 0.75, 1.15
    assert (humps["first"], humps["first_percent"]) == (pytest.approx(1.15), 13.5)
    assert (humps["valley"], humps["valley_percent"]) == (pytest.approx(0.75), 30.0)
    assert (humps["second"], humps["second_percent"]) == (pytest.approx(1.15), 47.5)
    assert c["timing"]["toe_off_percent"] == pytest.approx(54.5)  # the left foot's last contact sample
    assert c["timing"]["double_support_percent"] == pytest.approx((4.5 + 4.5) / 2)  # 0-4.5 and 50-54.5


def test_an_offset_on_half_the_cycle_gives_its_rms():
    """+2 deg over the first half, -2 over the second: RMS 2 whatever the shape."""
    v = mid("hip_flexion") + np.where(PCT < 50, 2.0, -2.0)
    res = o8_result(mid("knee_flexion"), mid("ankle_dorsiflexion"), v, mid("vertical_force"))
    q = human_gait.compare(res)["quantities"]
    # the step between 49.5 % and 50 % weighs (2^2 + 2^2)/2, the same as the rest
    assert q["hip_flexion"]["rms_to_mid_line"] == pytest.approx(2.0, abs=1e-9)
    assert q["knee_flexion"]["rms_to_mid_line"] == pytest.approx(0.0, abs=1e-9)
    dbl = o8_result(mid("knee_flexion"), mid("ankle_dorsiflexion"), mid("hip_flexion") + 2 * (v - mid("hip_flexion")),
                    mid("vertical_force"))
    assert human_gait.compare(dbl)["quantities"]["hip_flexion"]["rms_to_mid_line"] == pytest.approx(4.0)


def test_force_humps_and_value_at_an_event():
    pct = np.array([0, 10, 20, 30, 30, 40, 50, 60.0])
    f = np.array([0, 1.0, 0.8, 0.8, 0.6, 1.2, 0.9, 0.0])  # a plateau at 20-30, a drop at the 30 % event
    h = human_gait.force_humps(f, pct)
    assert (h["first"], h["first_percent"], h["second"], h["second_percent"]) == (1.0, 10.0, 1.2, 40.0)
    assert (h["valley"], h["valley_percent"], h["n_local_maxima"]) == (0.6, 30.0, 2)
    assert human_gait.value_at(pct, f, 30.0) == 0.6  # the sample after the event
    assert human_gait.value_at(pct, f, 35.0) == pytest.approx(0.9)
    one = human_gait.force_humps(np.array([0, 1.0, 0.5, 0.2, 0.0]), np.array([0, 10, 20, 30, 40.0]))
    assert one["first"] == 1.0 and one["second"] is None and one["valley"] is None


def steps12():
    return [StepRecord(k=k, leg="left" if k % 2 else "right", t_start=0.5 * (k - 1), t_end=0.5 * k, speed=1.0,
                       step_length=0.5, double_support=0.05, min_normal_force=100.0, push_off_velocity=0.1 * k)
            for k in range(1, 13)]


def fidelity_cycle():
    """Stance knee down to 5 deg at 27.5 %, swing knee up to 60 at 77.5 %; the left vertical force
    the normal mid-line plus a 1 BW spike on the first single-support sample; T_L3 = 5 N m/kg in
    left single support."""
    knee = np.where(PCT <= 55, 30 - 25 * np.sin(np.pi * PCT / 55), 30 + 30 * np.sin(np.pi * (PCT - 55) / 45))
    Fz = mid("vertical_force") + np.where(PCT == 5.0, 1.0, 0.0)
    T = np.zeros((len(PCT), 7))
    T[o8_phase(PCT) == "ss_left", 2] = 5.0 * MASS
    return o8_result(knee, mid("ankle_dorsiflexion"), mid("hip_flexion"), Fz, torques=T, steps=steps12())


def test_fidelity_targets_of_a_hand_made_cycle():
    f = fidelity.targets(fidelity_cycle())
    at5 = 1.15 * 5 / 13.5
    assert f["stance_knee_min_deg"] == pytest.approx(5.0) and f["stance_knee_min_percent"] == pytest.approx(27.5)
    assert f["swing_knee_peak_deg"] == pytest.approx(60.0)
    assert f["max_vertical_force_bw"] == pytest.approx(1 + at5)
    assert f["max_vertical_force_jump_bw"] == pytest.approx(1 + at5 - 1.15 * 4.5 / 13.5)  # 4.5 % -> 5 %
    assert f["max_vertical_force_jump_at"] == {"t": 0.05, "percent": 5.0, "foot": "left",
                                               "phases": ["ds_right", "ss_left"]}
    assert f["max_joint_moment_nm_per_kg"] == pytest.approx(5.0) and f["max_joint_moment_at"]["joint"] == "TL3"
    assert f["max_switch_moment_jump_nm_per_kg"] == pytest.approx(5.0)
    assert f["max_switch_moment_jump_at"]["phases"] == ["ds_right", "ss_left"]
    assert f["push_off_velocity"] == pytest.approx(np.mean([0.1 * k for k in range(3, 13)]))  # last 10 steps
    assert f["push_off_velocity_last"] == pytest.approx(1.2)
    h = f["vertical_force_humps"]  # the spike is the first hump now; the valley the sample after it
    assert (h["first"], h["first_percent"]) == (pytest.approx(1 + at5), 5.0)
    assert (h["valley"], h["valley_percent"]) == (pytest.approx(1.15 * 5.5 / 13.5), 5.5)
    assert (h["second"], h["second_percent"], h["n_local_maxima"]) == (pytest.approx(1.15), 47.5, 3)
    assert f["step_length_desired"] == pytest.approx(60 / 110)  # 2 v_d / cad / 2, cadence 110/min
    assert f["step_length_ratio"] == pytest.approx(0.5 / (60 / 110))
    assert f["double_support_fraction"] == pytest.approx(0.05)


def test_paper_windows_on_a_hand_made_cycle():
    """Events at other percents than Fig. 10's: the windows follow them piecewise linearly."""
    pct = np.arange(0.0, 100.0001, 1.0)
    phase = np.select([pct < 10, pct < 55, pct < 65], ["ds_right", "ss_left", "ds_left"], "ss_right")
    ev = trends.cycle_events(phase, pct)
    assert ev == {"left_strike": 0.0, "right_take_off": 10.0, "right_strike": 55.0, "left_take_off": 65.0,
                  "next_left_strike": 100.0}
    w = trends.paper_windows(ev)
    # 10 % of the paper is 5/45 into its SS (5-50 %): here 10 + 45 * 5/45 = 15; 40 % -> 10 + 45 * 35/45 = 45
    assert w["early_stance"] == pytest.approx((0.0, 15.0))
    assert w["midstance"] == pytest.approx((15.0, 45.0))
    assert w["push_off"] == pytest.approx((45.0, 55.0))
    assert w["terminal_stance"] == pytest.approx((55.0, 65.0))
    same = trends.paper_windows(trends.cycle_events(o8_phase(PCT), PCT))  # Fig. 10's own timing
    assert same == {"early_stance": (0, 10), "midstance": (10, 40), "push_off": (40, 50), "terminal_stance": (50, 55)}


def test_trend_measures_in_their_windows():
    """Knee 40 in midstance (10-40 %), else 0; the left vertical force peaks at the first DS
    sample after push off (50 %, outside the window) and at 45 % inside it; the ankle swings
    only inside push off and terminal stance."""
    knee = np.where((PCT >= 10) & (PCT <= 40), 40.0, 0.0)
    Fz = np.zeros(len(PCT))
    Fz[PCT == 45.0], Fz[PCT == 50.0] = 1.1, 3.0
    # ankle: 2 in midstance, 0 -> -30 over push off and terminal stance (40-54.5 %, the last DS sample), 5 in swing
    ankle = np.select([PCT < 10, PCT < 40, PCT < 55], [0.0, 2.0, -30 * (PCT - 40) / 14.5], 5.0)
    m = trends.cycle_measures(o8_result(knee, ankle, np.zeros(len(PCT)), Fz))
    assert m["push_off_peak_grf"] == pytest.approx(1.1 * MASS * G)  # not the 3.0 of the DS sample
    assert m["midstance_knee_flexion"] == pytest.approx(40.0)
    assert m["push_off_ankle_rom"] == pytest.approx(30.0)  # not 32 (from midstance) nor 35 (with swing)
    assert m["ankle_rom"] == pytest.approx(35.0)


@pytest.mark.parametrize("name, joints", [("olensek8", {"ankle": "TL1", "knee": "TL2", "hip": "TL3"}),
                                          ("braun7", {"ankle": "u6", "knee": "u5", "hip": "u4"})])
def test_moment_signs_oppose_the_flexion_their_torque_drives(name, joints):
    """A positive (extensor) moment must drive its joint's clinical angle towards extension:
    moving q along the torque's column of B (the direction it does work in) must lower the
    flexion (dorsiflexion) angle when the reported moment is positive."""
    model = bipedsim.load_model(name)
    q0 = np.zeros(model.n)
    if name == "olensek8":
        q0[[0, 3]], q0[9] = -1.3, 1.0
        q0[[1, 4]], q0[[2, 5]] = 0.3, -0.1
    else:
        q0[2:] = np.radians([85, 105, 80, 5, 110, 85, 5])
        q0[1] = 1.2
    B = model.input_matrix(q0)
    angle = {"ankle": "ankle_dorsiflexion", "knee": "knee_flexion", "hip": "hip_flexion"}
    for joint, u in joints.items():
        k = model.inputs.index(u)
        x = np.zeros((2, 2 * model.n))
        x[0, :model.n], x[1, :model.n] = q0, q0 + 1e-4 * B[:, k]
        T = np.zeros((2, model.m))
        T[:, k] = 1.0
        res = WalkResult(model=name, case="-", status="walking", reason="", coordinates=model.coordinates,
                         inputs=model.inputs, t=np.array([0.0, 1.0]), x=x, phase=np.array(["a", "a"]),
                         torques=T, forces=np.zeros((2, 4)), events=[], steps=[], settings={},
                         params={"gravity": 10.0}, wall_time=1.0, extra={"weight": 10.0})
        v = human_gait.joint_quantities(res)
        moment, d_angle = v[f"{joint}_moment"][0], np.diff(v[angle[joint]])[0]
        assert abs(moment) == pytest.approx(1.0) and abs(d_angle) > 1e-4, joint
        assert moment * d_angle < 0, (name, joint)


def test_braun7_clinical_angles_by_hand():
    from bipedsim.braun.analysis import clinical_angles

    model = bipedsim.load_model("braun7")
    q = np.radians([0, 0, 80, 95, 100, 2, 110, 85, 5.0])  # upper body leaning 10 deg forward
    q[0], q[1] = 0.0, 1.2
    res = WalkResult(model="braun7", case="-", status="walking", reason="", coordinates=model.coordinates,
                     inputs=model.inputs, t=np.array([0.0]), x=np.concatenate([q, np.zeros(9)])[None, :],
                     phase=np.array(["a"]), torques=np.array([[1.0, 2, 3, 4, 5, 6]]), forces=np.zeros((1, 4)),
                     events=[], steps=[], settings={}, params={}, wall_time=1.0)
    left, right = clinical_angles(res, "left"), clinical_angles(res, "right")
    assert (left["hip_angle"][0], left["knee_angle"][0], left["ankle_angle"][0]) == pytest.approx((30, 25, 10))
    assert (right["hip_angle"][0], right["knee_angle"][0], right["ankle_angle"][0]) == pytest.approx((15, -5, -8))
    assert (left["hip_moment"][0], left["knee_moment"][0], left["ankle_moment"][0]) == (-4, 5, -6)


@pytest.fixture(scope="module")
def case3_20():
    s, p = settings_table("case3").resolve("case3", {})
    return walker_for("case3").run("case3", s, p, steps=20, duration=None)


def test_fidelity_of_a_real_run_matches_its_arrays(case3_20):
    """The targets of 20 steps of case3 against the same figures computed here from the arrays."""
    r = case3_20
    f = analysis.summary(r)["fidelity"]
    cyc = analysis.last_cycle(r)
    ph, W = r.phase[cyc], r.extra["weight"]
    from bipedsim.olensek.clinical import clinical_angles

    knee = clinical_angles(r)["knee_angle"][cyc]
    stance = np.isin(ph, ["ds_right", "ss_left", "ds_left"])
    stance[-1] = stance[-2] = False  # the next cycle's first samples (the left toe strike again)
    assert f["stance_knee_min_deg"] == pytest.approx(knee[stance].min())
    assert f["swing_knee_peak_deg"] == pytest.approx(knee[ph == "ss_right"].max())
    assert f["max_vertical_force_bw"] == pytest.approx(r.forces[cyc][:, [1, 3]].max() / W)
    mass = W / r.params["gravity"]
    assert f["max_joint_moment_nm_per_kg"] == pytest.approx(np.abs(r.torques[cyc]).max() / mass)
    sw = [i for i in range(1, len(ph)) if ph[i] != ph[i - 1]]
    jump = max(np.abs(r.torques[cyc][i] - r.torques[cyc][i - 1]).max() for i in sw) / mass
    assert f["max_switch_moment_jump_nm_per_kg"] == pytest.approx(jump)
    assert f["push_off_velocity"] == pytest.approx(np.mean([s.push_off_velocity for s in r.steps[-10:]]))
    assert f["double_support_fraction"] == analysis.settled(r)["double_support_fraction"]


def test_cli_json_has_the_comparison_and_the_targets(tmp_path):
    out = tmp_path / "s.json"
    assert main(["run", "case3", "--steps", "6", "--quiet", "--json", str(out), "--out", str(tmp_path)]) == 0
    d = json.loads(out.read_text())
    assert set(d["human_comparison"]["quantities"]) == set(human_gait.NORMAL_WALKING)
    assert d["fidelity"]["step_length_desired"] == pytest.approx(60 / 110)
    assert (tmp_path / "gait_cycle.png").stat().st_size > 10_000
