"""The one mapping from a validated scenario onto physics and solver parameters.

Physics (:mod:`uamopt.physics`) never imports the schema; every consumer (formulations,
control, the simulator, reports) gets its parameters from here, so a field of the
scenario reaches the physics through exactly one function:

* :func:`channel_params_from`, :func:`interferer_from`: the RIS channel;
* :func:`safety_params`, :func:`d_safe_of`, :func:`d_safe_coefficients_of`: the
  safe-separation model;
* :func:`field_weights` (in the order of :data:`FIELD_NAMES`): the CPF field weights.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt.physics import channel as ch
from uamopt.physics.safety import safe_distance_at, safe_distance_coefficients

#: the CPF fields, in the order of :func:`field_weights` and of every field array
FIELD_NAMES: tuple[str, ...] = ("attr", "stab", "repu", "layer", "goal")


def channel_params_from(scenario: Any) -> ch.ChannelParams:
    """Channel parameters (link budget, panel, BS position) of a scenario."""
    c, r = scenario.channel, scenario.ris
    return ch.ChannelParams(
        beta_db=c.beta_db,
        alpha_bs_ris=c.alpha_bs_ris,
        alpha_bs_direct=c.alpha_bs_direct,
        alpha_ris_ac=c.alpha_ris_ac,
        tx_power_dbm=c.tx_power_dbm,
        noise_psd_dbm_hz=c.noise_psd_dbm_hz,
        bandwidth_hz=c.bandwidth_hz,
        n_elements=int(r.n_elements),
        wavelength_m=r.wavelength_m,
        spacing_m=r.spacing_m,
        bs_position=point_xy(scenario.base_station.position_m),
        min_distance_m=c.min_distance_m,
        direct_link_extra_loss_db=c.direct_link_extra_loss_db,
    )


def point_xy(point: Any) -> tuple[float, float]:
    """A validated ``Point`` (x, y) [m] as two floats."""
    x, y = point
    return float(x), float(y)


def safety_params(scenario: Any) -> dict[str, float]:
    """Keyword arguments ``B, b, t1, t2`` of
    :func:`uamopt.physics.safety.horizontal_safe_distance` from a scenario."""
    s = scenario.safety
    return dict(B=s.leader_decel_mps2, b=s.follower_decel_mps2,
                t1=s.detect_delay_s, t2=s.react_delay_s)


def interferer_from(scenario: Any) -> ch.Interferer | None:
    """The scenario's interferer, or None when it has none."""
    i = scenario.interference
    if i is None:
        return None
    return ch.Interferer(position=point_xy(i.position_m), power_dbm=i.power_dbm)


def d_safe_of(speed_mps: NDArray[np.float64], scenario: Any) -> NDArray[np.float64]:
    """Horizontal safe separation [m] for follower speeds ``speed_mps`` (paper eq. d^H_safe)."""
    return safe_distance_at(np.abs(speed_mps), *d_safe_coefficients_of(scenario))


def d_safe_coefficients_of(scenario: Any) -> tuple[float, float]:
    """``(quad, lin)`` of :func:`d_safe_of`: ``d^H_safe(v) = quad v^2 + lin v`` [m] (for a
    caller that solves for the speed, e.g. the planner's separation bound)."""
    s = scenario.safety
    return _d_safe_coefficients(s.leader_decel_mps2, s.follower_decel_mps2, s.detect_delay_s,
                                s.react_delay_s)


#: checked once per set of constants: d_safe_of runs dozens of times per simulated step
_d_safe_coefficients = lru_cache(maxsize=64)(safe_distance_coefficients)


def field_weights(scenario: Any) -> NDArray[np.float64]:
    """The field weights ``[w1..w5]`` of ``scenario.cpf``, in the order of :data:`FIELD_NAMES`."""
    c = scenario.cpf
    return np.array([c.w_attr, c.w_stab, c.w_repu, c.w_layer, c.w_goal])
