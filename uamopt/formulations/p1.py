r"""P1: RIS phases for one geometry (BS, RIS, high-layer aircraft), continuous.

The paper's P1 (Sec. IV-A) maximises the capacity ``B log2(1 + SINR)`` over the phases
``theta_l in [0, 2 pi]``; summed over slots and aircraft it decouples into one
problem per geometry, which is this model. Decision: the ``n = sqrt(L)`` *column*
phases [rad] (the paper's panel repeats its rows, docs/assumptions.md A5: every element of column
``u`` shares ``theta_u``; the closed form theta* has this structure too).

Objective (minimised): ``fun = -log2(1 + SINR(theta))`` in bit/s/Hz, i.e. minus the
capacity divided by the bandwidth (well scaled for IPOPT; ``capacity_bps = -fun B``).
The interference power of the channel module does not depend on theta (its RIS path
is non-coherent), so SINR is used when the scenario has an interferer.

The global optimum is the closed form ``theta*`` of the channel module (every cascaded
term co-phased with the real direct term). Phases are angles: the NLP handed to IPOPT
lets theta range over ``[-2 pi, 4 pi]`` and wraps the answer into ``[0, 2 pi)``
(``postprocess``), because with the literal bounds ``[0, 2 pi]`` a gradient method
walking towards the maximum across the 0 = 2 pi seam would stop at a bound that is not
a maximum. The wrap is an exact equivalence, so the model's own bounds stay ``[0, 2 pi]``.

``report(x)`` gives the capacities [Mb/s] of: x itself, x rounded to the scenario's
resolution (the paper's discrete scheme), the closed form, and the exact optimal
discrete configuration (channel module, docs/assumptions.md A9).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from uamopt.errors import InputError
from uamopt.formulations.problem import problem_table
from uamopt.io import mbps
from uamopt.params import channel_params_from, interferer_from
from uamopt.physics import channel as ch

FAMILY = "p1"
TWO_PI = 2.0 * np.pi

DEFAULT_BACKEND = "ipopt"  # what `uamopt solve` uses without --solver

PROBLEM_KEYS: dict[str, tuple[str, Any]] = {
    "ris_position_m": ("point", (400.0, 100.0)),  # airborne only
    "ac_position_m": ("point", (600.0, 200.0)),
}


class P1Model:
    """Continuous RIS phases for one geometry. ``x0`` = 0 (Theta = I), box [0, 2 pi]."""

    family = FAMILY

    def __init__(self, scenario: Any, ris_xy: Any, ac_xy: Any, name: str = "p1") -> None:
        self.name = name
        self.scenario = scenario
        self.params = channel_params_from(scenario)
        self.interferer = interferer_from(scenario)
        self.bs = np.asarray(scenario.base_station.position_m, dtype=float)
        self.ris = np.asarray(ris_xy, dtype=float).reshape(2)
        self.ac = np.asarray(ac_xy, dtype=float).reshape(2)
        self.resolution_rad = float(scenario.ris.resolution_rad)
        n = self.params.n_columns
        self.n_columns = n
        self.lower = np.zeros(n)
        self.upper = np.full(n, TWO_PI)
        self.x0 = np.zeros(n)
        # Column-form cascaded terms a_u and the direct term c: the whole geometry.
        self._a = ch.cascaded_terms(self.bs, self.ris, self.ac, self.params)
        self._c = float(ch.direct_channel(self.bs, self.ac, self.params))
        interf = float(ch.interference_power(self.ris, self.ac, self.params, self.interferer))
        # SINR = |h|^2 * gain
        self._gain = self.params.tx_power_w / (self.params.noise_power_w + interf)
        self._nlp: dict[str, Any] | None = None

    # -------------------------------------------------------------- evaluate
    def spectral_efficiency_batch(self, X: Any) -> np.ndarray:
        """log2(1 + SINR) [bit/s/Hz] for rows of column phases X [m, n] [rad]."""
        X = np.asarray(X, dtype=float).reshape(-1, self.n_columns)
        h = self._c + self.n_columns * (np.exp(1j * X) @ self._a)
        return np.log2(1.0 + np.abs(h) ** 2 * self._gain)

    def evaluate_batch(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float).reshape(-1, self.n_columns)
        viol = np.maximum(np.maximum(self.lower - X, X - self.upper).max(axis=1), 0.0)
        return -self.spectral_efficiency_batch(X), viol

    def evaluate(self, x: Any) -> tuple[float, float]:
        f, v = self.evaluate_batch(x)
        return float(f[0]), float(v[0])

    def capacity_bps(self, theta: Any) -> float:
        """Capacity [bit/s] with column phases theta [rad]."""
        return float(self.spectral_efficiency_batch(theta)[0] * self.params.bandwidth_hz)

    def closed_form(self) -> np.ndarray:
        """theta* of the channel module (column form, [0, 2 pi))."""
        return ch.optimal_phases(self.bs, self.ris, self.ac, self.params)

    def report(self, x: Any) -> dict[str, float]:
        """Capacities [Mb/s] of x quantised, x, theta* and the optimal discrete phases."""
        x = np.asarray(x, dtype=float).reshape(self.n_columns)
        q = ch.quantize_phases(x, self.resolution_rad)
        od = ch.optimal_discrete_phases(self.bs, self.ris, self.ac, self.params,
                                        self.resolution_rad)
        return {
            "capacity_mbps": mbps(self.capacity_bps(q)),
            "capacity_continuous_mbps": mbps(self.capacity_bps(x)),
            "capacity_closed_form_mbps": mbps(self.capacity_bps(self.closed_form())),
            "capacity_optimal_discrete_mbps": mbps(self.capacity_bps(od)),
        }

    # ------------------------------------------------------------------ NLP
    def casadi_nlp(self) -> dict[str, Any]:
        """max log2(1 + SINR) as min -(.) over theta (CasADi SX), built once."""
        if self._nlp is None:
            n = self.n_columns
            th = ca.SX.sym("theta", n)
            mag, psi = np.abs(self._a), np.angle(self._a)
            arg = th + ca.DM(psi)
            re = self._c + n * ca.dot(ca.DM(mag), ca.cos(arg))
            im = n * ca.dot(ca.DM(mag), ca.sin(arg))
            f = -ca.log1p((re**2 + im**2) * self._gain) / np.log(2.0)
            self._nlp = {
                "x": th, "f": f, "g": ca.SX(0, 1),
                "lbx": np.full(n, -TWO_PI), "ubx": np.full(n, 2 * TWO_PI),
                "lbg": np.zeros(0), "ubg": np.zeros(0), "x0": self.x0.copy(),
                # angles: wrap into the model's box [0, 2 pi) (exact equivalence)
                "postprocess": lambda x: np.mod(np.asarray(x, dtype=float), TWO_PI),
            }
        return self._nlp


def build(scenario: Any) -> P1Model:
    """P1 model of a ``family = "p1"`` instance (``[problem]`` keys: :data:`PROBLEM_KEYS`)."""
    p = problem_table(scenario, PROBLEM_KEYS)
    if scenario.ris.mounting == "stationary":
        if "ris_position_m" in scenario.problem:
            raise InputError("a stationary RIS sits at ris.stationary_position_m; remove this key",
                             field="problem.ris_position_m")
        ris = tuple(scenario.ris.stationary_position_m)
    else:
        ris = p["ris_position_m"]
    if np.allclose(ris, p["ac_position_m"]):
        raise InputError("the aircraft is at the RIS position", field="problem.ac_position_m")
    return P1Model(scenario, ris, p["ac_position_m"], name=scenario.name)
