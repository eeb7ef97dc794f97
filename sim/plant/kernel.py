"""Integrate N vehicles between two events of the loop: :mod:`sim.plant.equations` compiled, or on numpy rows.

:func:`advance` runs the classical RK4 of :func:`sim.plant.equations.rk4_step` from plant step j0 to
j1 for every vehicle, with the commanded rotor speeds held (the controller runs between two calls),
and records the states at the steps strictly between j0 and j1 that fall on the recording grid.

With numba installed the equations are compiled once (``register_jitable``: the very functions of
:mod:`sim.plant.equations`, inlined into one loop over the vehicles) and cached
on disk under a folder keyed by the hash of the equations' source, the compiled kernel's source and
numba's version (``$XDG_CACHE_HOME/aliv3-ident/numba/<key>``, else ``~/.cache/...``), so an edit of the
equations can never run a stale kernel. Without numba, or when it cannot compile, the same Python
functions run on numpy rows (all vehicles at once, one ufunc call per operation), with a warning:
the same trajectories to rounding, slower. ``ALIV3_NO_NUMBA=1`` forces the numpy path.
"""
from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

import numpy as np

from sim.plant import equations

__all__ = ["advance", "backend", "compiled_available", "compiled_cache_empty", "numba_ready", "load_kernel", "warm_up",
           "COMPILED_SOURCES"]

_STATE: dict = {}


#: Every source numba compiles, relative to the ``sim`` package: the disk cache is keyed by their hash.
COMPILED_SOURCES = ("plant/equations.py", "plant/_jitable.py", "plant/_compiled.py", "plant/sensor_equations.py",
                    "estimation/equations.py", "control/laws.py", "analysis/_fastloop_compiled.py",
                    "tilt/equations.py", "tilt/_compiled.py")


def compiled_source_files() -> list[Path]:
    """The files of :data:`COMPILED_SOURCES`."""
    root = Path(__file__).resolve().parents[1]
    return [root / rel for rel in COMPILED_SOURCES]


def _cache_dir(numba_version: str, sources=None) -> Path:
    """Folder of numba's on-disk cache, keyed by the sources it compiles (default
    :func:`compiled_source_files`) and numba's version."""
    h = hashlib.sha256()
    for f in sources or compiled_source_files():
        h.update(Path(f).read_bytes())
    h.update(numba_version.encode())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "aliv3-ident" / "numba" / h.hexdigest()[:16]


def _import_numba() -> bool:
    """Point numba's cache at :func:`_cache_dir` and import it; False (one warning) when it is missing,
    broken or disabled (``ALIV3_NO_NUMBA``)."""
    if os.environ.get("ALIV3_NO_NUMBA"):
        return False
    from importlib import metadata

    try:
        d = _cache_dir(metadata.version("numba"))
        d.mkdir(parents=True, exist_ok=True)
        os.environ.setdefault("NUMBA_CACHE_DIR", str(d))   # read by numba when it is imported
    except (metadata.PackageNotFoundError, OSError):
        pass
    try:
        import numba  # noqa: F401
    except Exception as exc:  # missing or broken installation
        warnings.warn(f"numba unavailable ({type(exc).__name__}: {exc}); the simulator runs on numpy "
                      "(same results, slower): pip install numba", RuntimeWarning, stacklevel=4)
        return False
    return True


def numba_ready() -> bool:
    """True when numba imports (with its cache folder set); decided once per process."""
    if "numba" not in _STATE:
        _STATE["numba"] = _import_numba()
    return _STATE["numba"]


