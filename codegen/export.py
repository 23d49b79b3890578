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
MAIN, DERIVATIVES = "main", "derivatives"  # the runtime library, and the benchmark's (compiled on demand)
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

    def bind(self, symbol: sp.Symbol, value: cs.SX) -> None:
        """Translate `symbol` as `value` from now on (phase parameters, placeholders)."""
        self.memo[symbol] = value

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


def ldl_solver(A: cs.SX):
    """A solve with the sparse LDL^T of the symmetric A (structural zeros dropped, AMD ordering)."""
    D, LT, perm = cs.ldl(cs.sparsify(A), True)
    return lambda rhs: cs.ldl_solve(rhs, D, LT, perm)


class SXModel:
    """The model's quantities in SX, over symbols q, qd, u, p, for building Functions."""

    def __init__(self, d: Derivation):
        model = self.model = d.model
        self.derivation = d
        n, m = model.n, len(model.joints)
        self.q, self.qd = cs.SX.sym("q", n), cs.SX.sym("qd", n)
        self.u, self.p = cs.SX.sym("u", m), cs.SX.sym("p", len(model.parameters))
        symbols = {}
        for sym_vec, sx in ((d.q, self.q), (d.qd, self.qd), (d.u, self.u), (d.p, self.p)):
            symbols.update({sym_vec[i]: sx[i] for i in range(sym_vec.shape[0])})
        self.symbols = symbols
        self.translate = SympyToSX(symbols)
        self.M = self.sx(d.mass_matrix)
        self.C = self.sx(d.coriolis_matrix)
        self.G = self.sx(d.gravity_forces)
        self.B = self.sx(d.input_matrix)
        self.h = self.C @ self.qd + self.G
        self.J_all = self.sx(sp.Matrix.vstack(*d.point_jacobians))
        self.Jdqd = self.sx(jacobian_dot_qd(d))
        self.solve = ldl_solver(self.M)
        self._schur_cache: dict[str, tuple] = {}

    def sx(self, e, translate: SympyToSX | None = None) -> cs.SX:
        return to_sx_matrix(translate or self.translate, e if isinstance(e, sp.MatrixBase) else sp.Matrix([e]))

    def translator(self, extra: dict) -> SympyToSX:
        """A fresh translator that also knows `extra` (sympy symbol -> SX)."""
        return SympyToSX(self.symbols | extra)

    def constraint_rows(self, set_name: str) -> tuple[cs.SX, cs.SX]:
        """J and J_dot qd of a constraint set's rows."""
        cset = next(c for c in self.model.constraint_sets if c.name == set_name)
        rows = [2 * self.derivation.point_index(pt) + "xz".index(ax) for pt, ax in cset.rows]
        J = cs.vertcat(*[self.J_all[r, :] for r in rows])
        jd = cs.vertcat(*[self.Jdqd[r % 2, r // 2] for r in rows])
        return J, jd

    def schur(self, set_name: str):
        """J, J_dot qd, M^-1 J^T and a solve with S = J M^-1 J^T (LDL^T) for a set's rows; made once
        per set, so that every solve with the set (the value and its derivatives) shares one factorization."""
        if set_name not in self._schur_cache:
            J, jd = self.constraint_rows(set_name)
            MinvJT = self.solve(J.T)
            self._schur_cache[set_name] = (J, jd, MinvJT, ldl_solver(J @ MinvJT))
        return self._schur_cache[set_name]

    def constrained_solve(self, set_name: str):
        """(a1, a2) -> (x, lambda) with M x - J^T lambda = a1, J x = a2 for the set's rows (any number of
        columns): M^-1 and S^-1 by their LDL^T factors, lambda = S^-1 (a2 - J M^-1 a1)."""
        J, _, MinvJT, solve_S = self.schur(set_name)

        def solve(a1, a2):
            x0 = self.solve(a1)
            lam = solve_S(a2 - J @ x0)
            return x0 + MinvJT @ lam, lam

        return solve

    def accelerations(self, set_name: str | None, tau: cs.SX):
        """q_dd and lambda for generalized force tau with the set's rows held.

        M q_dd + C qd + G = tau + J^T lambda,  J q_dd + J_dot qd = 0: lambda is the force
        the constraints apply, from the Schur complement S = J M^-1 J^T.
        """
        a = self.solve(tau - self.h)
        if set_name is None:
            return a, cs.SX(0, 1)
        J, jd, MinvJT, solve_S = self.schur(set_name)
        lam = solve_S(-(jd + J @ a))
        return a + MinvJT @ lam, lam

    def affine_dynamics(self, set_name: str):
        """The same, affine in the torques: q_dd = f + g u, lambda = lambda_0 + Lambda u."""
        f, g = self.solve(-self.h), self.solve(self.B)
        J, jd, MinvJT, solve_S = self.schur(set_name)
        lam0, Lam = solve_S(-(jd + J @ f)), solve_S(-(J @ g))
        return f + MinvJT @ lam0, g + MinvJT @ Lam, lam0, Lam


class FunctionSet:
    """Named CasADi Functions of one model, and the metadata the runtime reads."""

    def __init__(self, sxm: SXModel):
        self.sxm = sxm
        self.items: list[tuple[str, cs.Function, str, str]] = []

    def add(self, name: str, inputs: list[tuple[str, cs.SX]], outputs: list[tuple[str, cs.SX]], doc: str,
            library: str = MAIN):
        """Add a Function; library DERIVATIVES puts it in the separately compiled benchmark library."""
        f = cs.Function(
            f"{self.sxm.model.name}_{name}", [v for _, v in inputs], [cs.densify(v) for _, v in outputs],
            [k for k, _ in inputs], [k for k, _ in outputs], FUNCTION_OPTIONS,
        )
        self.items.append((name, f, doc, library))
        return f

    def metadata(self) -> dict:
        return {
            name: {
                "symbol": f.name(),
                "doc": doc,
                "inputs": [[f.name_in(i), f.size1_in(i)] for i in range(f.n_in())],
                "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())],
                "library": library,
            }
            for name, f, doc, library in self.items
        }


@dataclass
class Exported:
    """The SX Functions of one model and the metadata the runtime needs."""

    functions: dict[str, list[cs.Function]]  # by library
    metadata: dict


def model_functions(sxm: SXModel) -> FunctionSet:
    d, model = sxm.derivation, sxm.model
    q, qd, u, p = sxm.q, sxm.qd, sxm.u, sxm.p
    fs = FunctionSet(sxm)
    qp, qqdp, all4 = [("q", q), ("p", p)], [("q", q), ("qd", qd), ("p", p)], [("q", q), ("qd", qd), ("u", u), ("p", p)]
    fs.add("mass_matrix", qp, [("M", sxm.M)], "M(q), eq. (1)")
    fs.add("bias_forces", qqdp, [("h", sxm.h)], "C(q, qd) qd + G(q)")
    fs.add("coriolis_matrix", qqdp, [("C", sxm.C)], "C(q, qd), Christoffel symbols")
    fs.add("gravity_forces", qp, [("G", sxm.G)], "G(q) = dV/dq")
    fs.add("input_matrix", qp, [("B", sxm.B)], "B: joint torques to generalized forces")
    fs.add("kinetic_energy", qqdp, [("T", sxm.sx(d.kinetic_energy))], "T(q, qd)")
    fs.add("potential_energy", qp, [("V", sxm.sx(d.potential_energy))], "V(q)")
    fs.add("total_mass", [("p", p)], [("m", sxm.sx(d.total_mass))], "total mass")
    fs.add("point_positions", qp, [("r", sxm.sx(d.point_positions))], "positions of all named points, 2 x n_points")
    fs.add("point_velocities", qqdp, [("v", sxm.sx(velocities(d)))], "velocities, 2 x n_points")
    fs.add("point_jacobians", qp, [("J", sxm.J_all)], "Jacobians stacked: rows 2k, 2k+1 are point k")
    fs.add("point_jacobian_dot_qd", qqdp, [("Jdqd", sxm.Jdqd)], "J_dot qd, 2 x n_points")
    qdd, _ = sxm.accelerations(None, sxm.B @ u)
    fs.add("forward_dynamics", all4, [("qdd", qdd)], "unconstrained accelerations M^-1 (B u - C qd - G)")
    fs.add("bias_forces_jacobian", qqdp, [("dh_dx", cs.jacobian(sxm.h, cs.vertcat(q, qd)))],
           "d (C qd + G) / d (q, qd) (forward AD), compared with sympy lambdify", DERIVATIVES)
    fs.add("forward_dynamics_jacobian", all4, [("dqdd_dx", cs.jacobian(qdd, cs.vertcat(q, qd)))],
           "d qdd / d (q, qd) of the unconstrained dynamics (forward AD)", DERIVATIVES)
    for cset in model.constraint_sets:
        qdd, lam = sxm.accelerations(cset.name, sxm.B @ u)
        fs.add(f"constrained_dynamics_{cset.name}", all4, [("qdd", qdd), ("lam", lam)],
               f"accelerations and contact forces with {', '.join(f'{a}({pt})' for pt, a in cset.rows)} fixed")
    return fs


def model_metadata(d: Derivation) -> dict:
    model = d.model
    return {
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
    }


def build_functions(d: Derivation, extensions=()) -> Exported:
    """The model's Functions, then those of each extension(sxm, function_set) -> metadata."""
    sxm = SXModel(d)
    fs = model_functions(sxm)
    metadata = model_metadata(d)
    for extend in extensions:
        metadata.update(extend(sxm, fs))
    metadata["functions"] = fs.metadata()
    libraries = {lib: [f for _, f, _, flib in fs.items if flib == lib] for lib in (MAIN, DERIVATIVES)}
    return Exported({lib: fns for lib, fns in libraries.items() if fns}, metadata)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def library_stem(name: str, library: str) -> str:
    return name if library == MAIN else f"{name}_{library}"


PIECES = 4  # the most C files of one library: compiled in parallel, each rebuilt only when it changes
SMALL_CALLEE = 0.01  # a callee under this share of its library's instructions is copied into each piece calling it


def compile_units(functions: list[cs.Function], pieces: int = PIECES) -> list[list[cs.Function]]:
    """The library's functions in at most `pieces` groups, each written to its own C file.

    Functions calling a common large function (a step and the closed loop it calls) share a
    group, so that the callee's code is written and compiled once; a small callee (under
    SMALL_CALLEE of the library's instructions: a few guard terms shared by every mode's steps)
    does not tie its callers together, each piece writes its own copy.  The groups are packed
    by their size (instructions, each callee counted once), largest first onto the smallest
    piece, and keep the library's order inside: the same functions give the same files."""
    index = {f.name(): k for k, f in enumerate(functions)}
    parent = list(range(len(functions)))

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    callees = {f.name(): {g.name(): g for g in (f.find_functions() if f.class_name() == "MXFunction" else [])}
               for f in functions}
    every = {f.name(): f for f in functions} | {n: g for c in callees.values() for n, g in c.items()}
    total = sum(g.n_instructions() for g in every.values())
    owner: dict[str, int] = {}
    for k, f in enumerate(functions):
        for g in [f.name(), *(n for n, g in callees[f.name()].items() if g.n_instructions() >= SMALL_CALLEE * total)]:
            if g in owner:
                parent[root(owner[g])] = root(k)
            else:
                owner[g] = k
    groups: dict[int, list[int]] = {}
    for k in range(len(functions)):
        groups.setdefault(root(k), []).append(k)

    def size(members):
        seen = {functions[k].name(): functions[k] for k in members}
        for k in members:
            seen |= {n: g for n, g in callees[functions[k].name()].items() if n not in index}
        return sum(g.n_instructions() for g in seen.values())

    units = sorted(groups.values(), key=lambda m: (-size(m), m[0]))
    bins: list[tuple[int, list[int]]] = [(0, []) for _ in range(min(pieces, len(units)))]
    for members in units:
        j = min(range(len(bins)), key=lambda i: (bins[i][0], i))
        bins[j] = (bins[j][0] + size(members), bins[j][1] + members)
    return sorted(([functions[k] for k in sorted(m)] for _, m in bins if m), key=lambda fs: index[fs[0].name()])


def piece_name(stem: str, k: int) -> str:
    """The C file of piece k (from 1) of a library: <stem>.c, then <stem>_part<k>.c."""
    return f"{stem}.c" if k == 1 else f"{stem}_part{k}.c"


def write_model(exported: Exported, name: str, out: Path) -> dict:
    """Write <name>.c (and its further pieces <name>_part<k>.c) and <name>.casadi (and the same of
    <name>_derivatives) into out; return the manifest entry (one file record per piece: c_source,
    then c_source_<k>)."""
    entry = dict(exported.metadata)
    entry["files"] = {}
    for library, functions in exported.functions.items():
        stem = library_stem(name, library)
        prefix = "" if library == MAIN else f"{library}_"
        for old in [*out.glob(f"{stem}_part*.c")]:  # a piece the library no longer has
            old.unlink()
        for k, unit in enumerate(compile_units(functions), start=1):
            cg = cs.CodeGenerator(piece_name(stem, k), {"with_header": False, "verbose": False})
            for f in unit:
                cg.add(f)
            cg.generate(str(out) + "/")
            path = out / piece_name(stem, k)
            entry["files"][prefix + ("c_source" if k == 1 else f"c_source_{k}")] = {
                "path": path.name, "sha256": sha256(path), "bytes": path.stat().st_size}
        serializer = cs.StringSerializer()
        serializer.pack(functions)
        path = out / f"{stem}.casadi"
        path.write_text(serializer.encode())
        entry["files"][prefix + "serialized"] = {"path": path.name, "sha256": sha256(path), "bytes": path.stat().st_size}
    return entry


def write_manifest(out: Path, manifest: dict) -> None:
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
