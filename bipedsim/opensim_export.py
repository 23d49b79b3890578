"""A run into OpenSim: the model, its motion, the ground reactions and the joint moments.

    bipedsim.export_opensim(result, "out/case3")    # or: python -m bipedsim run case3 --export opensim --out DIR

writes, for any generated model (its body tree from bipedsim/skeleton.py):

* `model.osim`: a planar model, one body per segment with the run's masses, mass centres and
  inertias (about the mass centre; the same value about x and y, which a planar motion never
  uses), the root body on a PlanarJoint to the ground (the floating base: `<root>_tilt`,
  `<root>_tx`, `<root>_ty`), a PinJoint per torque (`<joint>_angle`), every named point of a
  body as a Marker.  The ground frame is ours, aligned with the walking surface: a slope is
  gravity tilted to g (-sin a, -cos a), as in the model (docs/modelling.md);
* `motion.mot` the coordinates (degrees, metres), `speeds.sto` and `accelerations.sto` their
  exact rates from the run (deg/s, m/s; deg/s^2, m/s^2: OpenSim's InverseDynamicsTool splines
  the coordinates, these let a user, or the tests, solve inverse dynamics exactly);
* `grf.mot` the ground reaction on the robot at each contact point (`<point>_v{x,y,z}` N,
  `<point>_p{x,y,z}` m, in the ground frame) and `external_loads.xml` applying each to the
  body that carries the point;
* `moments.sto` the net joint moments `<joint>_angle_moment` (N m) in OpenSim's convention:
  counter-clockwise about +z on the child, i.e. s u for a model torque u (s = -1 for
  olensek8's clockwise angles, +1 for braun7's).  They are M q_dd + C q_dot + G - J^T lambda
  of the run, so they include a joint's constraint moment where one holds (braun7's locked
  stance knee), as OpenSim's inverse dynamics does; elsewhere they are the torques.

Sample times are strictly increasing: at an event the sample before the reset is dropped.
Files are written with OpenSim's own adapters, each atomically.  opensim is imported only
here, lazily: `pip install bipedsim[field]`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .output import atomic_path
from .skeleton import skeleton

FILES = ("model.osim", "motion.mot", "speeds.sto", "accelerations.sto", "grf.mot", "external_loads.xml",
         "moments.sto")


def require_opensim():
    """The opensim module (a ValueError saying how to install it).  Importing it puts its own folder
    on LD_LIBRARY_PATH and PATH of os.environ (its __init__, Linux too): restored here, or every
    later subprocess would load its bundled libcasadi instead of casadi's."""
    import os

    saved = {k: os.environ.get(k) for k in ("LD_LIBRARY_PATH", "PATH", "SIMBODY_HOME")}
    try:
        import opensim
    except ImportError as exc:
        if "casadi" in str(exc):  # opensim's wheel bundles its own casadi: the two cannot share a process
            raise ValueError("opensim cannot load in a process that has loaded casadi (its wheel carries another "
                             "casadi build); export from a fresh process (bipedsim's compiled models do not import "
                             f"casadi): {exc}") from None
        raise ValueError(f"OpenSim export needs the opensim package ({exc}): pip install 'bipedsim[field]'") from None
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return opensim


def coordinate_names(sk) -> list[str]:
    """OpenSim's coordinates in the order of Skeleton.joint_coordinates."""
    r = sk.root.name
    return [f"{r}_tilt", f"{r}_tx", f"{r}_ty"] + [f"{b.joint}_angle" for b in sk.bodies[1:]]


def rotational(names) -> np.ndarray:
    return np.array([not (c.endswith("_tx") or c.endswith("_ty")) for c in names])


def slope_deg(result) -> float:
    s = result.settings
    if float(s.get("slope_start", 0.0) or 0.0) > 0 and float(s.get("slope_deg", 0.0)) != 0:
        raise ValueError("OpenSim export needs one ground slope for the whole run (slope_start > 0 changes it)")
    return float(s["slope_deg"]) if "slope_deg" in s else float(result.params.get("slope_deg", 0.0))


class Exported:
    """The run's arrays in OpenSim's terms (SI units, radians), at strictly increasing times."""

    def __init__(self, result, model=None):
        from .model import load_model

        if result.accelerations is None or not result.contact_forces:
            raise ValueError(f"{result.model}: this result has no accelerations or contact forces to export")
        if len(result.t) < 2:
            raise ValueError("OpenSim export needs at least two samples")
        self.model = model or load_model(result.model, **dict(result.params))
        self.sk = skeleton(self.model)
        keep = np.append(np.diff(result.t) > 0, True)  # the last sample of each time: after the reset
        self.t = result.t[keep]
        q, qd, qdd = result.q[keep], result.qd[keep], result.accelerations[keep]
        self.forces = {p: f[keep] for p, f in result.contact_forces.items()}
        self.torques = result.torques[keep]
        self.phase = result.phase[keep]
        T = self.sk.transform(self.model.n)
        self.names = coordinate_names(self.sk)
        self.Q, self.Qd, self.Qdd = self.sk.joint_coordinates(q), qd @ T.T, qdd @ T.T
        m = self.model
        tau = np.array([m.mass_matrix(q[i]) @ qdd[i] + m.bias_forces(q[i], qd[i])
                        - sum(m.point_jacobian(p, q[i]).T @ f[i] for p, f in self.forces.items())
                        for i in range(len(self.t))])
        self.generalized = np.linalg.solve(T.T, tau.T).T  # tau = T^T tau_Q
        self.moments = self.generalized[:, 3:]
        self.points = {p: np.array([m.point_position(p, q[i]) for i in range(len(self.t))]) for p in self.forces}
        self.slope = slope_deg(result)

    def table(self, osim, labels, columns, units: str, degrees: bool | None = None):
        tab = osim.TimeSeriesTable()
        tab.setColumnLabels(list(labels))
        data = np.column_stack(columns)
        for i, ti in enumerate(self.t):
            tab.appendRow(float(ti), osim.RowVector(data[i].tolist()))
        if degrees is not None:
            tab.addTableMetaDataString("inDegrees", "yes" if degrees else "no")
        tab.addTableMetaDataString("units", units)
        return tab


