"""Between-step control, eqs. (30)-(31): adapt the push-off after every step."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PushOffAdaptation:
    """The desired virtual stance-leg lengthening velocity at SS end, step by step.

    Eq. (30) with the sign the paper's text describes (SPEC.md erratum: as printed it is
    positive feedback): the push-off grows when the gait is too slow,

        Ldot^k = Ldot^(k-1) + kp (v_d - v^(k-1)) + kd (v^(k-2) - v^(k-1)),

    with v^k of eq. (31), the hip's mean forward speed over step k (SS start to DS end).
    The first update has no v^(k-2) and leaves out the kd term.
    """

    v_d: float
    kp: float
    kd: float
    Ldot: float
    speeds: list[float] = field(default_factory=list)

    def step_done(self, v: float) -> float:
        """Record v^(k-1) of the finished step; return Ldot^k for the next one."""
        previous = self.speeds[-1] if self.speeds else v
        self.speeds.append(v)
        self.Ldot += self.kp * (self.v_d - v) + self.kd * (previous - v)
        return self.Ldot


def gait_speed(x_hip_start: float, x_hip_end: float, t_start: float, t_end: float) -> float:
    """Eq. (31): v^k = (x_H(T_ds,end) - x_H(T_ss,start)) / (T_ds,end - T_ss,start)."""
    return (x_hip_end - x_hip_start) / (t_end - t_start)
