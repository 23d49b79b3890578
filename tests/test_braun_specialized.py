"""braun7's functions specialized to a row mask and to p_c = p against the masked ones: the same
numbers at walking states (bit for bit: the specialization folds 0/1 products, x * 1 = x and
x + 0 = x exactly, and merges the controller's M, A and solves with the plant's, the same
operations on the same values), the same whole runs, and the choice of which a mode calls."""

import math

import numpy as np
import pytest

import bipedsim
import bipedsim.braun.walker as walker
from bipedsim.braun import run
from bipedsim.braun.system import C_MODEL, GUARD_OPTIONS, SPECIALIZED, SPECIALIZED_MASKS, row_mask, specialization
from bipedsim.cases import settings_table
from bipedsim.generated import model_entry

HOT = SPECIALIZED["functions"]
FEASIBLE = {"contact_release": "feasible", "init_from": "cycle"}


def nominal(extra=None, duration=4.0, **kwargs):
    settings, params = settings_table("braun-nominal").resolve("braun-nominal", extra or {})
    return run("braun-nominal", settings, params, steps=None, duration=duration, **kwargs)


@pytest.fixture(scope="module")
def walk():
    return nominal(duration=10.0)


@pytest.fixture(scope="module")
def model():
    return bipedsim.load_model("braun7")


def visited(walk):
    """{mask: (p, c, m, states)}: the listed masks braun-nominal visits, each with ten samples of its
    longest mode."""
    out = {}
    for name, inputs in walk.extra["mode_inputs"].items():
        key = "".join(str(int(v)) for v in inputs["m"])
        on = walk.phase == name
        if key in SPECIALIZED_MASKS and on.sum() > (len(out[key][3]) if key in out else 0):
            out[key] = (inputs["p"], inputs["c"], inputs["m"], walk.x[on][np.linspace(0, on.sum() - 1, 10).astype(int)])
    return out


def guard_options(use_desired: float) -> np.ndarray:
    o = {"use_desired": use_desired, "y_fall": 0.5, "push_start": 1e9, "push_end": 1e9, "gap_allowance": 1e-4,
         "stall_deadline": 3.0} | {f"release_{k}": 1.0 for k in ("right_toe", "right_heel", "left_toe", "left_heel")}
    return np.array([o.get(name, 0.0) for name in GUARD_OPTIONS])


def test_the_manifest_lists_the_specialized_masks_and_every_function_is_there():
    functions = model_entry("braun7")["functions"]
    assert len(SPECIALIZED_MASKS) == 8 and all(len(m) == 10 and set(m) <= {"0", "1"} for m in SPECIALIZED_MASKS)
    for mask in SPECIALIZED_MASKS:
        for name in HOT:
            special, masked = functions[name + SPECIALIZED["suffix"].format(mask=mask)], functions[name]
            assert special["inputs"] == masked["inputs"] and special["outputs"] == masked["outputs"]
        jacobian = functions["gauss_jacobian" + SPECIALIZED["suffix"].format(mask=mask)]  # the benchmark's
        assert jacobian["library"] == "derivatives" and jacobian["inputs"] == functions["gauss_jacobian"]["inputs"]


def test_braun_nominal_visits_every_listed_mask(walk):
    assert set(visited(walk)) == SPECIALIZED_MASKS


@pytest.mark.parametrize("mask", sorted(SPECIALIZED_MASKS))
def test_specialized_functions_equal_the_masked_ones_bit_for_bit(model, walk, mask):
    p, c, m, X = visited(walk)[mask]
    suffix = specialization(m, p, c)
    assert suffix == f"_m{mask}"
    f = model.functions
    n = model.n
    for x in X:
        args = {"gauss_dynamics": (x[:n], x[n:], p, c, m), "gauss_affine": (x[:n], x[n:], p, c, m),
                "gauss_closed_loop": (x, 0.0, p, c, m), "gauss_step": (x, 0.0, 2e-3, p, c, m),
                "gauss_loop_step": (x, 0.0, 2e-3, p, c, m, guard_options(0.0)),
                "gauss_guards": (x, 0.0, p, c, m, guard_options(1.0))}
        args["gauss_loop_step_fsal"] = (*args["gauss_loop_step"], f["gauss_closed_loop"](x, 0.0, p, c, m)[0][:, 0].copy())
        assert set(args) == set(HOT)
        for name, a in args.items():
            masked = [o.copy() for o in f[name](*a)]
            special = f[name + suffix](*a)
            for k, (u, v) in enumerate(zip(masked, special)):
                assert np.isfinite(u).all()
                np.testing.assert_array_equal(v, u, err_msg=f"{name}{suffix} output {k}")


