"""A planar multibody description: rigid bodies on a floating base, absolute angles.

A model is a tree of rigid bodies in the sagittal plane.  Its configuration is the
position of one base point (two Cartesian coordinates) and one *absolute* angle per
body, so the mass matrix is sparse (arrow-shaped) and every position is an explicit
sum of segment vectors.  A body is placed by the point it hangs from (its joint with
its parent, or the base point) and its angle; all its other points are given in the
body frame as (along, across): `along` on the body's axis vector e(theta), `across`
on its normal n(theta), e rotated by +90 degrees (counter-clockwise).

Two angle conventions cover the two papers:

* ``"vertical_cw"`` (Olensek & Matjacic): theta is measured from the upward vertical,
  positive clockwise (forward tilt with x forward, z up): e = (sin, cos).
* ``"horizontal_ccw"`` (Braun & Goldfarb): theta is measured counter-clockwise from
  the forward horizontal: e = (cos, sin).

Every quantity that describes the body (masses, lengths, inertias, offsets) is a sympy
expression in the model's parameters, so the generated functions take the parameter
vector as a run-time input.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

CONVENTIONS = ("vertical_cw", "horizontal_ccw")
DOMAINS = ("positive", "nonnegative", "real")


@dataclass(frozen=True)
class Parameter:
    """A physical parameter: a run-time input of every generated function."""

    name: str
    default: float
    unit: str
    description: str
    domain: str = "real"  # "positive", "nonnegative" or "real"
    group: tuple[str, int] | None = None  # (vector name, index) for vector parameters

    def __post_init__(self):
        if self.domain not in DOMAINS:
            raise ValueError(f"parameter {self.name}: domain {self.domain!r} not in {DOMAINS}")

    @property
    def symbol(self) -> sp.Symbol:
        return sp.Symbol(self.name, real=True)


@dataclass(frozen=True)
class Body:
    """A rigid segment with one absolute-angle coordinate.

    origin: the point it is jointed at (a point of an earlier body, or the base point).
    points: named points in the body frame, (along, across) from the origin.
    com:    the mass centre in the body frame.
    """

    name: str
    angle: str
    origin: str
    mass: sp.Expr
    inertia: sp.Expr
    com: tuple[sp.Expr, sp.Expr]
    points: dict[str, tuple[sp.Expr, sp.Expr]] = field(default_factory=dict)


@dataclass(frozen=True)
class PointMass:
    name: str
    point: str
    mass: sp.Expr


@dataclass(frozen=True)
class Joint:
    """An actuated revolute joint: torque +u on the child body, -u on the parent.

    The joint's angle is theta_child - theta_parent, so a positive torque drives the
    joint angle up, and B = d(theta_child - theta_parent)/dq transposed.
    """

    name: str
    parent: str
    child: str


@dataclass(frozen=True)
class ConstraintSet:
    """Contact rows: each (point, axis) holds that point's x or z fixed to the ground."""

    name: str
    rows: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class PlanarModel:
    name: str
    title: str
    convention: str
    coordinates: tuple[str, ...]
    base: tuple[str, str, str]  # (point name, horizontal coordinate, vertical coordinate)
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    parameters: tuple[Parameter, ...]
    point_masses: tuple[PointMass, ...] = ()
    aliases: dict[str, str] = field(default_factory=dict)
    constraint_sets: tuple[ConstraintSet, ...] = ()

    def __post_init__(self):
        if self.convention not in CONVENTIONS:
            raise ValueError(f"{self.name}: convention {self.convention!r} not in {CONVENTIONS}")
        names = [p.name for p in self.parameters]
        for required in ("gravity", "slope_deg"):
            if required not in names:
                raise ValueError(f"{self.name}: every model needs the parameter {required!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: duplicate parameter names")
        used = {self.base[1], self.base[2]} | {b.angle for b in self.bodies}
        if used != set(self.coordinates) or len(self.coordinates) != len(used):
            raise ValueError(f"{self.name}: coordinates {self.coordinates} do not match the bodies")

    def parameter(self, name: str) -> sp.Symbol:
        return next(p.symbol for p in self.parameters if p.name == name)

    @property
    def n(self) -> int:
        return len(self.coordinates)


def axis_vectors(convention: str, theta):
    """The body axis e(theta) and its normal n(theta) (e turned +90 degrees)."""
    if convention == "vertical_cw":
        e = sp.Matrix([sp.sin(theta), sp.cos(theta)])
    else:
        e = sp.Matrix([sp.cos(theta), sp.sin(theta)])
    return e, sp.Matrix([-e[1], e[0]])


def symbols_of(model: PlanarModel):
    """q, qd (column matrices), the parameter vector and a name -> symbol map for q."""
    q = sp.Matrix([sp.Symbol(c, real=True) for c in model.coordinates])
    qd = sp.Matrix([sp.Symbol(c + "_dot", real=True) for c in model.coordinates])
    p = sp.Matrix([par.symbol for par in model.parameters])
    return q, qd, p, dict(zip(model.coordinates, q))


def body_frames(model: PlanarModel, coord):
    """Position of every named point and every body's mass centre, as sympy 2-vectors."""
    base_name, bx, bz = model.base
    points = {base_name: sp.Matrix([coord[bx], coord[bz]])}
    coms = {}
    for body in model.bodies:
        if body.origin not in points:
            raise ValueError(f"{model.name}: body {body.name} hangs from unknown point {body.origin!r}")
        origin = points[body.origin]
        e, nrm = axis_vectors(model.convention, coord[body.angle])
        coms[body.name] = origin + body.com[0] * e + body.com[1] * nrm
        for name, (along, across) in body.points.items():
            if name in points:
                raise ValueError(f"{model.name}: point {name!r} defined twice")
            points[name] = origin + along * e + across * nrm
    for alias, target in model.aliases.items():
        points[alias] = points[target]
    return points, coms
