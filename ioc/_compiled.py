"""Compile small casadi functions to C once, cached on disk by the hash of their code.

casadi's JIT of the whole OCP generated hundreds of MB of C and never finished compiling; the
per-sample derivative function of the dynamics (:mod:`._hessian`) is 1.1 MB of C. For the 40
samples of a 20-interval YuMi problem it evaluates in 9 ms in casadi's virtual machine, 2.3 ms
compiled with ``gcc -O0`` (1.8 s to build) and 0.7 ms with ``gcc -O1`` (17 s to build: the
optimiser is slow on one 46 000-statement function), so level 0 is the default and level 1 the
choice for long batch fits. The code depends on the model's numbers, the active terms and the
energy formulation only (not on the knots or weights), so one build serves every solve, fit and
process that shares them.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from ..configs import IocConfig

__all__ = ["compiled", "compiled_if_configured", "default_cache_dir"]

_log = logging.getLogger(__name__)
_warned: set[str] = set()


def default_cache_dir() -> Path:
    """``$ARMCAP_CACHE_DIR``, else ``$XDG_CACHE_HOME/armcap/casadi``, else ``~/.cache/...``."""
    if os.environ.get("ARMCAP_CACHE_DIR"):
        return Path(os.environ["ARMCAP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "armcap" / "casadi"


def _fall_back(function: ca.Function, reason: str) -> ca.Function:
    """``function`` itself, after one logged warning per reason and process."""
    if reason not in _warned:
        _warned.add(reason)
        _log.warning(
            "%s: casadi functions run in its virtual machine (IOC solves about 2.7x slower; "
            "set casadi_compile = false in [ioc] to silence this)",
            reason,
        )
    return function


def compiled(
    function: ca.Function, cache_dir: str | Path | None = None, *, level: int = 0
) -> ca.Function:
    """The same function as compiled C (``gcc -O<level>``), built once per distinct code.

    Falls back to ``function`` itself, with one logged warning, when no C compiler works.

    Parameters
    ----------
    function : casadi.Function
    cache_dir : path, optional
        Where the shared libraries live (default :func:`default_cache_dir`).
    level : int
        The compiler's optimisation level (0: fast to build; 1: about 3x faster code, about
        10x longer to build).
    """
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    name = function.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(function)
        gen.generate(f"{tmp}{os.sep}")
        source = Path(tmp) / f"{name}.c"
        digest = hashlib.sha256(source.read_bytes()).hexdigest()[:20]
        library = folder / f"{name}_{digest}_O{level}.so"
        if not library.exists():
            compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
            if compiler is None:
                return _fall_back(function, "no C compiler found (gcc, cc or $CC)")
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                return _fall_back(function, f"cache folder {folder} unusable ({exc})")
            partial = folder / f"{library.name}.{os.getpid()}.tmp"
            try:
                result = subprocess.run(
                    [compiler, f"-O{level}", "-shared", "-fPIC", str(source), "-o", str(partial)],
                    capture_output=True,
                    text=True,
                    check=False,
                )
            except OSError as exc:
                return _fall_back(function, f"running {compiler} failed ({exc})")
            if result.returncode != 0:
                partial.unlink(missing_ok=True)
                return _fall_back(
                    function, f"compiling with {compiler} failed ({result.stderr.strip()[:200]})"
                )
            os.replace(partial, library)  # atomic: parallel builders never load half a file
    try:
        return ca.external(name, str(library))
    except RuntimeError as exc:  # e.g. a cache shared with a machine of another architecture
        return _fall_back(function, f"cannot load {library} ({str(exc).strip()[:200]})")


def compiled_if_configured(function: ca.Function, config: IocConfig) -> ca.Function:
    """``function`` compiled as ``config.casadi_compile*`` says, else itself."""
    if not config.casadi_compile:
        return function
    return compiled(function, config.casadi_cache_dir or None, level=config.casadi_compile_level)