def compiled_cache_empty() -> bool:
    """True when numba's cache folder (``NUMBA_CACHE_DIR``, set by :func:`numba_ready`) holds no
    compiled kernel yet: the kernels will compile (a first run, or the sources changed)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d:
        return True
    try:
        return next(Path(d).rglob("*.nbi"), None) is None
    except OSError:
        return True


def load_kernel(name: str, build, probe, what: str, fallback: str):
    """The compiled function ``build()`` once ``probe(kern)`` has run it (numba compiles, or loads from
    the cache, at the first call: a failure shows here, not in a stage), or None (numba missing,
    disabled or failing: one warning). Decided once per process and ``name``.

    Parameters
    ----------
    name : str
        Key of the kernel in this process.
    build, probe : callable
        ``build() -> kernel`` (imports the numba module), ``probe(kernel)`` a tiny call with the real
        argument types.
    what, fallback : str
        For the warning: what could not be compiled, and what runs instead.
    """
    key = "kernel:" + name
    if key not in _STATE:
        kern = None
        if numba_ready():
            try:
                kern = build()
                probe(kern)
            except Exception as exc:  # a numba that cannot compile here
                kern = None
                warnings.warn(f"numba could not compile {what} ({type(exc).__name__}: {exc}); {fallback} "
                              "(same results, slower)", RuntimeWarning, stacklevel=3)
        _STATE[key] = kern
    return _STATE[key]


def _build_plant():
    from sim.plant import _compiled

    return _compiled.build()


def _kernel():
    return load_kernel("plant", _build_plant, _tiny_run, "the plant", "the simulator runs on numpy")


def compiled_available() -> bool:
    """True when the compiled kernel is used (numba importable and compiling)."""
    return _kernel() is not None


def _tiny_run(kern) -> None:
    """One step of one rotorless vehicle through ``kern`` with the argument types :func:`advance` passes
    (so the one compiled signature is built, or loaded from the cache)."""
    S = np.zeros((1, 12))
    S[0, 8] = -1.0
    prm = np.zeros((1, equations.NPRM))
    prm[0, :5] = (1.0, 9.81, 1.0, 1.0, 1.0)
    kern(S, np.zeros((1, 1)), np.zeros((1, 6, 1)), prm, 1, False, 1e-3, 0, 1, np.ones(1, np.int64), 1000,
         np.zeros((1, 1, 13)))


def warm_up() -> str:
    """Compile (or load from the disk cache) the kernel now.

    A pipeline worker calls this while the parent reads the logs, so no simulator stage waits for
    numba. Returns :func:`backend`.
    """
    _kernel()
    return backend()


def backend() -> str:
    """``'numba'`` or ``'numpy'``: which implementation :func:`advance` uses."""
    return "numba" if compiled_available() else "numpy"


def advance(S, wc, E, prm, n_rot: int, lag: bool, h: float, j0: int, j1: int, n_end, every_rec: int,
            rec, engine: str = "auto") -> None:
    """Integrate every vehicle from plant step j0 to j1 (RK4, step h [s]), in place.

    Parameters
    ----------
    S : ndarray (B, ns)
        States (12 rigid-body states, plus the N rotor speeds with ``lag``); updated in place.
    wc : ndarray (B, N)
        Commanded rotor speeds [rad/s], held.
    E : ndarray (B, 6, N)
        Effectiveness matrices (:mod:`sim.plant.allocation`).
    prm : ndarray (B, NPRM)
        Vehicle constants (:data:`sim.plant.equations.PRM_NAMES`).
    n_rot, lag, h
        Rotor count N, whether the rotor speeds are states, plant step [s].
    j0, j1 : int
        First and end plant step (j1 > j0).
    n_end : ndarray (B,) int64
        Last step of each vehicle: at and after it its state is held.
    every_rec : int
        Recording interval [steps]; states at steps j0 < j < j1 with j % every_rec == 0 go to
        ``rec[j // every_rec, b, :12 + N]`` (rigid-body states, then the rotor speeds).
    rec : ndarray (K, B, 12 + N)
    engine : {'auto', 'numba', 'numpy'}
    """
    if not (S.flags.c_contiguous and rec.flags.c_contiguous):
        raise ValueError("S and rec must be C-contiguous (they are written in place)")
    wc, E, prm = (np.ascontiguousarray(a, dtype=float) for a in (wc, E, prm))
    n_end = np.ascontiguousarray(n_end, dtype=np.int64)
    n_rot, lag, h, j0, j1, every_rec = int(n_rot), bool(lag), float(h), int(j0), int(j1), int(every_rec)
    kern = _kernel() if engine in ("auto", "numba") else None
    if engine == "numba" and kern is None:
        raise RuntimeError("engine='numba' but numba is unavailable")
    if kern is not None:
        kern(S, wc, E, prm, n_rot, lag, h, j0, j1, n_end, every_rec, rec)
    else:
        _advance_numpy(S, wc, E, prm, n_rot, lag, h, j0, j1, n_end, every_rec, rec)


def _advance_numpy(S, wc, E, prm, n_rot, lag, h, j0, j1, n_end, every_rec, rec):
    """:func:`advance` on numpy rows: the equations evaluated on (ns, B) arrays."""
    B, ns = S.shape
    s = np.ascontiguousarray(S.T)
    w = np.ascontiguousarray(wc.T)
    Er = np.ascontiguousarray(np.transpose(E, (1, 2, 0)))
    pr = np.ascontiguousarray(prm.T)
    k1, k2, k3, k4, tmp = (np.empty((ns, B)) for _ in range(5))
    F = np.empty((6, B))
    for j in range(j0, j1):
        live = j < n_end
        if live.all():
            equations.rk4_step(s, w, Er, pr, n_rot, lag, h, k1, k2, k3, k4, tmp, F)
        elif live.any():
            keep = s[:, ~live].copy()
            equations.rk4_step(s, w, Er, pr, n_rot, lag, h, k1, k2, k3, k4, tmp, F)
            s[:, ~live] = keep
        jn = j + 1
        if jn < j1 and jn % every_rec == 0:
            r = jn // every_rec
            rec[r, :, :12] = s[:12].T
            rec[r, :, 12:] = (s[12:12 + n_rot] if lag else w).T
    S[:] = s.T
