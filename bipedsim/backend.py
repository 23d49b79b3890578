"""Calling the generated functions: a compiled shared library, or serialized CasADi.

The fast path compiles generated/<model>.c once into a shared library (at GENERATED_CFLAGS; cached under
build/lib/ in a checkout, keyed by the source, compiler and flags; BIPEDSIM_BUILD_DIR moves it;
an installed wheel, or a read-only checkout, uses the user's cache directory: $XDG_CACHE_HOME/bipedsim,
else ~/.cache/bipedsim, ~/Library/Caches/bipedsim on macOS) and calls each function through
ctypes with preallocated argument, result and work buffers: about a microsecond of
Python overhead per call.  Without a C compiler the same functions are evaluated by
CasADi's virtual machine from generated/<model>.casadi, which gives the same numbers
and says so once.  The size and sha256 of each library are recorded beside it when it is
compiled (<library>.json) and checked before it is loaded: a damaged or truncated library
is compiled again, never loaded.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path

import numpy as np

from .generated import ROOT, _sha256, generated_dir, installed, model_entry

CFLAGS = ("-O3", "-fPIC", "-shared")
# the generated runtime libraries (<model>.c and its pieces): -O1, which compiles braun7's specialized
# functions in about half the time of -O3 and runs them as fast (docs/benchmarks.md, section 4);
# bipedsim's own C (steploop.c, braun/feasible.c) and the benchmark's derivatives library take CFLAGS
GENERATED_CFLAGS = ("-O1", "-fPIC", "-shared")
# set (to anything): a missing library is an error, never compiled here (a sweep's workers: the sweep built them)
NO_COMPILE = "BIPEDSIM_NO_COMPILE"
MAIN, DERIVATIVES = "main", "derivatives"  # the runtime's library; the benchmark's, built on demand
_c_double_p = ctypes.POINTER(ctypes.c_double)
_warned_fallback = False


class BuildError(RuntimeError):
    """The C compiler failed; carries its own message."""


def build_dir() -> Path:
    """The first place for the compiled libraries (BIPEDSIM_BUILD_DIR, else build/ in the checkout)."""
    return build_dirs()[0]


def build_dirs() -> list[Path]:
    """Where libraries are looked for and compiled, in order: BIPEDSIM_BUILD_DIR alone when it is
    set, else build/ in the checkout, then the user's cache directory (a read-only checkout); an
    installed wheel uses the user's cache directory only (never site-packages)."""
    if os.environ.get("BIPEDSIM_BUILD_DIR"):
        return [Path(os.environ["BIPEDSIM_BUILD_DIR"])]
    return [user_cache_dir()] if installed() else [ROOT / "build", user_cache_dir()]


def user_cache_dir() -> Path:
    """The platform's per-user cache location for bipedsim: $XDG_CACHE_HOME/bipedsim, else
    ~/Library/Caches/bipedsim on macOS, ~/.cache/bipedsim elsewhere."""
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "bipedsim"
    return Path.home() / ("Library/Caches" if sys.platform == "darwin" else ".cache") / "bipedsim"


def compiler() -> str | None:
    cc = os.environ.get("CC", "cc")
    return shutil.which(cc) or shutil.which("gcc")


@cache
def _compiler_id(cc: str) -> str:
    out = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return out.stdout.splitlines()[0] if out.stdout else cc


def _file_key(library: str, kind: str) -> str:
    return kind if library == MAIN else f"{library}_{kind}"


def generated_source(name: str, library: str = MAIN) -> Path:
    """generated/<name>.c (or <name>_derivatives.c): the library's first C file."""
    return generated_sources(name, library)[0]


def generated_sources(name: str, library: str = MAIN) -> list[Path]:
    """The library's C files in order: <name>.c, then its further pieces <name>_part<k>.c."""
    files, key = model_entry(name)["files"], _file_key(library, "c_source")
    kinds = sorted((k for k in files if k == key or (k.startswith(key + "_") and k[len(key) + 1:].isdigit())),
                   key=lambda k: int(k[len(key) + 1:] or 1))
    return [generated_dir() / files[k]["path"] for k in kinds]


def library_flags(library: str = MAIN) -> tuple[str, ...]:
    """The compiler flags of a generated library: GENERATED_CFLAGS for the runtime's, CFLAGS for the
    benchmark's derivatives."""
    return GENERATED_CFLAGS if library == MAIN else CFLAGS


def shared_library(name: str, cc: str | None = None, library: str = MAIN) -> Path:
    """Compile generated/<name>.c (or <name>_derivatives.c) and its pieces once; return the library's path."""
    return compile_sources(generated_sources(name, library), cc, library_flags(library))


