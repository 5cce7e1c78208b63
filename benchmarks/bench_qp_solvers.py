"""Dense QP solvers on the condensed per-aircraft CPF QPs, against OSQP polished at 1e-9.

    python benchmarks/bench_qp_solvers.py [--m 200] [--steps 3] [--seed 0]

Traffic: ``m`` aircraft in layers 1 and 2 (gaps 60-250 m: some pairs in conflict),
advanced ``steps`` receding-horizon steps by the applied accelerations, so the working
sets change a little between steps as in a flight. Each step, every aircraft's
condensed QP (``uamopt.formulations.cpf_condensed``) is solved one call per aircraft by:

* ``daqp cold`` (``daqp.solve``, no warm start) and ``daqp warm`` (``sense`` flags from
  the aircraft's working set of the previous step);
* ``proxsuite`` (dense PROXQP, one object per aircraft, warm-started from the previous
  step's solution; eps 1e-9);
* ``piqp`` (dense proximal interior point, eps 1e-9) and ``quadprog`` (Goldfarb-Idnani
  dual active set; it needs a positive definite Hessian, so the slacks get 1e-9 of
  curvature) where they are installed (they are not dependencies of uamopt);

and by the ``daqp`` backend itself (batched certified working sets, DAQP where they
changed) on the full-space model (``daqp backend``) and on the QP policy's model over the
inputs (``daqp inputs``: step parameters through the per-pattern maps, the parametric
certificate), and by ``osqp-blocks`` (the former QP-policy solver, one OSQP per
aircraft). Times
are per aircraft-solve, median over the steps after the first; accuracy is the worst
first-step acceleration difference [m/s^2] and relative objective difference to OSQP.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import random_traffic  # noqa: E402 - the one traffic generator

from uamopt import scenario
from uamopt.backends import get
from uamopt.formulations import cpf_qp
from uamopt.formulations.cpf_condensed import CondensedCpf, CpfInputQp

HIGH = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000}
BIG = 1e30


def _daqp(warm):
    import daqp

    def solve(pat, f, lo, up, state):
        sense = np.zeros(lo.size, dtype=np.int32)
        if warm and state.get("w") is not None and state["w"].size == lo.size:
            w = state["w"]
            sense = np.where(w != 0, 1 + 2 * (w < 0), 0).astype(np.int32)
        x, _, flag, info = daqp.solve(pat.H, f, pat.C, np.minimum(up, BIG),
                                      np.maximum(lo, -BIG), sense, primal_tol=1e-9)
        state["w"] = np.sign(info["lam"]).astype(np.int8)
        return x, flag >= 1
    return solve


def _proxsuite(pat, f, lo, up, state):
    import proxsuite

    qp = state.get("qp")
    if qp is None or state.get("key") != pat.key:
        qp = proxsuite.proxqp.dense.QP(pat.nu, 0, pat.nc)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(pat.H, f, None, None, pat.C, np.maximum(lo, -BIG), np.minimum(up, BIG))
        state["qp"], state["key"] = qp, pat.key
    else:
        qp.update(g=f, l=np.maximum(lo, -BIG), u=np.minimum(up, BIG))
    qp.solve()
    return np.array(qp.results.x), qp.results.info.status.name.endswith("SOLVED")


def _piqp(pat, f, lo, up, state):
    import piqp

    s = piqp.DenseSolver()
    s.settings.eps_abs = 1e-9
    s.settings.eps_rel = 0.0
    s.setup(np.asfortranarray(pat.H), f, None, None, np.asfortranarray(pat.C),
            np.maximum(lo, -BIG), np.minimum(up, BIG))
    st = s.solve()
    return np.array(s.result.x), st.name == "PIQP_SOLVED"


def _quadprog(pat, f, lo, up, state):
    import quadprog

    G = pat.H + 1e-9 * np.eye(pat.nu)
    fin_u, fin_l = np.isfinite(up), np.isfinite(lo)
    C = np.vstack([-pat.C[fin_u], pat.C[fin_l]]).T  # quadprog: C'x >= b
    b = np.concatenate([-up[fin_u], lo[fin_l]])
    x = quadprog.solve_qp(G, -f, C, b, 0)[0]
    return x, True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--m", type=int, default=200)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    scn = scenario.default()
    rng = np.random.default_rng(a.seed)
    m, dt = a.m, scn.time.dt_s
    solvers = {"daqp cold": _daqp(False), "daqp warm": _daqp(True), "proxsuite": _proxsuite}
    for name, fn in (("piqp", _piqp), ("quadprog", _quadprog)):
        try:
            __import__(name)
            solvers[name] = fn
        except ImportError:
            print(f"({name} not installed: skipped)")
    model = cpf_qp.CpfQp(scn, m)
    blocks_model = cpf_qp.CpfQp(scn, m)
    inputs_model = CpfInputQp(scn, m)
    cond = CondensedCpf(model)
    states = {k: [dict() for _ in range(m)] for k in solvers}
    times = {k: [] for k in [*solvers, "daqp backend", "daqp inputs", "osqp-blocks"]}
    err = {k: 0.0 for k in times}
    batch = random_traffic(rng, scn, m, gap_m=(60.0, 250.0))
    for step in range(a.steps + 1):
        ref_model = cpf_qp.CpfQp(scn, m)  # a cold reference every step
        for md in (model, ref_model, blocks_model, inputs_model):
            md.update(batch)
        ref = get("osqp").solve(ref_model, HIGH)
        a_ref = ref_model.first_accelerations(ref.x)
        groups = cond.refresh()
        for name, fn in solvers.items():
            inputs, t0 = {}, time.perf_counter()
            for gi, g in enumerate(groups):
                inputs[gi] = np.array([fn(g.pattern, g.f[j], g.lo[j], g.up[j],
                                          states[name][g.members[j]])[0]
                                       for j in range(g.members.size)])
            t = time.perf_counter() - t0
            x = cond.expand(inputs)
            if step:
                times[name].append(t / m)
            fun, _ = model.evaluate(x)
            err[name] = max(err[name], float(np.abs(model.first_accelerations(x) - a_ref).max()),
                            )
            err[name + " obj"] = max(err.get(name + " obj", 0.0),
                                     abs(fun - ref.fun) / max(1.0, abs(ref.fun)))
        for name, md in (("daqp backend", model), ("daqp inputs", inputs_model),
                         ("osqp-blocks", blocks_model)):
            r = get(name.split()[0]).solve(md, {} if name != "osqp-blocks" else
                                           {"eps_abs": 1e-6, "eps_rel": 1e-6})
            if step:
                times[name].append(r.solve_time_s / m)
            err[name] = max(err[name], float(np.abs(md.first_accelerations(r.x) - a_ref).max()))
            err[name + " obj"] = max(err.get(name + " obj", 0.0),
                                     abs(r.fun - ref.fun) / max(1.0, abs(ref.fun)))
        acc = model.first_accelerations(get("daqp").solve(model, {}).x)
        pos = batch.pos + dt * batch.vel + 0.5 * dt * dt * acc
        vel = np.clip(batch.vel + dt * acc, [0.0, -np.inf], [scn.dynamics.v_max_mps, np.inf])
        batch = cpf_qp.make_batch(pos, vel, batch.layer, goal=batch.goal,
                                  consensus_range_m=scn.cpf.consensus_range_m)
    pats = {g.pattern.key: g.pattern for g in cond.groups}
    print(f"M = {m}, {len(pats)} patterns, condensed nu = "
          f"{sorted({p.nu for p in pats.values()})}, rows = {sorted({p.nc for p in pats.values()})}")
    print(f"{'solver':>14} {'us/aircraft':>12} {'max |da0| m/s^2':>16} {'max rel dF':>11}")
    for name in times:
        print(f"{name:>14} {1e6 * float(np.median(times[name])):>12.1f} {err[name]:>16.1e} "
              f"{err[name + ' obj']:>11.1e}")


if __name__ == "__main__":
    main()