def _summary_numbers(result) -> dict:
    return {k: v for k, v in result.extra["summary"].items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)}


@pytest.mark.parametrize("extra", [{}, FEASIBLE], ids=["desired", "feasible"])
def test_a_whole_run_is_the_masked_run(monkeypatch, extra):
    chosen = []
    monkeypatch.setattr(walker, "specialization", lambda *a: chosen.append(specialization(*a)) or chosen[-1])
    special = nominal(extra)
    assert any(chosen) and set(chosen) - {""}  # the specialized functions ran
    monkeypatch.setattr(walker, "specialization", lambda *a: "")
    masked = nominal(extra)
    assert special.status == masked.status == "walking"
    assert [e.name for e in special.events] == [e.name for e in masked.events]
    assert max(abs(a.t - b.t) for a, b in zip(special.events, masked.events)) <= 1e-9
    a, b = _summary_numbers(special), _summary_numbers(masked)
    assert a.keys() == b.keys() and len(a) > 10
    for k in a:
        assert abs(a[k] - b[k]) <= 1e-9 * max(1.0, abs(b[k])), k
    np.testing.assert_allclose(special.torques, masked.torques, rtol=0, atol=1e-9)


def test_a_model_error_run_takes_the_masked_functions(monkeypatch):
    chosen = []
    monkeypatch.setattr(walker, "specialization", lambda *a: chosen.append(specialization(*a)) or chosen[-1])
    r = nominal({"controller_mass_scale": 1.02}, duration=1.5)
    assert len(r.entries) > 2 and chosen and set(chosen) == {""}


def test_the_choice_needs_a_listed_mask_and_the_plants_model_bit_for_bit(model):
    p = np.array(model.p)
    c = np.r_[np.zeros(C_MODEL.start), p]
    listed = row_mask({"right_toe", "right_heel", "right_knee"})
    assert specialization(listed, p, c) == "_m1111000010"
    off = c.copy()
    off[C_MODEL.start] = np.nextafter(off[C_MODEL.start], np.inf)  # one ulp of the controller's model
    assert specialization(listed, p, off) == ""
    unlisted = row_mask({"right_toe", "right_heel", "left_toe", "right_knee"})  # 0.2 % of braun-nominal
    assert "".join(str(int(v)) for v in unlisted) not in SPECIALIZED_MASKS
    assert specialization(unlisted, p, c) == ""


def test_an_unlisted_mode_runs_on_the_masked_functions(monkeypatch):
    seen = {}

    def spy(m, p, c):
        seen["".join(str(int(v)) for v in m)] = suffix = specialization(m, p, c)
        return suffix

    monkeypatch.setattr(walker, "specialization", spy)
    nominal(duration=10.0)
    unlisted = {k: v for k, v in seen.items() if k not in SPECIALIZED_MASKS}
    assert unlisted and set(unlisted.values()) == {""}
    assert all(v == f"_m{k}" for k, v in seen.items() if k in SPECIALIZED_MASKS)


def test_braun7_pieces_are_balanced():
    """Each specialization's functions share a piece; a small callee (the guard terms every mode's
    guards call) does not tie them all into one (codegen/export.py, compile_units)."""
    files = model_entry("braun7")["files"]
    sizes = [f["bytes"] for k, f in files.items() if k.split("_")[0] == "c"]
    assert len(sizes) == 4 and max(sizes) <= 1.5 * min(sizes)