def build_model(osim, ex: Exported, description: str):
    sk, g, a = ex.sk, float(ex.model.params["gravity"]), math.radians(ex.slope)
    m = osim.Model()
    m.setName(f"bipedsim_{sk.model}")
    m.set_credits(description)
    m.setGravity(osim.Vec3(-g * math.sin(a), -g * math.cos(a), 0.0))
    names = coordinate_names(sk)
    bodies = {}
    v3 = lambda r: osim.Vec3(float(r[0]), float(r[1]), 0.0)  # noqa: E731
    for k, b in enumerate(sk.bodies):
        body = osim.Body(b.name, b.mass, v3(b.com), osim.Inertia(b.inertia, b.inertia, b.inertia))
        m.addBody(body)
        bodies[b.name] = body
        if b.parent is None:
            joint = osim.PlanarJoint("base", m.getGround(), osim.Vec3(0), osim.Vec3(0), body, osim.Vec3(0),
                                     osim.Vec3(0))
            for i, (name, lim) in enumerate(zip(names[:3], (4 * math.pi, 1e3, 1e3))):
                c = joint.upd_coordinates(i)
                c.setName(name)
                c.setRangeMin(-lim)
                c.setRangeMax(lim)
        else:
            joint = osim.PinJoint(b.joint, bodies[b.parent], v3(b.joint_in_parent), osim.Vec3(0), body,
                                  osim.Vec3(0), osim.Vec3(0))
            c = joint.upd_coordinates(0)
            c.setName(names[2 + k])
            c.setRangeMin(-4 * math.pi)
            c.setRangeMax(4 * math.pi)
        m.addJoint(joint)
        for p, r in b.points.items():
            m.addMarker(osim.Marker(p, body, v3(r)))
    m.finalizeConnections()
    return m


def external_loads(osim, ex: Exported, grf_file: str = "grf.mot"):
    loads = osim.ExternalLoads()
    loads.setName("ground_reactions")
    loads.setDataFileName(grf_file)
    for p in ex.forces:
        f = osim.ExternalForce()
        f.setName(p)
        f.setAppliedToBodyName(ex.sk.point_body(p).name)
        f.setForceExpressedInBodyName("ground")
        f.setPointExpressedInBodyName("ground")
        f.setForceIdentifier(f"{p}_v")
        f.setPointIdentifier(f"{p}_p")
        loads.cloneAndAppend(f)
    return loads


def export_opensim(result, out, model=None) -> list[Path]:
    """Write FILES into the directory `out` (created); returns their paths."""
    osim = require_opensim()
    out = Path(out)
    ex = Exported(result, model)
    out.mkdir(parents=True, exist_ok=True)
    rot = rotational(ex.names)
    deg = np.where(rot, 180.0 / math.pi, 1.0)
    written = []

    def save(name, write):
        with atomic_path(out / name) as tmp:
            write(str(tmp))
        written.append(out / name)

    desc = (f"bipedsim {result.model} {result.case}: exported by bipedsim.export_opensim; ground frame along the "
            f"walking surface (slope {ex.slope:g} deg in the gravity vector)")
    save("model.osim", lambda p: build_model(osim, ex, desc).printToXML(p))
    adapter = osim.STOFileAdapter
    for name, data, unit in (("motion.mot", ex.Q, "deg, m"), ("speeds.sto", ex.Qd, "deg/s, m/s"),
                             ("accelerations.sto", ex.Qdd, "deg/s^2, m/s^2")):
        tab = ex.table(osim, ex.names, [data * deg], unit, degrees=True)
        tab.addTableMetaDataString("name", name.split(".")[0])
        save(name, lambda p, tab=tab: adapter.write(tab, p))
    labels, cols = [], []
    for p, f in ex.forces.items():
        labels += [f"{p}_v{a}" for a in "xyz"] + [f"{p}_p{a}" for a in "xyz"]
        zero = np.zeros(len(ex.t))
        cols += [f[:, 0], f[:, 1], zero, ex.points[p][:, 0], ex.points[p][:, 1], zero]
    save("grf.mot", lambda p: adapter.write(ex.table(osim, labels, cols, "N, m", degrees=False), p))
    save("external_loads.xml", lambda p: external_loads(osim, ex).printToXML(p))
    tab = ex.table(osim, [f"{c}_moment" for c in ex.names[3:]], [ex.moments], "N m", degrees=False)
    save("moments.sto", lambda p: adapter.write(tab, p))
    return written
