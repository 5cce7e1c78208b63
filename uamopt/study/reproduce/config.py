"""Run profiles, the paper's constants and tolerances, the claim record and the
scenarios of the Fig. 9-12 configurations and phase schemes."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from uamopt.errors import InputError
from uamopt.scenario import Scenario, from_mapping, paper_literal_loop
from uamopt.study.channel import PAPER_STATIONARY, RESOLUTIONS
from uamopt.study.spec import instance_mapping


@dataclass(frozen=True)
class Profile:
    """Run size. Times in s. Only sizes and seeds, never a model parameter."""

    name: str
    flight_s: float  # Fig. 9-12 flights
    n_seeds_flights: int  # seeds of the pi/3 flights behind the Fig. 10 claims
    fig13_flight_s: float
    fig13_seeds: int
    delay_quick: bool
    fig13_sizes: tuple[int, ...] = (5, 20, 30, 50)
    planner: str = "pso"  # the paper's large-time-scale method


FULL = Profile("full", flight_s=30.0, n_seeds_flights=10, fig13_flight_s=30.0, fig13_seeds=10,
               delay_quick=False)
QUICK = Profile("quick", flight_s=20.0, n_seeds_flights=5, fig13_flight_s=20.0, fig13_seeds=3,
                delay_quick=True)
TINY = Profile("tiny", flight_s=5.0, n_seeds_flights=2, fig13_flight_s=4.0, fig13_seeds=1,
               delay_quick=True)

# --------------------------------------------------------------------- constants
SCHEMES: tuple[str, ...] = ("continuous", "fixed", *(f"discrete {r}" for r in RESOLUTIONS))
FINE = ("discrete pi/3", "discrete pi/4", "discrete pi/6", "discrete pi/12")  # "<= pi/3"
DEFAULT_SCHEME = "discrete pi/3"  # the scheme of the Fig. 10-12 flights
CONFIGS: tuple[str, ...] = ("airborne", "interference", "stationary")
# The loops the Fig. 9-12 flights are measured with (docs/reproduce.md): the scenario's
# own (by default the kinematically consistent loop of docs/planning.md) and the
# paper's, literally (scenario.paper_literal_loop); "both" measures each.
LOOPS: tuple[str, ...] = ("consistent", "paper")
LOOP_CHOICES: tuple[str, ...] = ("both", *LOOPS)
LOOP_TITLES = {"consistent": "consistent loop", "paper": "paper-literal loop"}
LOOP_FOLDERS = {"consistent": "", "paper": "paper-loop"}  # where its Fig. 9-12 files go
CONFIG_TITLES = {"airborne": "(a) airborne RIS", "interference": "(b) airborne RIS + interference",
                 "stationary": "(c) stationary RIS"}
PAPER_INTERFERER = ((800.0, 100.0), 1.0)

# Tolerances of the verdicts (docs/reproduce.md). All stated in the entries' "why".
CLOSE_PCT = 5.0  # "close": time-mean rate within 5 % of the reference
SPEED_PCT = 5.0  # "roughly 45 / 60 m/s": time-mean layer speed within 5 %
VERTICAL_PCT = 5.0  # "close to zero": mean |v_y| below 5 % of mean |v_x|
DIP_M = 100.0  # the dip is "near the interferer": carrier within 100 m of it
FEW_FRACTION = 0.2  # "few aircraft switch": 0 < switches per flight <= 20 % of the fleet
SETTLE_S = 3.0  # "settles after ~2 s": settling time (10 % band) at most 3 s
BAND = 0.10  # settling band, fraction of the trace's maximum
TO_ZERO = 0.05  # "converges to 0": final value below 5 % of the trace's maximum
TDUR_TOL_S = 0.1  # t_dur values match within one step (0.1 s)
PCT_TOL = 10.0  # percentages match within 10 percentage points
CV_RATIO = 2.0  # "fixed phase changes intensely": CV at least twice the continuous's

FIGURES: tuple[str, ...] = ("fig8/fig8.png", "fig9.png", "fig10.png", "fig11.png", "fig12.png",
                            "fig13.png", "fig13-packed.png")

Claim = dict[str, Any]


def claim(claim: str, paper: Any, measured: Any, holds: bool, why: str) -> Claim:
    if isinstance(measured, float) and not math.isfinite(measured):
        measured = None  # JSON has no NaN; "why" says what is missing
    return {"claim": claim, "paper": paper, "measured": measured, "holds": bool(holds), "why": why}


# --------------------------------------------------------------------- scenarios
def override(sc: Scenario, **sections: dict[str, Any] | None) -> Scenario:
    """``sc`` with section fields replaced (validated again)."""
    data = instance_mapping(sc)
    for sec, fields in sections.items():
        if fields is None:
            data.pop(sec, None)
            continue
        cur = data.get(sec)
        data[sec] = {**(cur if isinstance(cur, dict) else {}), **fields}
    return from_mapping(data, source="reproduce")


def check_loop(name: str) -> None:
    """InputError (field ``--loop``) unless ``name`` is one of :data:`LOOP_CHOICES`."""
    if name not in LOOP_CHOICES:
        raise InputError(f"unknown loop {name!r}; known: {', '.join(LOOP_CHOICES)}",
                         field="--loop")


def loop_scenario(sc: Scenario, loop: str) -> Scenario:
    """``sc`` flown with one of :data:`LOOPS`: ``consistent`` is ``sc`` as given,
    ``paper`` its paper-literal loop (:func:`uamopt.scenario.paper_literal_loop`)."""
    if loop == "consistent":
        return sc
    if loop == "paper":
        return paper_literal_loop(sc)
    raise ValueError(f"unknown loop {loop!r}; known: {', '.join(LOOPS)}")


def config_scenario(sc: Scenario, config: str) -> Scenario:
    """The scenario of one Fig. 9/10 configuration (``airborne``, ``interference``,
    ``stationary``); the interferer and stationary position come from ``sc`` if it
    has them, else from the paper's Table."""
    if config == "airborne":
        return override(sc, ris={"mounting": "airborne"}, interference=None)
    if config == "interference":
        jam = ({"position_m": list(sc.interference.position_m), "power_dbm": sc.interference.power_dbm}
               if sc.interference is not None else
               {"position_m": list(PAPER_INTERFERER[0]), "power_dbm": PAPER_INTERFERER[1]})
        return override(sc, ris={"mounting": "airborne"}, interference=jam)
    if config == "stationary":
        pos = sc.ris.stationary_position_m or PAPER_STATIONARY
        return override(sc, ris={"mounting": "stationary", "stationary_position_m": list(pos)},
                         interference=None)
    raise ValueError(f"unknown configuration {config!r}")


def scheme_cases(sc: Scenario, scheme: str, planner: str) -> tuple[Scenario, str]:
    """(scenario, planner) of one Fig. 9 phase scheme: continuous and fixed fly without
    the large-time-scale planner, the discrete resolutions with it."""
    if scheme in ("continuous", "fixed"):
        return override(sc, ris={"phase_scheme": scheme}), "none"
    xi = RESOLUTIONS[scheme.removeprefix("discrete ")]
    return override(sc, ris={"phase_scheme": "discrete", "resolution_xi": xi}), planner
