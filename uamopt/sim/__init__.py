"""The dual-time-scale layered-airspace simulator (paper Alg. 2 and Alg. 3).

``Simulator(scenario, policy=..., planner=..., switching=..., seed=...).run()`` returns a
:class:`~uamopt.sim.logs.SimLog`; :func:`uamopt.report.simulate.write_simulation` writes
files. The simulator takes its decisions from :mod:`uamopt.control` (policies, layer
switching, the planner) and its state from :mod:`uamopt.fleet`.
"""

from __future__ import annotations

from uamopt.sim.logs import SimLog
from uamopt.sim.simulator import SimulationError, Simulator, simulate

__all__ = ["SimLog", "SimulationError", "Simulator", "simulate"]