def _key(parts: list[bytes], cc: str, flags: tuple[str, ...] = CFLAGS) -> str:
    return hashlib.sha256(b"".join(parts) + " ".join(flags).encode() + _compiler_id(cc).encode()).hexdigest()[:16]


def _library_name(src: Path | list[Path], cc: str | None, flags: tuple[str, ...] = CFLAGS) -> str:
    cc = cc or compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC)")
    srcs = [src] if isinstance(src, Path) else list(src)
    if len(srcs) == 1:  # one C file: keyed by its text
        return f"{srcs[0].stem}-{_key([srcs[0].read_bytes()], cc, flags)}.so"
    return f"{srcs[0].stem}-{_key([hashlib.sha256(p.read_bytes()).digest() for p in srcs], cc, flags)}.so"


def library_path(src: Path | list[Path], cc: str | None = None, flags: tuple[str, ...] = CFLAGS) -> Path:
    """Where compile_source puts (or has put) the library of one C file (or of a library's pieces):
    keyed by source, flags and compiler; the first build directory holding a verified copy, else
    the first."""
    name = _library_name(src, cc, flags)
    for d in build_dirs():
        if verified(d / "lib" / name):
            return d / "lib" / name
    return build_dir() / "lib" / name


def _record(lib: Path) -> Path:
    return lib.with_name(lib.name + ".json")


