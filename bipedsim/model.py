"""The runtime model: constants (coordinates, parameters, compiled functions) only.

`load_model("olensek8", torso_mass=40.0)` returns a `Model`: the generated functions
of that biped with its physical parameter vector fixed.  A Model holds no simulation
state (that belongs to the integrator and controllers), so one Model can serve many
runs.  Arrays in and out are numpy float64; bad input raises ValueError naming the
offending value and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .backend import load_functions
from .generated import check_current, model_entry, model_names
from .settings import check_limits, check_number

# Physical bounds beyond each parameter's domain: a ground slope within +-45 degrees; a mass
# centre within its segment (0 <= X_com <= X_length, measured from the segment's proximal end
# as in both specs); braun7's foot mass centre within the foot (heel to toe, ankle height).
SLOPE_LIMIT_DEG = 45.0
COM_WITHIN = {"foot_com_along": ("-foot_heel", "foot_toe"), "foot_com_normal": ("-ankle_height", "ankle_height")}


def check_physical(values: dict, units: dict) -> None:
    """The bounds above on a complete parameter set; a ValueError names the value and the bound."""
    if "slope_deg" in values:
        check_limits("parameter slope_deg", values["slope_deg"], (-SLOPE_LIMIT_DEG, SLOPE_LIMIT_DEG), "deg",
                     " (a ground slope steeper than 45 degrees is not walking ground)")
    for name, v in values.items():
        seg = name.removesuffix("_com")
        if seg != name and f"{seg}_length" in values:
            check_limits(f"parameter {name}", v, (0.0, values[f"{seg}_length"]), units[name],
                         f" (the mass centre must lie within the segment: 0..{seg}_length)")
        elif name in COM_WITHIN:
            lo, hi = (-values[b[1:]] if b.startswith("-") else values[b] for b in COM_WITHIN[name])
            check_limits(f"parameter {name}", v, (lo, hi), units[name],
                         f" (the mass centre must lie within the foot: {', '.join(COM_WITHIN[name])})")

@dataclass(frozen=True)
class ParameterInfo:
    name: str
    default: float
    unit: str
    description: str
    domain: str
    group: tuple[str, int] | None = None

    def check(self, value) -> float:
        return check_number(f"parameter {self.name}", value, self.domain, self.unit, self.description, physical=True)


class Model:
    """A generated biped model with fixed physical parameters."""

    def __init__(self, name: str, params: dict | None = None, backend: str | None = None):
        check_current(name)
        entry = model_entry(name)
        self.name = name
        self.title = entry["title"]
        self.coordinates: tuple[str, ...] = tuple(entry["coordinates"])
        self.inputs: tuple[str, ...] = tuple(entry["inputs"])
        self.points: tuple[str, ...] = tuple(entry["points"])
        self.constraint_sets = MappingProxyType({k: tuple(map(tuple, v)) for k, v in entry["constraint_sets"].items()})
        # Controlled phases generated with the model (codegen/control.py): params, outputs, guards, monitors.
        self.phases = MappingProxyType(entry.get("phases", {}))
        self.parameter_info = {
            p["name"]: ParameterInfo(p["name"], p["default"], p["unit"], p["description"], p["domain"],
                                     tuple(p["group"]) if "group" in p else None)
            for p in entry["parameters"]
        }
        values = {k: info.default for k, info in self.parameter_info.items()}
        values.update(self._resolve(params or {}))
        check_physical(values, {k: i.unit for k, i in self.parameter_info.items()})
        self.params = MappingProxyType(values)
        self.p = np.array([values[k] for k in self.parameter_info])
        self.p.flags.writeable = False
        self.backend, self.functions = load_functions(name, backend)
        self._point_index = {k: i for i, k in enumerate(self.points)}

    def workspace(self) -> "Workspace":
        """A run's own data on this Model: fresh buffers of every function (on the same loaded library),
        so that runs sharing one Model never overwrite each other's parameters or controller vectors."""
        return Workspace(self)

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def m(self) -> int:
        return len(self.inputs)

    def with_params(self, **params) -> "Model":
        """A new Model with some parameters changed (the rest kept)."""
        return Model(self.name, dict(self.params) | params, self.backend)

    def _resolve(self, params: dict) -> dict[str, float]:
        groups: dict[str, list[ParameterInfo]] = {}
        for info in self.parameter_info.values():
            if info.group:
                groups.setdefault(info.group[0], []).append(info)
        out = {}
        for key, value in params.items():
            if key in self.parameter_info:
                out[key] = self.parameter_info[key].check(value)
            elif key in groups:
                members = sorted(groups[key], key=lambda i: i.group[1])
                vals = np.atleast_1d(np.asarray(value, dtype=object))
                if vals.shape != (len(members),):
                    raise ValueError(f"parameter {key} takes {len(members)} values "
                                     f"({', '.join(i.name for i in members)}), got {value!r}")
                out.update({i.name: i.check(v) for i, v in zip(members, vals)})
            else:
                allowed = sorted(self.parameter_info) + sorted(groups)
                raise ValueError(f"unknown parameter {key!r} for model {self.name}; allowed: {', '.join(allowed)}")
        return out

    # --- argument checks -------------------------------------------------------------
    def _vec(self, what: str, x, n: int) -> np.ndarray:
        raw = np.asarray(x)
        if raw.dtype.kind in "bc":  # True is not 1.0 here, nor is 1+0j
            raise ValueError(f"{what} must be an array of real numbers, got a {raw.dtype} array")
        try:
            a = raw.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be an array of real numbers, got {x!r}") from None
        if a.shape != (n,):
            raise ValueError(f"{what} must have shape ({n},) for {self.name} "
                             f"({', '.join(self.coordinates if n == self.n else self.inputs)}), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = [i for i in range(n) if not np.isfinite(a[i])]
            raise ValueError(f"{what} has non-finite entries at {bad}: {a[bad]}")
        return a

    def _q(self, q):
        return self._vec("q", q, self.n)

    def _qd(self, qd):
        return self._vec("qd", qd, self.n)

    def _index(self, point: str) -> int:
        try:
            return self._point_index[point]
        except KeyError:
            raise ValueError(f"unknown point {point!r} for {self.name}; points: {', '.join(self.points)}") from None

    def _eval(self, fname: str, *args) -> list[np.ndarray]:
        out = [o.copy() for o in self.functions[fname](*args)]
        if not all(np.isfinite(o).all() for o in out):
            raise ValueError(f"{fname} of {self.name} is not finite at these arguments (largest |argument| "
                             f"{max(float(np.max(np.abs(a))) for a in args[:-1]):.3g}): an overflow or a singular "
                             "configuration")
        return out

    # --- dynamics --------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        return self._eval("mass_matrix", self._q(q), self.p)[0]

    def bias_forces(self, q, qd) -> np.ndarray:
        """C(q, qd) qd + G(q)."""
        return self._eval("bias_forces", self._q(q), self._qd(qd), self.p)[0][:, 0]

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        return self._eval("coriolis_matrix", self._q(q), self._qd(qd), self.p)[0]

    def gravity_forces(self, q) -> np.ndarray:
        return self._eval("gravity_forces", self._q(q), self.p)[0][:, 0]

    def input_matrix(self, q) -> np.ndarray:
        return self._eval("input_matrix", self._q(q), self.p)[0]

    def kinetic_energy(self, q, qd) -> float:
        return float(self._eval("kinetic_energy", self._q(q), self._qd(qd), self.p)[0][0, 0])

    def potential_energy(self, q) -> float:
        return float(self._eval("potential_energy", self._q(q), self.p)[0][0, 0])

    def total_mass(self) -> float:
        return float(self._eval("total_mass", self.p)[0][0, 0])

    def forward_dynamics(self, q, qd, u) -> np.ndarray:
        """Unconstrained accelerations M^-1 (B u - C qd - G)."""
        u = self._vec("u", u, self.m)
        return self._eval("forward_dynamics", self._q(q), self._qd(qd), u, self.p)[0][:, 0]

    def constrained_dynamics(self, constraint_set: str, q, qd, u) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations and constraint forces (ground on robot, rows of the set)."""
        if constraint_set not in self.constraint_sets:
            raise ValueError(f"unknown constraint set {constraint_set!r} for {self.name}; "
                             f"known: {', '.join(self.constraint_sets)}")
        u, q, qd = self._vec("u", u, self.m), self._q(q), self._qd(qd)
        fname = f"constrained_dynamics_{constraint_set}"
        qdd, lam = (o.copy() for o in self.functions[fname](q, qd, u, self.p))
        if not (np.isfinite(qdd).all() and np.isfinite(lam).all()):
            rows = self.constraint_sets[constraint_set]
            axis = {"x": 0, "z": 1}
            J = np.array([self.point_jacobian(point, q)[axis[ax]] for point, ax in rows])
            rank = int(np.linalg.matrix_rank(J))
            if rank < len(rows):
                raise ValueError(f"constraint set {constraint_set!r} of {self.name} is singular at this q: its "
                                 f"Jacobian has rank {rank} < {len(rows)} rows ({', '.join(f'{p}.{a}' for p, a in rows)})")
            self._eval(fname, q, qd, u, self.p)  # raises, naming the overflow
        return qdd[:, 0], lam[:, 0]

    # --- kinematics of named points --------------------------------------------------
    def point_position(self, name: str, q) -> np.ndarray:
        k = self._index(name)
        return self.functions["point_positions"](self._q(q), self.p)[0][:, k].copy()

    def point_velocity(self, name: str, q, qd) -> np.ndarray:
        k = self._index(name)
        return self.functions["point_velocities"](self._q(q), self._qd(qd), self.p)[0][:, k].copy()

    def point_jacobian(self, name: str, q) -> np.ndarray:
        k = self._index(name)
        return self.functions["point_jacobians"](self._q(q), self.p)[0][2 * k:2 * k + 2].copy()

    def point_jacobian_dot_qd(self, name: str, q, qd) -> np.ndarray:
        k = self._index(name)
        return self.functions["point_jacobian_dot_qd"](self._q(q), self._qd(qd), self.p)[0][:, k].copy()

    def point_positions(self, q) -> dict[str, np.ndarray]:
        r = self.functions["point_positions"](self._q(q), self.p)[0]
        return {name: r[:, k].copy() for name, k in self._point_index.items()}

    def point_jacobians(self, q) -> dict[str, np.ndarray]:
        """point_jacobian of every point, from one evaluation."""
        r = self.functions["point_jacobians"](self._q(q), self.p)[0]
        return {name: r[2 * k:2 * k + 2].copy() for name, k in self._point_index.items()}

    def summary(self) -> str:
        lines = [f"{self.name}: {self.title}",
                 f"  backend: {self.backend}",
                 f"  coordinates ({self.n}): {', '.join(self.coordinates)}",
                 f"  torques ({self.m}): {', '.join(self.inputs)}",
                 f"  total mass: {self.total_mass():.4g} kg",
                 f"  points ({len(self.points)}): {', '.join(self.points)}",
                 f"  constraint sets: {', '.join(f'{k} {list(v)}' for k, v in self.constraint_sets.items())}",
                 "  parameters:"]
        lines += [f"    {k:<18} {self.params[k]:<10.6g} {i.unit:<7} {i.description}"
                  for k, i in self.parameter_info.items()]
        return "\n".join(lines)


class Workspace:
    """One run's function buffers and parameter vector (Pinocchio's Data to the Model's Model)."""

    def __init__(self, model: Model):
        self.model = model
        self.p = model.p.copy()
        _, self.functions = load_functions(model.name, model.backend)


def load_model(name: str, backend: str | None = None, **params) -> Model:
    """The generated model `name` (`model_names()`) with parameters overridden.

    Raises ValueError for an unknown model or parameter or a non-physical value, and
    StaleModelError when generated/ no longer matches the sources (run `make codegen`).
    """
    if name not in model_names():
        raise ValueError(f"unknown model {name!r}; available: {', '.join(model_names())}")
    return Model(name, params, backend)
