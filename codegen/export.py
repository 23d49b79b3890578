"""Export: sympy expressions -> CasADi SX Functions -> C source and serialized Functions.

The translation runs sympy's common-subexpression elimination first and maps every
shared subexpression to one SX node; CasADi's own `cse` option then merges what is
left.  Linear solves are written in SX with CasADi's sparse LDL^T (with an AMD
ordering) on the structurally sparse mass matrix of absolute angles, and the small
Schur complement of the contact rows: no symbolic inverse, no dense QR.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import casadi as cs
import sympy as sp

from .lagrangian import Derivation, jacobian_dot_qd, velocities

FUNCTION_OPTIONS = {"cse": True}
_UNARY = {
    sp.sin: cs.sin, sp.cos: cs.cos, sp.tan: cs.tan, sp.exp: cs.exp, sp.log: cs.log,
    sp.Abs: cs.fabs, sp.sign: cs.sign, sp.tanh: cs.tanh, sp.atan: cs.atan,
    sp.asin: cs.asin, sp.acos: cs.acos,
}


class SympyToSX:
    """Translate sympy expressions to SX, sharing every repeated subexpression."""

    def __init__(self, symbols: dict[sp.Symbol, cs.SX]):
        self.memo: dict[sp.Expr, cs.SX] = dict(symbols)
        self.calls = 0

    def __call__(self, exprs: list[sp.Expr]) -> list[cs.SX]:
        self.calls += 1  # fresh names: a cse symbol means one thing only
        names = sp.numbered_symbols(f"_cse{self.calls}_", real=True)
        replacements, reduced = sp.cse(exprs, symbols=names, order="none")
        for sym, sub in replacements:
            self.memo[sym] = self._sx(sub)
        return [self._sx(e) for e in reduced]

    def _sx(self, e):
        hit = self.memo.get(e)
        if hit is not None:
            return hit
        if e.is_Number or e.is_NumberSymbol:
            out = cs.SX(float(e))
        elif e.is_Add:
            terms = [self._sx(a) for a in e.args]
            out = terms[0]
            for t in terms[1:]:
                out = out + t
        elif e.is_Mul:
            factors = [self._sx(a) for a in e.args]
            out = factors[0]
            for f in factors[1:]:
                out = out * f
        elif e.is_Pow:
            base, ex = e.args
            b = self._sx(base)
            if ex == sp.S.Half:
                out = cs.sqrt(b)
            elif ex == -sp.S.Half:
                out = 1 / cs.sqrt(b)
            elif ex.is_Integer:
                k = int(ex)
                out = cs.constpow(b, abs(k)) if abs(k) > 2 else (b * b if abs(k) == 2 else b)
                if k < 0:
                    out = 1 / out
            else:
                out = cs.power(b, self._sx(ex))
        elif e.func in _UNARY:
            out = _UNARY[e.func](self._sx(e.args[0]))
        elif e.func == sp.atan2:
            out = cs.atan2(self._sx(e.args[0]), self._sx(e.args[1]))
        else:
            raise NotImplementedError(f"no SX translation for {e.func.__name__}: {e}")
        self.memo[e] = out
        return out


def to_sx_matrix(tr: SympyToSX, m: sp.Matrix) -> cs.SX:
    rows, cols = m.shape
    flat = tr([m[i, j] for j in range(cols) for i in range(rows)])  # column-major
    out = cs.SX(rows, cols)
    for k, v in enumerate(flat):
        out[k % rows, k // rows] = v
    return out


def mass_matrix_solver(M: cs.SX):
    """A solve with the sparse LDL^T of M (structural zeros dropped, AMD ordering)."""
    D, LT, perm = cs.ldl(cs.sparsify(M), True)
    return lambda rhs: cs.ldl_solve(rhs, D, LT, perm)


def constrained_accelerations(M, h, tau, J, Jdot_qd):
    """M qdd + h = tau + J^T lam with J qdd + Jdot_qd = 0 (Schur complement on J M^-1 J^T).

    lam are the forces the constraints apply to the system, in the rows' directions.
    """
    solve = mass_matrix_solver(M)
    a_free = solve(tau - h)
    MinvJT = solve(J.T)
    S = J @ MinvJT
    D, LT, perm = cs.ldl(cs.sparsify(S), True)
    lam = cs.ldl_solve(-(Jdot_qd + J @ a_free), D, LT, perm)
    return a_free + MinvJT @ lam, lam


@dataclass
class Exported:
    """The SX Functions of one model and the metadata the runtime needs."""

    functions: list[cs.Function]
    metadata: dict


def build_functions(d: Derivation) -> Exported:
    model = d.model
    n, m = model.n, len(model.joints)
    q, qd, u, p = cs.SX.sym("q", n), cs.SX.sym("qd", n), cs.SX.sym("u", m), cs.SX.sym("p", len(model.parameters))
    symbols = {}
    for sym_vec, sx in ((d.q, q), (d.qd, qd), (d.u, u), (d.p, p)):
        symbols.update({sym_vec[i]: sx[i] for i in range(sym_vec.shape[0])})
    tr = SympyToSX(symbols)
    sx = lambda e: to_sx_matrix(tr, e if isinstance(e, sp.MatrixBase) else sp.Matrix([e]))  # noqa: E731

    M = sx(d.mass_matrix)
    C = sx(d.coriolis_matrix)
    G = sx(d.gravity_forces)
    B = sx(d.input_matrix)
    P = sx(d.point_positions)
    J_all = sx(sp.Matrix.vstack(*d.point_jacobians))
    Jdqd = sx(jacobian_dot_qd(d))
    h = C @ qd + G

    funcs = []

    def add(name, inputs, outputs, doc):
        ins = [(k, {"q": q, "qd": qd, "u": u, "p": p}[k]) for k in inputs]
        f = cs.Function(
            f"{model.name}_{name}", [v for _, v in ins], [cs.densify(v) for _, v in outputs],
            [k for k, _ in ins], [k for k, _ in outputs], FUNCTION_OPTIONS,
        )
        funcs.append((name, f, doc))

    add("mass_matrix", "qp", [("M", M)], "M(q), eq. (1)")
    add("bias_forces", ["q", "qd", "p"], [("h", h)], "C(q, qd) qd + G(q)")
    add("coriolis_matrix", ["q", "qd", "p"], [("C", C)], "C(q, qd), Christoffel symbols")
    add("gravity_forces", "qp", [("G", G)], "G(q) = dV/dq")
    add("input_matrix", "qp", [("B", B)], "B: joint torques to generalized forces")
    add("kinetic_energy", ["q", "qd", "p"], [("T", sx(d.kinetic_energy))], "T(q, qd)")
    add("potential_energy", "qp", [("V", sx(d.potential_energy))], "V(q)")
    add("total_mass", "p", [("m", sx(d.total_mass))], "total mass")
    add("point_positions", "qp", [("r", P)], "positions of all named points, 2 x n_points")
    add("point_velocities", ["q", "qd", "p"], [("v", sx(velocities(d)))], "velocities, 2 x n_points")
    add("point_jacobians", "qp", [("J", J_all)], "Jacobians stacked: rows 2k, 2k+1 are point k")
    add("point_jacobian_dot_qd", ["q", "qd", "p"], [("Jdqd", Jdqd)], "J_dot qd, 2 x n_points")
    solve = mass_matrix_solver(M)
    add("forward_dynamics", ["q", "qd", "u", "p"], [("qdd", solve(B @ u - h))],
        "unconstrained accelerations M^-1 (B u - C qd - G)")
    for cset in model.constraint_sets:
        rows = [2 * d.point_index(pt) + "xz".index(ax) for pt, ax in cset.rows]
        J = cs.vertcat(*[J_all[r, :] for r in rows])
        jd = cs.vertcat(*[Jdqd[r % 2, r // 2] for r in rows])
        qdd, lam = constrained_accelerations(M, h, B @ u, J, jd)
        add(f"constrained_dynamics_{cset.name}", ["q", "qd", "u", "p"], [("qdd", qdd), ("lam", lam)],
            f"accelerations and contact forces with {', '.join(f'{a}({pt})' for pt, a in cset.rows)} fixed")

    metadata = {
        "title": model.title,
        "convention": model.convention,
        "coordinates": list(model.coordinates),
        "inputs": [j.name for j in model.joints],
        "points": list(d.point_names),
        "parameters": [
            {"name": par.name, "default": par.default, "unit": par.unit, "description": par.description,
             "domain": par.domain, **({"group": list(par.group)} if par.group else {})}
            for par in model.parameters
        ],
        "constraint_sets": {c.name: [list(r) for r in c.rows] for c in model.constraint_sets},
        "functions": {
            name: {
                "symbol": f.name(),
                "doc": doc,
                "inputs": [[f.name_in(i), f.size1_in(i)] for i in range(f.n_in())],
                "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())],
            }
            for name, f, doc in funcs
        },
    }
    return Exported([f for _, f, _ in funcs], metadata)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_model(exported: Exported, name: str, out: Path) -> dict:
    """Write <name>.c and <name>.casadi into out; return the manifest entry."""
    cg = cs.CodeGenerator(f"{name}.c", {"with_header": False, "verbose": False})
    for f in exported.functions:
        cg.add(f)
    cg.generate(str(out) + "/")
    serializer = cs.StringSerializer()
    serializer.pack(exported.functions)
    (out / f"{name}.casadi").write_text(serializer.encode())
    entry = dict(exported.metadata)
    entry["files"] = {
        kind: {"path": f"{name}{ext}", "sha256": sha256(out / f"{name}{ext}"), "bytes": (out / f"{name}{ext}").stat().st_size}
        for kind, ext in (("c_source", ".c"), ("serialized", ".casadi"))
    }
    return entry


def write_manifest(out: Path, manifest: dict) -> None:
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