def verified(lib: Path) -> bool:
    """True if `lib` exists with the size and sha256 recorded when it was compiled."""
    try:
        rec = json.loads(_record(lib).read_text())
        return lib.stat().st_size == rec["size"] and _sha256(lib) == rec["sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def compile_source(src: Path, cc: str | None = None) -> Path:
    """The verified library of one C file: an existing one whose size and hash match its record,
    else compiled (again) into the first writable build directory."""
    return compile_sources([src], cc)


def compile_sources(srcs: list[Path], cc: str | None = None, flags: tuple[str, ...] = CFLAGS) -> Path:
    """The verified library of C files (a library's pieces) compiled with `flags`: an existing one
    whose size and hash match its record, else built into the first writable build directory, each
    piece compiled to an object (in parallel, at most one compiler per core over every build of the
    process; a piece's object is reused while its text, the flags and the compiler are the same)
    and the objects linked."""
    cc = cc or compiler()
    name = _library_name(srcs, cc, flags)
    dirs = build_dirs()
    for d in dirs:
        if verified(d / "lib" / name):
            return d / "lib" / name
    if os.environ.get(NO_COMPILE):
        raise BuildError(f"{srcs[0].name} has no compiled library in {', '.join(str(d / 'lib') for d in dirs)} and "
                         f"compiling is off here ({NO_COMPILE} is set, as in a sweep's workers): build it first "
                         "(`python -m bipedsim build`) where this process finds it (BIPEDSIM_BUILD_DIR)")
    problems = []
    for d in dirs:
        try:
            if len(srcs) == 1:
                return _compile(srcs[0], cc, d / "lib" / name, flags)
            return _build_pieces(srcs, cc, d, name, flags)
        except OSError as exc:  # not writable (a read-only checkout): the next place
            problems.append(f"{d}: {exc.strerror or exc}")
    raise BuildError(f"cannot compile {srcs[0].name}: no writable build directory ({'; '.join(problems)}); "
                     "set BIPEDSIM_BUILD_DIR")


_COMPILERS = threading.BoundedSemaphore(os.cpu_count() or 1)  # compiler processes running at once


def _run(cmd: list[str], what: str) -> None:
    """Run one compiler command (waiting for a free core); a failure raises BuildError with its output."""
    from .output import progress

    with _COMPILERS, progress(desc=f"bipedsim: compiling {Path(what).name} (once)", bar_format="{desc} {elapsed}") as bar:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while True:
            try:
                _, err = proc.communicate(timeout=0.25)
                break
            except subprocess.TimeoutExpired:
                bar.refresh()
    if proc.returncode != 0:
        raise BuildError(f"compiling {what} failed ({' '.join(cmd)}):\n{err}")


def _record_of(built: Path, src: str, cc: str) -> dict:
    return {"size": built.stat().st_size, "sha256": hashlib.sha256(built.read_bytes()).hexdigest(), "source": src,
            "compiler": _compiler_id(cc)}


def _write_record(out: Path, record: dict) -> None:
    from .output import atomic_write

    atomic_write(_record(out), lambda f: f.write(json.dumps(record, indent=1) + "\n"))


def _object(src: Path, cc: str, d: Path, flags: tuple[str, ...]) -> Path:
    """The verified object of one piece under d/obj (compiled when missing)."""
    from .output import atomic_path

    obj = d / "obj" / f"{src.stem}-{_key([src.read_bytes()], cc, flags)}.o"
    if verified(obj):
        return obj
    with atomic_path(obj, 0o666) as tmp:
        _run([cc, *(f for f in flags if f != "-shared"), "-c", "-o", str(tmp), str(src)], str(src))
        record = _record_of(tmp, str(src), cc)
    _write_record(obj, record)
    return obj


def _compile(src: Path, cc: str, lib: Path, flags: tuple[str, ...]) -> Path:
    """One C file compiled into the library lib."""
    from .output import atomic_path

    with atomic_path(lib, 0o777) as tmp:  # atomic: a concurrent build never sees half a library
        _run([cc, *flags, "-o", str(tmp), str(src), "-lm"], str(src))
        record = _record_of(tmp, str(src), cc)
    _write_record(lib, record)
    return lib


def _build_pieces(srcs: list[Path], cc: str, d: Path, name: str, flags: tuple[str, ...]) -> Path:
    from concurrent.futures import ThreadPoolExecutor

    from .output import atomic_path

    with ThreadPoolExecutor(max_workers=len(srcs)) as pool:  # the semaphore keeps one compiler per core
        objects = list(pool.map(lambda s: _object(s, cc, d, flags), srcs))
    lib = d / "lib" / name
    with atomic_path(lib, 0o777) as tmp:  # atomic: a concurrent build never sees half a library
        _run([cc, *flags, "-o", str(tmp), *map(str, objects), "-lm"], f"{srcs[0]} and its pieces (linking)")
        record = _record_of(tmp, " ".join(str(s) for s in srcs), cc)
    _write_record(lib, record)
    return lib


@cache
def c_library(src: Path, *int_functions: str) -> ctypes.CDLL:
    """A runtime C file (bipedsim's own, not generated) compiled once and loaded; the named
    functions return int."""
    lib = ctypes.CDLL(str(compile_source(src)))
    for name in int_functions:
        getattr(lib, name).restype = ctypes.c_int
    return lib


class CallBinding(ctypes.Structure):
    """One function in CasADi's C calling convention with its buffers (C's fn_t in steploop.c and
    feasible.c): what C loops call directly; `call()` calls it once from Python."""

    _fields_ = [("f", ctypes.c_void_p), ("arg", ctypes.POINTER(_c_double_p)), ("res", ctypes.POINTER(_c_double_p)),
                ("iw", ctypes.POINTER(ctypes.c_longlong)), ("w", _c_double_p)]

    @classmethod
    def of(cls, f, arg, res, iw, w) -> "CallBinding":
        binding = cls(ctypes.cast(f, ctypes.c_void_p).value, ctypes.cast(arg, ctypes.POINTER(_c_double_p)),
                      ctypes.cast(res, ctypes.POINTER(_c_double_p)), ctypes.cast(iw, ctypes.POINTER(ctypes.c_longlong)),
                      ctypes.cast(w, _c_double_p))
        binding.keep = (f, arg, res, iw, w)  # the buffers live as long as the binding
        binding.call_c = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_c_double_p), ctypes.POINTER(_c_double_p),
                                          ctypes.POINTER(ctypes.c_longlong), _c_double_p, ctypes.c_int)(binding.f)
        return binding

    def call(self) -> int:
        return self.call_c(self.arg, self.res, self.iw, self.w, 0)


class _Buffers:
    """A generated function's preallocated buffers: `inputs` are dense float64 vectors the
    caller may fill in place, `outputs` dense column-major arrays reused by every call (tuples:
    filled, never rebound).  `call()` evaluates from `inputs`; `__call__(*args)` copies the
    arguments in first."""

    def __init__(self, name: str, spec: dict):
        self.name = name
        self.inputs = tuple(np.zeros(n) for _, n in spec["inputs"])
        self.outputs = tuple(np.zeros((r, c), order="F") for _, r, c in spec["outputs"])

    def __call__(self, *args) -> list[np.ndarray]:
        for buf, a in zip(self.inputs, args, strict=True):
            buf[:] = a
        return self.call()


