"""uamopt: RIS-aided trajectory optimisation in layered Urban Air Mobility.

Two calls cover the common uses (each imports what it needs when called)::

    import uamopt
    res = uamopt.solve("p4/airborne-pi3", solver="lattice")   # a Result; res["x"], res.fun
    log = uamopt.simulate("scenario/paper", progress=False)    # a SimLog; log.to_pandas()
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from uamopt._version import __version__

if TYPE_CHECKING:
    from uamopt.result import Result
    from uamopt.scenario import Scenario
    from uamopt.sim.logs import SimLog

__all__ = ["__version__", "simulate", "solve"]


def _scenario(instance: Scenario | str | Path) -> Scenario:
    from uamopt import scenario

    return instance if isinstance(instance, scenario.Scenario) else scenario.load(instance)


def solve(instance: Scenario | str | Path, solver: str | None = None,
          **settings: Any) -> Result:
    """Solve one instance with one backend, as ``uamopt solve`` does.

    ``instance``: a :class:`~uamopt.scenario.Scenario`, a path to an instance file, or a
    shipped instance by name (``"p4/airborne-pi3"``, :func:`uamopt.scenario.shipped`).
    ``solver``: a backend name, a profile name or a profile file (default: the family's
    default backend). ``settings`` override the backend's (or profile's) settings.
    The result is judged by the model's own evaluation (:func:`uamopt.backends.solve`).
    Bad input raises :class:`~uamopt.errors.InputError`.
    """
    from uamopt import backends, formulations
    from uamopt.backends import profiles
    from uamopt.backends.settings import check_settings

    sc = _scenario(instance)
    model = formulations.build(sc)
    backend, base, _label = profiles.resolve(solver or formulations.default_backend(sc.family),
                                         sc.family)
    extra = check_settings(backend, settings, prefix="settings")  # names and values
    return backends.solve(model, backend, {**base, **extra})


def simulate(instance: Scenario | str | Path = "scenario/paper", *, progress: Any = None,
             **options: Any) -> SimLog:
    """Fly a scenario (Alg. 2, Alg. 3) and return its :class:`~uamopt.sim.logs.SimLog`.

    ``instance`` as for :func:`solve`; ``options`` are the simulator's (``policy``,
    ``planner``, ``switching``, ``seed``); ``progress`` a callback ``(k, n_steps)`` or a
    bool (no bar is drawn by the library).
    """
    from uamopt.sim.simulator import simulate as run

    return run(_scenario(instance), progress=progress, **options)
