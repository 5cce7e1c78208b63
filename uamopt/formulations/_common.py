"""Helpers shared by the formulation modules: scenario -> channel and safety
parameters, and validation of the family-specific ``[problem]`` table.

:func:`channel_params_from` is the one place where scenario fields are mapped onto
:class:`uamopt.physics.channel.ChannelParams`; other formulations (P2, P3) may use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import StrictBool, StrictStr

from uamopt.errors import InputError
from uamopt.physics import channel as ch
from uamopt.scenario import Int, Point, Real, check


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
        bs_position=tuple(float(v) for v in scenario.base_station.position_m),
        min_distance_m=c.min_distance_m,
        direct_link_extra_loss_db=c.direct_link_extra_loss_db,
    )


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
    return ch.Interferer(position=tuple(float(v) for v in i.position_m), power_dbm=i.power_dbm)


# ----------------------------------------------------------------- problem table
# The same number rules as every schema field (uamopt.scenario: finite, strictly typed).
_KINDS = {"float": Real, "int": Int, "bool": StrictBool, "str": StrictStr, "point": Point}


def problem_table(
    scenario: Any, spec: Mapping[str, tuple[str, Any]]
) -> dict[str, Any]:
    """Validate ``scenario.problem`` against ``spec`` = {key: (kind, default)}.

    kind is one of float, int, bool, str, point (a pair of numbers, metres). Unknown
    keys and wrong types raise InputError with ``field="problem.KEY"``. Returns the
    table with defaults filled in (points as tuples of float).
    """
    table = dict(scenario.problem)
    out: dict[str, Any] = {}
    for key in table:
        if key not in spec:
            raise InputError(
                f"unknown key (known: {', '.join(sorted(spec))})", field=f"problem.{key}"
            )
    for key, (kind, default) in spec.items():
        if key not in table:
            out[key] = default
            continue
        out[key] = check(_KINDS[kind], table[key], f"problem.{key}")
    return out
