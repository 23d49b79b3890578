"""olensek8's clinical joint angles and moments, eq. (33), as bipedsim.human_gait reads them."""

from __future__ import annotations

import math

import numpy as np

from ..walking import WalkResult


def clinical_angles(result: WalkResult, side: str = "L") -> dict[str, np.ndarray]:
    """Eq. (33) for olensek8: ankle, knee, hip angles (deg) and moments (N m) of a leg."""
    c = {k: i for i, k in enumerate(result.coordinates)}
    u = {k: i for i, k in enumerate(result.inputs)}
    q, T = result.q, result.torques
    deg = 180.0 / math.pi
    return {
        "ankle_angle": (q[:, c[f"q{side}2"]] - q[:, c[f"q{side}1"]]) * deg - 90.0,
        "knee_angle": (q[:, c[f"q{side}2"]] - q[:, c[f"q{side}3"]]) * deg,
        "hip_angle": (q[:, c["qT"]] - q[:, c[f"q{side}3"]]) * deg,
        "ankle_moment": -T[:, u[f"T{side}1"]],
        "knee_moment": T[:, u[f"T{side}2"]],
        "hip_moment": T[:, u[f"T{side}3"]],
    }


def clinical(result: WalkResult, side: str = "left") -> dict[str, np.ndarray]:
    """A leg's angles (deg: hip, knee flexion, ankle dorsiflexion) and moments (N m, extensor positive:
    ankle plantarflexor, knee extensor, hip extensor) for bipedsim.human_gait."""
    a = clinical_angles(result, side[0].upper())  # eq. (33)
    # eq. (33)'s moments are -T1, T2, T3; T1 is plantarflexor, T2 a knee flexor, T3 a hip extensor
    return {"hip_flexion": a["hip_angle"], "knee_flexion": a["knee_angle"], "ankle_dorsiflexion": a["ankle_angle"],
            "ankle_moment": -a["ankle_moment"], "knee_moment": -a["knee_moment"], "hip_moment": a["hip_moment"]}
