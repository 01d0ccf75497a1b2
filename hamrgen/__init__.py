"""hamrgen: from a legged microrobot's description to trusted on-board estimator and
controller firmware (HAMR: concomitant sensing, Kalman estimation, LQR tracking).

The public API (docs/python-api.md)::

    import hamrgen
    robot = hamrgen.load_robot()
    des = hamrgen.design_robot(hamrgen.identify(robot))
    fw = hamrgen.generate(des, "firmware").compile()
    print(hamrgen.validate(des, fw).bit_exact)

``hamrgen.design`` is the subpackage (hamrgen/design/: Kalman, LQR, references); the API's
design step is ``hamrgen.design_robot`` (also ``hamrgen.api.design``). One name, one
thing: a function and a subpackage cannot share an attribute of this package, since the
import system rebinds it to the subpackage on the subpackage's first import.
"""

import importlib

from hamrgen._version import __version__
from hamrgen.errors import (CodegenError, DesignError, IdentificationError, RobotError,
                            TrajectoryError, UserError)

#: The API's names, resolved on first use (PEP 562): importing hamrgen.api pulls in CasADi,
#: MuJoCo, python-control and SciPy (~2-3 s), which `python -m hamrgen --help` and every
#: other CLI start-up (hamrgen/__main__.py imports this package first) should not pay.
_API = ("BuildResult", "Design", "DesignOptions", "Firmware", "Identification", "IdentOptions",
        "Records", "ReferenceSet", "Robot", "RunResult", "RunSpec", "Validation", "build",
        "design_robot", "generate", "identify", "load_design", "load_robot", "run", "save_design",
        "validate", "run_sweep", "sweep_report", "Grid", "SweepResult", "default_robots")

__all__ = ["__version__", "load_robot", "identify", "design_robot", "generate", "validate",
           "build",
           "Robot", "Identification", "IdentOptions", "Design", "DesignOptions", "ReferenceSet",
           "Firmware", "Validation", "BuildResult", "Records", "run", "RunSpec", "RunResult",
           "load_design", "save_design", "run_sweep", "sweep_report", "Grid", "SweepResult",
           "default_robots", "UserError", "RobotError",
           "TrajectoryError", "IdentificationError", "DesignError", "CodegenError"]


def _api():
    from hamrgen import api
    return api


def __getattr__(name: str):
    if name in _API:
        value = getattr(_api(), name)
        globals()[name] = value        # later look-ups skip this hook
        return value
    if name == "design":               # the subpackage, bound here by its import
        return importlib.import_module("hamrgen.design")
    raise AttributeError(f"module 'hamrgen' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
