"""Virtual prototype of servo-actuated slider-crank mechanisms.

The public API, a handful of names::

    from prototype import load_rig, Simulation, reference_cycle
    sim = Simulation("paper")            # the reference rig, multibody fidelity
    result = sim.run(cycles=2)
    result.summary()["grid_energy_J"]
"""
import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path


def _numba_cache_dir():
    """A numba cache folder keyed by the package sources.

    numba's on-disk cache (``cache=True``) is not invalidated when a compiled
    function's callee in another module changes, so a stale kernel could
    survive an update. Keying the folder by a hash of every source file of the
    package makes each version compile its own kernels once.
    """
    digest = _hashlib.sha1()
    for path in sorted(_Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    base = _Path(_os.environ.get("XDG_CACHE_HOME", _Path.home() / ".cache"))
    return str(base / "prototype-numba" / digest.hexdigest()[:16])


if "numba" not in _sys.modules and "NUMBA_CACHE_DIR" not in _os.environ:
    try:
        _os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
    except OSError:  # pragma: no cover - unreadable sources or no home: numba's default cache
        pass

from .errors import PrototypeError
from .rig import Rig, load_rig

__version__ = "0.1.0"

__all__ = ["PrototypeError", "Rig", "load_rig", "Simulation", "Result", "reference_cycle", "Cam", "__version__"]


def __getattr__(name):  # lazy: importing the package does not compile numba kernels or load Exudyn
    if name == "Simulation":
        from .simulation import Simulation

        return Simulation
    if name == "Result":
        from .result import Result

        return Result
    if name in ("reference_cycle", "Cam"):
        from .motion import cam

        return getattr(cam, name)
    raise AttributeError(name)
