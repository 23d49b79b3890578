"""A symmetric RABBIT gait as Bezier coefficients (codegen/models/rabbit_control.py's alpha).

The posture path is chosen so that the step closes on itself under the relabelling (legs
swapped at impact): the torso at a constant lean, the stance knee at a constant flexion, the
swing leg's angle mirroring the stance leg's (theta_sw = -theta, so the swing toe returns to
the ground at theta = theta_minus = -theta_plus) and the swing knee flexed by `lift` in
mid-swing, back to the stance flexion at both ends, extending through impact (alpha_4 >
alpha_5: the toe comes down transversally, not grazing).  Every end value of one step is the
start value of the next after the swap; the velocity mismatch at impact is taken up by the
hand-over (bipedsim/handover.py), so each step starts on y = 0.
"""

from __future__ import annotations

DEGREE = 5


def symmetric(theta_minus: float, lean: float, knee: float, lift: float) -> dict[str, float]:
    """alpha_<output>_<k> of the symmetric gait: theta from -theta_minus to theta_minus."""
    theta_plus = -theta_minus
    swing_leg = [-theta_plus + (k / DEGREE) * (theta_plus - theta_minus) for k in range(DEGREE + 1)]
    shape = (0.0, 1.0, 1.0, 1.0, 0.6, 0.0)
    values = {"torso": [lean] * (DEGREE + 1), "stance_knee": [knee] * (DEGREE + 1), "swing_leg": swing_leg,
              "swing_knee": [knee + lift * w for w in shape]}
    return {f"alpha_{o}_{k}": float(v) for o, vs in values.items() for k, v in enumerate(vs)}
