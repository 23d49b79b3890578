"""A model's rigid-body tree, read from its compiled functions at run time: bodies, joints,
points, masses, mass centres and inertias, for any model the generator makes.

The manifest names coordinates, inputs and points but not bodies or joints, so they are
derived here from what every generated model has (docs/modelling.md, "the planar multibody
description"):

* the floating base's translations are the coordinates whose Jacobian column is (1, 0) or
  (0, 1) at every point; every other coordinate is one body's absolute angle;
* the input matrix B = d(theta_child - theta_parent)/dq transposed names each torque's child
  and parent body; the body that is nobody's child is the root, on the base;
* a point belongs to the deepest body its position depends on; a body's joint centre is the
  point of it that its own angle does not move (from any of its points' Jacobian columns);
* a body's name is that of its `<body>_com` point; its joint is named after the named point at
  the joint centre (`left_` / `right_` added from the body when the point has none, e.g. hip);
* masses and inertias are the parameters `<segment>_mass`, `<segment>_inertia` (segment: the
  body's name without its side); a `<point>_mass` parameter without a body is a point mass at
  that named point (olensek8's hip).  The mass matrix rebuilt from these must equal the
  model's at two configurations, or a ValueError says what does not fit.

Each body's frame has its origin at its joint centre and the orientation phi = s theta
(counter-clockwise from the ground's x axis; s = +1 for counter-clockwise angles such as
braun7's, -1 for clockwise ones such as olensek8's), so a joint's relative angle is
s (theta_child - theta_parent) and a joint torque u of the model is s u about +z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIDES = ("left_", "right_")
R90 = np.array([[0.0, -1.0], [1.0, 0.0]])
TOL = 1e-9


def rot(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Body:
    name: str
    coordinate: str  # its absolute angle
    index: int  # of that coordinate in q
    parent: str | None  # None: the root, on the floating base
    joint: str  # the joint that carries it (the root's: the base)
    input: str | None  # the torque at that joint (None for the root)
    joint_in_parent: np.ndarray  # the joint centre in the parent's frame (m)
    mass: float  # kg, point masses on it included
    com: np.ndarray  # mass centre in its frame (m)
    inertia: float  # about its mass centre, kg m^2
    points: dict  # named points fixed on it, in its frame (m)


@dataclass(frozen=True)
class Skeleton:
    model: str
    sign: int  # s: +1 counter-clockwise angles, -1 clockwise
    base: tuple[int, int]  # indices in q of the base's x and z
    bodies: tuple[Body, ...]  # parents before children

    def body(self, name: str) -> Body:
        return next(b for b in self.bodies if b.name == name)

    @property
    def root(self) -> Body:
        return self.bodies[0]

    def point_body(self, point: str) -> Body:
        for b in self.bodies:
            if point in b.points:
                return b
        raise ValueError(f"point {point!r} is not fixed on one body of {self.model}")

    def joint_coordinates(self, q: np.ndarray) -> np.ndarray:
        """(N, n) q -> the tree's coordinates: root angle phi, base x, base z, then each joint's
        relative angle (bodies order), in radians and metres."""
        q = np.atleast_2d(q)
        s = self.sign
        cols = [s * q[:, self.root.index], q[:, self.base[0]], q[:, self.base[1]]]
        cols += [s * (q[:, b.index] - q[:, self.body(b.parent).index]) for b in self.bodies[1:]]
        return np.column_stack(cols)

    def transform(self, n: int) -> np.ndarray:
        """T with joint_coordinates(q) = q T^T (constant: the map is linear)."""
        return self.joint_coordinates(np.eye(n)).T - self.joint_coordinates(np.zeros(n)).T


def _configurations(model) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [rng.uniform(-1.0, 1.0, model.n) for _ in range(2)]


def skeleton(model) -> Skeleton:
    """The body tree of `model` (a bipedsim.Model), checked against its mass matrix."""
    qs = _configurations(model)
    n, names = model.n, model.points
    J = {p: model.point_jacobian(p, qs[0]) for p in names}
    base_x = [k for k in range(n) if all(np.allclose(J[p][:, k], (1, 0), atol=TOL) for p in names)]
    base_z = [k for k in range(n) if all(np.allclose(J[p][:, k], (0, 1), atol=TOL) for p in names)]
    if len(base_x) != 1 or len(base_z) != 1:
        raise ValueError(f"{model.name}: no floating base of two translations found (x: {base_x}, z: {base_z})")
    base = (base_x[0], base_z[0])
    angles = [k for k in range(n) if k not in base]
    B = model.input_matrix(qs[0])
    parent, child_input = {}, {}
    for j, u in enumerate(model.inputs):
        col = B[:, j]
        plus, minus = np.flatnonzero(np.isclose(col, 1.0)), np.flatnonzero(np.isclose(col, -1.0))
        if len(plus) != 1 or len(minus) != 1 or np.count_nonzero(np.abs(col) > TOL) != 2 or plus[0] in parent:
            raise ValueError(f"{model.name}: input {u} is not one joint torque between two bodies (B column {col})")
        parent[int(plus[0])], child_input[int(plus[0])] = int(minus[0]), u
    roots = [k for k in angles if k not in parent]
    if len(roots) != 1:
        raise ValueError(f"{model.name}: {len(roots)} bodies without a parent joint ({roots}); one root expected")

    def ancestors(k):
        out = []
        while k in parent:
            k = parent[k]
            out.append(k)
        return out

    # each point's body: the deepest angle it depends on (none: the root, at the base point)
    on: dict[int, list[str]] = {k: [] for k in angles}
    for p in names:
        dep = [k for k in angles if np.abs(J[p][:, k]).max() > TOL]
        deepest = [k for k in dep if not any(k in ancestors(o) for o in dep if o != k)]
        if not dep:
            on[roots[0]].append(p)
        elif len(deepest) == 1:
            on[deepest[0]].append(p)
    # the sign of the angles: a + s R90 J_a[:, k] is the same point for every point a of body k
    votes = []
    pos0 = model.point_positions(qs[0])
    for k, pts in on.items():
        moving = [p for p in pts if np.abs(J[p][:, k]).max() > 1e-6]
        for a, b in zip(moving, moving[1:]):
            if np.abs(pos0[a] - pos0[b]).max() > 1e-6:
                fits = [s for s in (1, -1)
                        if np.allclose(pos0[a] + s * R90 @ J[a][:, k], pos0[b] + s * R90 @ J[b][:, k], atol=1e-8)]
                votes += fits if len(fits) == 1 else [0]
                break
    if not votes or len(set(votes)) != 1:
        raise ValueError(f"{model.name}: the sense of its angles is not one rotation ({votes})")
    s = votes[0]

    def frames(q):
        """Joint centre (world) and orientation of each body at q."""
        pos, Jq = model.point_positions(q), {p: model.point_jacobian(p, q) for p in names}
        out = {}
        for k, pts in on.items():
            if not pts:
                raise ValueError(f"{model.name}: coordinate {model.coordinates[k]} moves no named point of its own")
            centres = np.array([pos[p] + s * R90 @ Jq[p][:, k] for p in pts])
            if np.abs(centres - centres[0]).max() > 1e-8:
                raise ValueError(f"{model.name}: the points of {model.coordinates[k]} ({', '.join(pts)}) do not "
                                 "turn about one joint centre")
            out[k] = (centres[0], s * q[k])
        return out, pos

    fr = [frames(q) for q in qs]
    for q, (f, _) in zip(qs, fr):
        if np.abs(f[roots[0]][0] - q[list(base)]).max() > 1e-8:
            raise ValueError(f"{model.name}: the base coordinates are not the root body's joint centre")

    def local(k, world_of):  # a quantity fixed in body k's frame, the same at both configurations
        vals = [rot(-f[k][1]) @ (world_of(f, pos) - f[k][0]) for f, pos in fr]
        if np.abs(vals[0] - vals[1]).max() > 1e-8:
            raise ValueError(f"{model.name}: a point of {model.coordinates[k]} is not fixed on it")
        return vals[0]

    # a mass centre at a child's joint centre (braun7's foot, at the ankle) does not move with the
    # child's angle: it is the child's when the child has no mass centre of its own
    for k in angles:
        if k in parent and not any(p.endswith("_com") for p in on[k]):
            at = [p for p in on[parent[k]] if p.endswith("_com") and p != "com"
                  and all(np.abs(pos[p] - f[k][0]).max() < 1e-8 for f, pos in fr)]
            if len(at) == 1:
                on[parent[k]].remove(at[0])
                on[k].append(at[0])
    params = dict(model.params)
    body_name = {}
    for k, pts in on.items():
        coms = [p for p in pts if p.endswith("_com") and p != "com"]
        body_name[k] = coms[0].removesuffix("_com") if len(coms) == 1 else model.coordinates[k]
    used_mass = set()
    order = [roots[0]]
    for k in order:
        order += [c for c in angles if parent.get(c) == k]
    bodies = []
    for k in order:
        name = body_name[k]
        seg = next((name.removeprefix(side) for side in SIDES if name.startswith(side)), name)
        masses = []  # (mass, position in the body frame)
        if f"{seg}_mass" in params:
            masses.append((params[f"{seg}_mass"], local(k, lambda f, pos: pos[f"{name}_com"])))
            used_mass.add(f"{seg}_mass")
        inertia = params.get(f"{seg}_inertia", 0.0)
        pts = {p: local(k, lambda f, pos, p=p: pos[p]) for p in on[k]}
        for p in on[k]:
            if f"{p}_mass" in params and f"{p}_mass" not in used_mass and p not in body_name.values():
                masses.append((params[f"{p}_mass"], pts[p]))
                used_mass.add(f"{p}_mass")
        m = sum(mi for mi, _ in masses)
        com = sum(mi * r for mi, r in masses) / m if m > 0 else np.zeros(2)
        inertia += sum(mi * float((r - com) @ (r - com)) for mi, r in masses)
        if k == roots[0]:
            joint, jip = "base", np.zeros(2)
        else:
            pk = parent[k]
            jip = local(pk, lambda f, pos: f[k][0])
            at = [p for p in names if p in on[k] + on[pk]
                  and all(np.abs(pos[p] - f[k][0]).max() < 1e-8 for f, pos in fr)]
            side = next((sd for sd in SIDES if name.startswith(sd)), "")
            joint = (at[0] if at[0].startswith(SIDES) else side + at[0]) if at else f"{name}_joint"
        bodies.append(Body(name, model.coordinates[k], k, body_name.get(parent.get(k)), joint,
                           child_input.get(k), jip, m, com, inertia, pts))
    sk = Skeleton(model.name, s, base, tuple(bodies))
    _check_mass_matrix(model, sk, qs, {p for p in params if p.endswith("_mass")} - used_mass)
    return sk


def _check_mass_matrix(model, sk: Skeleton, qs, unused: set) -> None:
    """M(q) rebuilt from the bodies equals the model's (and the total mass)."""
    total = sum(b.mass for b in sk.bodies)
    if unused or abs(total - model.total_mass()) > 1e-9 * max(total, 1.0):
        raise ValueError(f"{model.name}: the bodies' masses ({total:.6g} kg) do not add up to the model's "
                         f"({model.total_mass():.6g} kg); mass parameters not placed: {sorted(unused)}")
    for q in qs:
        M = np.zeros((model.n, model.n))
        for b in sk.bodies:
            # the mass centre's Jacobian: the joint centre's plus the rotating offset
            Jc = _frame_jacobian(model, sk, b, q) + np.outer(R90 @ rot(sk.sign * q[b.index]) @ b.com,
                                                            _unit(model.n, b.index)) * sk.sign
            M += b.mass * Jc.T @ Jc + b.inertia * np.outer(_unit(model.n, b.index), _unit(model.n, b.index))
        M0 = model.mass_matrix(q)
        err = np.abs(M - M0).max() / np.abs(M0).max()
        if err > 1e-9:
            raise ValueError(f"{model.name}: the mass matrix rebuilt from the bodies differs from the model's "
                             f"(relative {err:.2g}): a mass or inertia parameter is not where its name says")


def _unit(n, k):
    e = np.zeros(n)
    e[k] = 1.0
    return e


def _frame_jacobian(model, sk: Skeleton, b: Body, q) -> np.ndarray:
    """Jacobian of body b's joint centre (its frame's origin)."""
    J = np.zeros((2, model.n))
    J[0, sk.base[0]], J[1, sk.base[1]] = 1.0, 1.0
    chain = []
    while b.parent is not None:
        chain.append(b)
        b = sk.body(b.parent)
    for c in chain:  # each joint centre is the parent's origin plus a vector turning with the parent
        p = sk.body(c.parent)
        J[:, p.index] += sk.sign * R90 @ rot(sk.sign * q[p.index]) @ c.joint_in_parent
    return J
