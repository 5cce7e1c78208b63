r"""The paper's Sec. V, claim by claim: profiles, flights, the Fig. 13 study and the claims.

``uamopt reproduce`` (:func:`uamopt.report.reproduce.reproduce`) runs them and writes
the figures, ``report.md`` and ``claims.json``.

:func:`uamopt.report.reproduce.reproduce` writes into ``out``::

    fig8/                 Fig. 8 a-d (uamopt.report.delay: fig8.png, CSVs, its claims.json)
    fig9.png              Fig. 9 a-c: data rate BS -> high-layer aircraft per phase scheme
    fig9_rates.csv        the fleet-mean rate [Mb/s] per (case, scheme, t)
    fig10.png             Fig. 10 a-c: trajectories (airborne, + interference, stationary)
    fig11.png             Fig. 11 a-b: horizontal / vertical velocity (airborne flight)
    fig12.png             Fig. 12 a-f: composite field over time (airborne flight)
    fig13.png             Fig. 13: IPR vs t_dur, 5/20/30/50 aircraft per layer, +/- switching,
                          on the paper's geometry (uniform in [0, 2000] m, starts in conflict)
    fig13-packed.png      the second reading: layers packed at >= 1.1 d_safe (fig13-packed/)
    fig13/                the sweep behind Fig. 13 (uamopt.study: study.toml, instances/,
                          results/ with study.json, cases/*.json, results.csv; resumable);
                          study-policies.toml, results-policies/: the other switching
                          policies on the same instances (report.md's policy table)
    paper-loop/           fig9_rates.csv, fig9.png ... fig12.png of the paper-literal loop
                          (``loop="both"`` or ``"paper"``; the default loop's are above)
    claims.json           one entry per claim of Sec. V and the abstract (and per loop
                          for Figs. 9-12: ``loop`` = consistent | paper | null)
    report.md             claim by claim, both Fig. 13 readings, the five-policy table,
                          the figures, parameters and runtimes

Every ``measured`` value is computed from this run's flights and bounds; nothing is
copied from the paper. Claims are evaluated with numeric tolerances stated in each
entry's ``why`` and in ``docs/reproduce.md``.

How the figures are produced
----------------------------
* **Fig. 9, 10, 11, 12** come from *simulated* flights of the scenario (5 aircraft per
  layer, :class:`uamopt.sim.Simulator`, gradient CPF policy, layer switching on) in three
  configurations: airborne RIS; airborne RIS with the interferer (the scenario's, else
  the paper's 1 dBm at (800, 100)); stationary RIS (the scenario's position, else the
  paper's (400, 100)). One flight per phase scheme: ``continuous`` and ``fixed`` (Θ = 0)
  fly without the large-time-scale planner (the paper: the continuous shift "does not
  need" it; a fixed panel has no phases to align with the trajectory); each discrete
  resolution (π, π/2, π/3, π/4, π/6, π/12) flies with the P4 planner (PSO, the paper's
  method) at that resolution. The plotted rate is the mean over the served high-layer
  aircraft at each time. Fig. 10-12 show the discrete π/3 flights (the scenario's
  default scheme); the Fig. 10 claims use ``n_seeds_flights`` seeds (simulator seed and
  generator seed both ``seed + s``).
* **Fig. 13** is a study (:mod:`uamopt.study`, kind ``simulate``, backend ``pso``): for
  each size N in (5, 20, 30, 50) aircraft per layer and each placement seed one instance
  file, swept over ``layer_switching.enabled`` in {true, false}. N = 5 is the scenario's
  own fleet (the paper's: 150 m apart in [0, 2000] m, jitter 15 m). Larger N cannot fit in 2000 m without starting
  in conflict (d_safe = 72 / 112 m at 45 / 60 m/s), so the layer is packed at
  ``spacing_n = max(150 * 5 / N, 1.1 d_safe(v_n))`` with jitter ``min(15, (spacing_n -
  d_safe)/4)`` and the airspace extended to leave the last aircraft the paper's 1350 m of
  run-out: the traffic density rises from 5 to 20 per layer and then stays at 1.1 d_safe
  (the layer's conflict-free capacity); 30 and 50 are longer platoons. The curve per (N,
  switching) pools the conflict episodes of all seeds (IPR = (Σ n_cfl - Σ n_int)/Σ n_cfl;
  t_dur(IPR=1) = the longest episode over the seeds).
* **The five-policy table** (``report.md``): on the paper geometry the same instances
  also fly ``paper-listing``, ``gap-checked`` and ``assignment`` (a second study, grid
  ``layer_switching.policy``; the MILP given ``policy_table.STUDY_TIME_LIMIT_S``); per
  (N, policy) :func:`uamopt.study.policy_table.pool_runs` over the seeds.

Profiles
--------
``quick=False`` uses :data:`FULL`, ``quick=True`` :data:`QUICK`; tests pass
``profile=TINY`` (seconds per group, not for results). A profile sets flight lengths,
seed counts and the delay report's ``quick`` flag, never a model parameter.
"""

from uamopt.study.reproduce.claims import (  # noqa: E501
    fig8_claims,
    fig9_claims,
    fig10_claims,
    fig11_claims,
    fig12_claims,
)
from uamopt.study.reproduce.config import (
    CONFIGS,
    DEFAULT_SCHEME,
    FIGURES,
    FULL,
    LOOPS,
    QUICK,
    SCHEMES,
    TINY,
    Profile,
    config_scenario,
    loop_scenario,
    scheme_cases,
)
from uamopt.study.reproduce.fig13 import (
    FIG13_GEOMETRIES,
    fig13_aircraft,
    fig13_claims,
    fig13_fleet,
    fig13_table,
    run_fig13,
    write_fig13_study,
)
from uamopt.study.reproduce.flights import Flight, fly

__all__ = ["CONFIGS", "DEFAULT_SCHEME", "FIGURES", "LOOPS", "SCHEMES", "FULL", "QUICK", "TINY", "Flight", "Profile", "config_scenario", "fig8_claims",
           "fig9_claims", "fig10_claims", "fig11_claims", "fig12_claims", "fig13_claims",
           "fig13_fleet", "fig13_aircraft", "fig13_table", "FIG13_GEOMETRIES", "fly", "loop_scenario",
           "run_fig13",
           "scheme_cases", "write_fig13_study"]
