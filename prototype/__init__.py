"""Virtual prototype of servo-actuated slider-crank mechanisms.

The public API, a handful of names::

    from prototype import load_rig, Simulation, reference_cycle
    sim = Simulation("paper")            # the reference rig, multibody fidelity
    result = sim.run(cycles=2)
    result.summary()["grid_energy_J"]
"""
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
