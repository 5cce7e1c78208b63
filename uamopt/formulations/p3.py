r"""P3 (paper Sec. IV-B): one aircraft, one slot ``dt``; decision = the slot's
acceleration ``a = (a_x, a_y)`` (2 variables), everything else a parameter.

With ``s' = s + v dt + a dt^2/2`` and ``v' = v + a dt`` (own next state) and the
neighbours / RIS partner predicted at constant velocity::

    min  w1 (x_pre' - x' - d_safe(v_x'))^2 + w2 ((v_x' - v_n)^2 + v_y'^2) - w3 C
    C1   theta = theta* (optimal continuous phases, substituted: C = capacity as in P2)
    C2   x_pre' - x' >= d_safe(v_x'),   x' - x_fol' >= d_safe(v_fol)
    C3   |h' - n H| <= layer_band_m     (a band: with the equality h' = nH the decision
                                         would be one-dimensional; band 0 = the paper)
    C4   v_2 > v_1 > v_0                (expected speeds; checked by the scenario)
    and  ||a|| <= a_max,  0 <= v_x' <= v_max.

``C``: if the ego is in the top layer, the capacity it receives through its partner's
RIS; if the ego is a low-layer RIS carrier, the capacity of the high-layer partner it
serves. The parameter vector ``p`` (:data:`P_NAMES`) holds own state, layer targets,
neighbours (with presence flags) and partner, so one nlpsol serves every slot.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from uamopt.errors import InputError
from uamopt.formulations.p2 import (
    WEIGHT_KEYS,
    SharedParams,
    capacity_mbps,
    capacity_mbps_casadi,
    check_pairs,
    drop_solver_cache,
    dsafe,
    nlp_dict,
    rank_pairs,
    shared_params,
    weight,
)
from uamopt.formulations.problem import check_keys
from uamopt.physics.safety import horizontal_safe_distance, layer_neighbours
from uamopt.scenario import Int, Real, check

P_NAMES = ("x", "h", "vx", "vy", "h_n", "v_n", "has_pre", "x_pre", "vx_pre", "has_fol",
           "x_fol", "vx_fol", "has_partner", "ego_is_ris", "x_par", "h_par", "vx_par",
           "vy_par")
_P = {k: j for j, k in enumerate(P_NAMES)}

DEFAULT_BACKEND = "ipopt"  # what `uamopt solve` uses without --solver

PROBLEM_KEYS = {
    "ego": "index of the optimised aircraft in the aircraft list (required)",
    "partner": "index of its RIS partner, or -1 for none (default: rank pairing)",
    **WEIGHT_KEYS,
    "layer_band_m": "C3 tolerance |h' - nH| [m] (default 1.0)",
    "ego_height_offset_m": "ego's initial height offset from its layer [m] (default 0)",
    "ego_vertical_speed_mps": "ego's initial vertical speed [m/s] (default 0)",
}

FloatArray = NDArray[np.float64]


class P3Model(SharedParams):
    """P3 for one aircraft and one slot. ``x = (a_x, a_y)`` [m/s^2]."""

    family = "p3"

    def __init__(self, scenario: Any):
        table = dict(scenario.problem)
        check_keys(table, PROBLEM_KEYS)
        self.name = scenario.name
        if "ego" not in table:
            raise InputError("required: index of the optimised aircraft", field="problem.ego")
        x0, layer, v0 = scenario.initial_aircraft()
        m = x0.size
        ego = check(Int, table["ego"], "problem.ego")
        if not 0 <= ego < m:
            raise InputError(f"expected an aircraft index 0..{m - 1}, got {ego!r}",
                             field="problem.ego")
        shared_params(self, scenario, table)
        self.band = weight(table, "layer_band_m", 1.0)
        heights = np.asarray(scenario.layers.heights_m, dtype=float)
        speeds = np.asarray(scenario.layers.speeds_mps, dtype=float)
        top = heights.size - 1
        h0 = heights[layer]
        vy0 = np.zeros(m)
        for key, arr in (("ego_height_offset_m", h0), ("ego_vertical_speed_mps", vy0)):
            if key in table:
                arr[ego] += check(Real, table[key], f"problem.{key}")
        if "partner" in table:
            part = check(Int, table["partner"], "problem.partner")
            if part == -1:
                partner = -1
            else:
                pair = [(ego, part)] if layer[ego] == 1 else [(part, ego)]
                check_pairs(pair, layer, 1, top, "partner")
                partner = int(part)
        else:
            pairs = rank_pairs(x0, layer, 1, top)
            partner = next((b for a, b in pairs if a == ego),
                           next((a for a, b in pairs if b == ego), -1))
        front, rear = layer_neighbours(x0, layer)
        p = np.zeros(len(P_NAMES))
        p[_P["x"]], p[_P["h"]], p[_P["vx"]], p[_P["vy"]] = x0[ego], h0[ego], v0[ego], vy0[ego]
        p[_P["h_n"]], p[_P["v_n"]] = heights[layer[ego]], speeds[layer[ego]]
        if front[ego] >= 0:
            p[_P["has_pre"]], p[_P["x_pre"]], p[_P["vx_pre"]] = 1, x0[front[ego]], v0[front[ego]]
        if rear[ego] >= 0:
            p[_P["has_fol"]], p[_P["x_fol"]], p[_P["vx_fol"]] = 1, x0[rear[ego]], v0[rear[ego]]
        # No partner: a dummy geometry 1 H above (flag 0 removes the term) so the
        # capacity expression stays finite (0 * NaN would poison the NLP).
        p[_P["x_par"]], p[_P["h_par"]] = x0[ego], h0[ego] + scenario.layers.spacing_m
        if partner >= 0:
            p[_P["has_partner"]] = 1
            p[_P["ego_is_ris"]] = float(layer[ego] != top)
            p[_P["x_par"]], p[_P["h_par"]] = x0[partner], h0[partner]
            p[_P["vx_par"]], p[_P["vy_par"]] = v0[partner], 0.0
        self.p0 = p
        self.ego, self.partner = ego, partner
        self.lower = np.full(2, -self.a_max)
        self.upper = np.full(2, self.a_max)
        self.x0 = np.zeros(2)
        self._build()

    # ----------------------------------------------------------------- pieces
    def _next(self, ax: Any, ay: Any, p: Any) -> dict[str, Any]:
        """Own and neighbours' next-slot quantities (works for numpy and CasADi)."""
        dt = self.dt
        g = {k: p[_P[k]] for k in P_NAMES}
        return dict(
            x=g["x"] + g["vx"] * dt + 0.5 * ax * dt * dt,
            h=g["h"] + g["vy"] * dt + 0.5 * ay * dt * dt,
            vx=g["vx"] + ax * dt, vy=g["vy"] + ay * dt,
            x_pre=g["x_pre"] + g["vx_pre"] * dt, x_fol=g["x_fol"] + g["vx_fol"] * dt,
            x_par=g["x_par"] + g["vx_par"] * dt, h_par=g["h_par"] + g["vy_par"] * dt, **{
                k: g[k] for k in ("h_n", "v_n", "has_pre", "has_fol", "has_partner",
                                  "ego_is_ris", "vx_fol")})

    def _build(self) -> None:
        a = ca.SX.sym("a", 2)
        p = ca.SX.sym("p", len(P_NAMES))
        s = self._next(a[0], a[1], p)
        gap_pre = s["x_pre"] - s["x"] - dsafe(s["vx"], self.safety)
        gap_fol = s["x"] - s["x_fol"] - dsafe(s["vx_fol"], self.safety)
        # ego as RIS carrier serves the partner; ego in the top layer is served
        r = s["ego_is_ris"]
        ris_x = r * s["x"] + (1 - r) * s["x_par"]
        ris_h = r * s["h"] + (1 - r) * s["h_par"]
        ac_x = r * s["x_par"] + (1 - r) * s["x"]
        ac_h = r * s["h_par"] + (1 - r) * s["h"]
        cap = capacity_mbps_casadi(ris_x, ris_h, ac_x, ac_h, self.chan)
        f = (self.w1 * s["has_pre"] * gap_pre**2
             + self.w2 * ((s["vx"] - s["v_n"]) ** 2 + s["vy"] ** 2)
             - self.w3 * s["has_partner"] * cap)
        # flags multiply C2 so an absent neighbour gives 0 >= 0
        g = ca.vertcat(s["has_pre"] * gap_pre, s["has_fol"] * gap_fol, s["h"] - s["h_n"],
                       s["vx"], a[0] ** 2 + a[1] ** 2)
        self._lbg = np.array([0.0, 0.0, -self.band, 0.0, -np.inf])
        self._ubg = np.array([np.inf, np.inf, self.band, self.v_max, self.a_max**2])
        self._w, self._p, self._f, self._g = a, p, f, g

    def casadi_nlp(self, parametric: bool = False) -> dict[str, Any]:
        """``dict(x, f, g, lbx, ubx, lbg, ubg, x0)`` for the current parameters ``p0``;
        ``parametric=True`` keeps ``p`` symbolic and adds ``p``, ``p0`` (see
        :data:`P_NAMES`), so one nlpsol serves every slot."""
        return nlp_dict(self, parametric)

    def set_parameters(self, p: Any) -> None:
        """New slot data (vector ordered as :data:`P_NAMES`)."""
        self.p0 = np.asarray(p, dtype=float).reshape(len(P_NAMES)).copy()
        drop_solver_cache(self)

    def evaluate_grid(self, ax: Any, ay: Any) -> tuple[FloatArray, FloatArray]:
        """Objective and max violation for arrays of accelerations (numpy, physics
        module for capacity and d_safe), broadcast over ``ax``, ``ay``."""
        ax, ay = np.broadcast_arrays(np.asarray(ax, float), np.asarray(ay, float))
        s = self._next(ax, ay, self.p0)
        ds_own = horizontal_safe_distance(np.maximum(s["vx"], 0.0), **self.safety)
        ds_fol = horizontal_safe_distance(max(s["vx_fol"], 0.0), **self.safety)
        gap_pre = s["x_pre"] - s["x"] - ds_own
        gap_fol = s["x"] - s["x_fol"] - ds_fol
        f = self.w2 * ((s["vx"] - s["v_n"]) ** 2 + s["vy"] ** 2)
        if s["has_pre"]:
            f = f + self.w1 * gap_pre**2
        if s["has_partner"]:
            own = np.stack([s["x"], s["h"]], -1)
            par = np.broadcast_to(np.array([s["x_par"], s["h_par"]]), own.shape)
            ris, ac = (own, par) if s["ego_is_ris"] else (par, own)
            f = f - self.w3 * capacity_mbps(ris, ac, self.chan)
        viol = np.zeros_like(f)
        if s["has_pre"]:
            viol = np.maximum(viol, -gap_pre)
        if s["has_fol"]:
            viol = np.maximum(viol, -gap_fol)
        viol = np.maximum(viol, np.abs(s["h"] - s["h_n"]) - self.band)
        viol = np.maximum(viol, np.maximum(-s["vx"], s["vx"] - self.v_max))
        viol = np.maximum(viol, np.hypot(ax, ay) - self.a_max)
        return f, np.maximum(viol, 0.0)

    def evaluate(self, x: Any) -> tuple[float, float]:
        xv = np.asarray(x, dtype=float).ravel()
        f, v = self.evaluate_grid(xv[0], xv[1])
        return float(f), float(v)


def build(scenario: Any) -> P3Model:
    """The P3 slot problem of an instance (``family = "p3"``)."""
    return P3Model(scenario)