class CompiledFunction(_Buffers):
    """One generated function called through ctypes with its buffers (no Python-side copies
    in call(): the C argument arrays point at them)."""

    def __init__(self, lib: ctypes.CDLL, symbol: str, spec: dict):
        super().__init__(symbol, spec)
        self._f = getattr(lib, symbol)
        self._f.restype = ctypes.c_int
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work = getattr(lib, f"{symbol}_work")
        work.restype = ctypes.c_int
        if work(*[ctypes.byref(s) for s in sizes]):
            raise RuntimeError(f"{symbol}_work failed")
        n_arg, n_res, n_iw, n_w = (s.value for s in sizes)
        self._arg = (_c_double_p * max(n_arg, 1))(*[a.ctypes.data_as(_c_double_p) for a in self.inputs])
        self._res = (_c_double_p * max(n_res, 1))(*[a.ctypes.data_as(_c_double_p) for a in self.outputs])
        self._iw = (ctypes.c_longlong * max(n_iw, 1))()
        self._w = (ctypes.c_double * max(n_w, 1))()
        self._args = (self._arg, self._res, self._iw, self._w, ctypes.c_int(0))
        self._binding: CallBinding | None = None

    def call(self) -> list[np.ndarray]:
        if self._f(*self._args):
            raise RuntimeError(f"{self.name} returned an error")
        return self.outputs

    def binding(self) -> CallBinding:
        """The function and its buffers for C code to call (the engine's inner loop, the feasible step,
        bipedsim.batch); made once."""
        if self._binding is None:
            self._binding = CallBinding.of(self._f, self._arg, self._res, self._iw, self._w)
        return self._binding


class CasadiFunction(_Buffers):
    """The same interface on a deserialized CasADi Function (no compiler needed)."""

    def __init__(self, function, spec: dict):
        super().__init__(function.name(), spec)
        self._f = function

    def call(self) -> list[np.ndarray]:
        res = self._f.call(self.inputs)
        for buf, r in zip(self.outputs, res):
            buf[...] = np.asarray(r.full()).reshape(buf.shape)
        return self.outputs


class Functions(Mapping):
    """A library's functions by short name, each made (its buffers allocated) on first use: a run
    pays for the functions it calls only (braun7's library holds its hot functions once masked
    and once per specialized row mask)."""

    def __init__(self, make: Callable[[str], _Buffers], names):
        self._make, self._names, self._made = make, tuple(names), {}

    def __getitem__(self, name: str) -> _Buffers:
        if name not in self._made:
            if name not in self._names:
                raise KeyError(name)
            self._made[name] = self._make(name)
        return self._made[name]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def load_functions(name: str, backend: str | None = None, library: str = MAIN) -> tuple[str, Functions]:
    """The generated functions of a model's library, by short name, and the backend used.

    backend: "compiled", "casadi", or None to choose (BIPEDSIM_BACKEND, else compiled
    when a C compiler exists).  library: MAIN (the runtime's) or DERIVATIVES (the
    benchmark's Jacobians and Lie derivatives, compiled on first use).
    """
    global _warned_fallback
    entry = model_entry(name)
    functions = {k: f for k, f in entry["functions"].items() if f.get("library", MAIN) == library}
    if not functions:
        raise ValueError(f"model {name!r} has no {library!r} library")
    chosen = backend or os.environ.get("BIPEDSIM_BACKEND")
    backend = chosen or ("compiled" if compiler() else None)
    if backend is None:
        if not _warned_fallback:
            print("bipedsim: no C compiler found; using CasADi's serialized functions (slower, same numbers)",
                  file=sys.stderr)
            _warned_fallback = True
        backend = "casadi"
    if backend == "compiled":
        try:
            path = shared_library(name, library=library)
        except BuildError as exc:
            if chosen or os.environ.get(NO_COMPILE):  # asked for by name, or compiling is off: no silent substitute
                raise
            if not _warned_fallback:  # chosen automatically (no writable build directory, say): the same functions
                print(f"bipedsim: {exc}; using CasADi's serialized functions (slower, same numbers)", file=sys.stderr)
                _warned_fallback = True
            return load_functions(name, "casadi", library)
        lib = ctypes.CDLL(str(path))
        return backend, Functions(lambda k: CompiledFunction(lib, functions[k]["symbol"], functions[k]), functions)
    if backend == "casadi":
        loaded = serialized_functions(name, library)
        return backend, Functions(lambda k: CasadiFunction(loaded[k], functions[k]), functions)
    raise ValueError(f"unknown backend {backend!r}; use 'compiled' or 'casadi'")


def serialized_functions(name: str, library: str = MAIN) -> dict:
    """The generated functions of a model's library as CasADi Functions, by short name (the virtual
    machine's, and what an NLP builds its expressions from: they can be called on symbols)."""
    import casadi

    entry = model_entry(name)
    text = (generated_dir() / entry["files"][_file_key(library, "serialized")]["path"]).read_text()
    loaded = {f.name(): f for f in casadi.StringDeserializer(text).unpack()}
    return {k: loaded[f["symbol"]] for k, f in entry["functions"].items() if f.get("library", MAIN) == library}
