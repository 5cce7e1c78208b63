"""Typed, validated scenario / instance schema and its TOML loader.

Size: over 500 lines on purpose: every section of an instance file is here, so one
module is the whole data dictionary of the input (and ``uamopt schema`` its export).

One schema (``schema = "uamopt.problem/1"``) covers every instance file. The
defaults of the models below *are* the ``paper`` preset: Table I of the paper with
the corrections recorded in ``docs/assumptions.md`` (30 dBm not 300 dBm, noise as a
density over a 5 MHz band, path-loss exponents mapped by the text's symbols, L = 4096).
A file states only what differs from the preset.

Instances are frozen after loading (pydantic ``frozen=True``, tuples not lists), and
strict: unknown keys, wrong types, out-of-range values and cross-field violations
raise :class:`uamopt.errors.InputError` naming the file and the field path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Final, Literal, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from uamopt._toml import field_path, input_error, read_toml, require_schema, shown
from uamopt.errors import InputError

SCHEMA: Final = "uamopt.problem/1"
SPEED_OF_LIGHT_MPS = 299_792_458.0

# --------------------------------------------------------------- numbers and limits
# Every number in an instance file is one of the aliases below, so the rules hold for
# every field, present and future: finite (no NaN, no +-inf), strictly typed (a boolean
# is not a number, 2.0 is not an integer; an integer is accepted where a real is
# expected) and within a magnitude that the models can compute with. The limits are
# documented in docs/limits.md (the error contract); the message of a refused value
# names the limit.
MAX_ABS = 1e12  # any real: metres, seconds, Hz, Mb/s, weights (1e12 m is 7 AU)
MAX_DB = 300.0  # any level in dB / dBm: 10**(300/10) still fits a float with room
MAX_INT = 2**53  # any integer without a limit of its own: exact as a float
MAX_LAYERS = 64
MAX_AIRCRAFT = 100_000  # aircraft in one instance
MAX_STEPS = 1_000_000  # simulation steps, duration_s / dt_s
# Work and memory of a flight grow with aircraft x steps (the trajectory log holds
# ~20 numbers per aircraft and step: 5e7 of them are ~8 GB).
MAX_AIRCRAFT_STEPS = 50_000_000
MAX_HORIZON_STEPS = 500  # receding-horizon length of a CPF QP / P2 (beyond: not what was meant)
MAX_RIS_ELEMENTS = 65_536  # a 256 x 256 panel (the paper: 64 x 64)
# The exact P4 solver visits every phase-lattice level across the panel's steering
# range, 4 (2 d / lambda) / xi of them (12 in the paper): at most this many.
MAX_PHASE_LEVELS = 4_096
MAX_GRID_POINTS = 10_000  # length of a netcalc load or delay grid, and delay / split step
MAX_NETCALC_CELLS = 50_000_000  # union-bound table: delay lattice x backlog terms (paper: 1.2e5)
MAX_BACKOFF_WINDOW = 2**20
MAX_NAME = 200  # characters of a name
MAX_TEXT = 10_000  # characters of a description

Real = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_ABS, le=MAX_ABS)]
Int = Annotated[int, Field(strict=True, ge=-MAX_INT, le=MAX_INT)]
PosFloat = Annotated[Real, Field(gt=0)]
NonNegFloat = Annotated[Real, Field(ge=0)]
Prob = Annotated[Real, Field(ge=0, le=1)]
Db = Annotated[Real, Field(ge=-MAX_DB, le=MAX_DB)]
NonNegDb = Annotated[Db, Field(ge=0)]
PosInt = Annotated[Int, Field(ge=1)]
NonNegInt = Annotated[Int, Field(ge=0)]
Seed = NonNegInt  # numpy.random.default_rng takes non-negative seeds
Exponent = Annotated[Real, Field(gt=0, le=10)]  # path-loss exponents
Point = tuple[Real, Real]
Flag = StrictBool  # true / false only, not 0 / 1
Name = Annotated[str, Field(max_length=MAX_NAME)]
Text = Annotated[str, Field(max_length=MAX_TEXT)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


# --------------------------------------------------------------------------- layers
class Layers(_Section):
    """Layer heights and expected speeds, ground first (layer index n = 0, 1, 2)."""

    heights_m: Annotated[tuple[Real, ...], Field(max_length=MAX_LAYERS)] = (0.0, 100.0, 200.0)
    speeds_mps: Annotated[tuple[PosFloat, ...], Field(max_length=MAX_LAYERS)] = (30.0, 45.0, 60.0)

    @model_validator(mode="after")
    def _check(self) -> Layers:
        h, v = self.heights_m, self.speeds_mps
        if len(h) < 2:
            raise ValueError("heights_m: need at least two layers")
        if len(h) != len(v):
            raise ValueError(f"speeds_mps: {len(v)} speeds for {len(h)} layers")
        if h[0] != 0.0:
            raise ValueError("heights_m: the first layer is the ground, height 0")
        spacing = h[1] - h[0]
        if spacing <= 0 or any(abs(h[n] - n * spacing) > 1e-9 for n in range(len(h))):
            raise ValueError("heights_m: layers must be equally spaced, h_n = n*H (paper C3)")
        if any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError("speeds_mps: expected speeds must increase with layer (paper C4)")
        return self

    @property
    def spacing_m(self) -> float:
        """H, the vertical distance between adjacent layers."""
        return self.heights_m[1] - self.heights_m[0]


class Airspace(_Section):
    x_min_m: Real = 0.0
    x_max_m: Real = 2000.0

    @model_validator(mode="after")
    def _check(self) -> Airspace:
        if self.x_max_m <= self.x_min_m:
            raise ValueError("x_max_m: must be greater than x_min_m")
        return self


class BaseStation(_Section):
    position_m: Point = (0.0, 0.0)


# ------------------------------------------------------------------------------ RIS
PhaseScheme = Literal["continuous", "discrete", "fixed", "optimal-discrete"]


class Ris(_Section):
    """RIS panel: L elements on a sqrt(L) x sqrt(L) panel (docs/assumptions.md A5)."""

    n_elements: Annotated[PosInt, Field(le=MAX_RIS_ELEMENTS)] = 4096
    wavelength_m: PosFloat = SPEED_OF_LIGHT_MPS / 28e9
    spacing_m: PosFloat | None = None  # None: lambda/2, as the paper substitutes
    mounting: Literal["airborne", "stationary"] = "airborne"
    stationary_position_m: Point | None = None
    phase_scheme: PhaseScheme = "discrete"
    resolution_xi: PosFloat = 1.0 / 3.0  # discrete phases are multiples of xi*pi

    @model_validator(mode="after")
    def _check(self) -> Ris:
        root = math.isqrt(self.n_elements)
        if root * root != self.n_elements:
            raise ValueError(f"n_elements: {self.n_elements} is not a perfect square")
        if self.mounting == "stationary" and self.stationary_position_m is None:
            raise ValueError("stationary_position_m: required when mounting = 'stationary'")
        if self.resolution_xi > 2.0:
            raise ValueError("resolution_xi: a resolution above 2*pi has a single level")
        spacing = self.wavelength_m / 2 if self.spacing_m is None else self.spacing_m
        levels = 4 * (2 * spacing / self.wavelength_m) / self.resolution_xi
        if levels > MAX_PHASE_LEVELS:
            raise ValueError(
                f"resolution_xi: {levels:.3g} phase-lattice levels across the steering range "
                f"(4 (2 d/lambda) / xi), above the limit of {MAX_PHASE_LEVELS} (docs/limits.md)")
        return self

    @property
    def resolution_rad(self) -> float:
        return self.resolution_xi * math.pi


class Channel(_Section):
    beta_db: Db = -30.0
    alpha_bs_ris: Exponent = 2.0  # BS -> RIS carrier i (low layer)
    alpha_bs_direct: Exponent = 2.5  # BS -> high-layer aircraft k
    alpha_ris_ac: Exponent = 2.2  # RIS -> aircraft k
    tx_power_dbm: Db = 30.0
    noise_psd_dbm_hz: Db = -169.0
    bandwidth_hz: PosFloat = 5e6
    direct_link_extra_loss_db: NonNegDb = 0.0
    min_distance_m: PosFloat = 1.0


class Interference(_Section):
    position_m: Point = (800.0, 100.0)
    power_dbm: Db = 1.0


# ------------------------------------------------------------------ safety, motion
class Safety(_Section):
    """Car-following separation d_safe = (B-b)/(2Bb) v^2 + v (t1+t2) (docs/assumptions.md A15)."""

    leader_decel_mps2: PosFloat = 4.0  # B
    follower_decel_mps2: PosFloat = 3.5  # b
    detect_delay_s: NonNegFloat = 0.3  # t1
    react_delay_s: NonNegFloat = 0.5  # t2
    c_vert_s: PosFloat = 1.0
    # Floor of the vertical requirement of the 3-D conflict rule [m] (docs/assumptions.md,
    # "3-D separation"): two aircraft closer than d_safe horizontally are in conflict when
    # their height difference is below max(vertical_min_m, c_vert ||v|| cos gamma).
    vertical_min_m: PosFloat = 30.0

    @model_validator(mode="after")
    def _check(self) -> Safety:
        if self.leader_decel_mps2 < self.follower_decel_mps2:
            raise ValueError(
                "follower_decel_mps2: b must not exceed B, else d_safe's braking term is negative"
            )
        return self


class Dynamics(_Section):
    a_max_mps2: PosFloat = 5.0
    v_max_mps: PosFloat = 70.0


class Cpf(_Section):
    """Composite potential field weights w1..w5 (attr, stab, repu, layer, goal)."""

    # w_goal: docs/simulator.md (former 1e-3: too weak to move anyone). w_attr: 0.02 from
    # the sweep in docs/reproduce.md (benchmarks/cpf_defaults_sweep.py): layer-mean speed
    # within 3 % of the layer's expected speed, gaps still closing, conflicts still occur in
    # denser traffic. The former 0.5 made followers chase the gap at up to +15 % speed.
    w_attr: NonNegFloat = 0.02
    w_stab: NonNegFloat = 1.0
    w_repu: NonNegFloat = 1e6
    w_layer: NonNegFloat = 1e-1
    w_goal: NonNegFloat = 0.1
    consensus_gain: NonNegFloat = 0.1
    consensus_range_m: PosFloat = 300.0
    horizon_steps: Annotated[PosInt, Field(le=MAX_HORIZON_STEPS)] = 10
    # CPF as a receding-horizon QP (formulations/cpf_qp.py, docs/cpf-qp.md):
    # l1 exact-penalty weight on the separation slack [cost per m per step]; it must
    # exceed the separation constraint's multiplier for the slack to be zero whenever
    # separation is attainable, and it replaces w_repu (the repulsive field is a
    # constraint in the QP).
    qp_slack_penalty: PosFloat = 1e3
    # Inner polyhedral approximation of the disc ||a|| <= a_max: "box" (|a_x|, |a_y| <=
    # a_max/sqrt2, 64 % of the disc's area) or "octagon" (inscribed regular octagon, 90 %).
    qp_accel_set: Literal["box", "octagon"] = "octagon"
    # Goal field along the whole horizon ("horizon", the paper's field at every step)
    # or at the last step only ("terminal").
    qp_goal: Literal["horizon", "terminal"] = "horizon"
    # Acceleration effort weight [1/(m/s^2)^2 per step]; 0 = the paper (no such field).
    qp_w_accel: NonNegFloat = 0.0
    # Comfort (docs/planning.md): weight on the change of acceleration between steps,
    # ||a_k - a_{k-1}||^2 [1/(m/s^2)^2 per step] with a_{-1} the acceleration applied at
    # the previous step; 0 = the paper.
    qp_w_daccel: NonNegFloat = 2.0
    # Gradient policy: rate limit on the change of the in-layer acceleration [m/s^3]
    # (|a_k - a_{k-1}| <= jerk_max dt), lifted while the repulsive field acts; None = off.
    jerk_max_mps3: PosFloat | None = 2.0


class Planning(_Section):
    """The large time scale: P4's feasible set and how its goals reach the policies
    (docs/planning.md)."""

    # "dynamics": positions the double integrator reaches over horizon_s from the
    # current velocity with the QP's acceleration set, the speed bounds and the layer
    # height; "paper": the paper's C1 ball (||s' - s|| <= v_max T), forward of x_now.
    reach: Literal["dynamics", "paper"] = "dynamics"
    # P4 horizon [s]; the goal is due at its end. None: one slot, chi * dt_s.
    horizon_s: PosFloat | None = 2.0
    # Acceleration P4 may plan with [m/s^2] (a comfort budget inside the QP's set);
    # None: the whole set. The reachable set for the "goal in reach" check is the whole set.
    accel_mps2: PosFloat | None = 0.5
    # "reference": a goal is a position with a due time, tracked as a reference in time;
    # "fixed": the paper's fixed-point goal field ||s - s_goal||^2.
    goal: Literal["reference", "fixed"] = "reference"
    # Gradient policy: time constant of the critically damped reference tracking [s].
    track_time_s: PosFloat = 0.5
    # QP policy: weight of the reference-tracking goal term (cpf.w_goal is the paper's
    # fixed-point field; a reference is a plan to fly, weighted above the gap chase).
    qp_w_track: NonNegFloat = 10.0
    # P4's goals keep each aircraft out of its same-layer neighbours' d_safe at the due
    # time (the box cut to the separation-admissible interval); false: the paper's P4,
    # which ignores separation (docs/planning.md, "Goals respect separation").
    goal_separation: Flag = True


class Time(_Section):
    dt_s: PosFloat = 0.1
    chi: PosInt = 5
    duration_s: PosFloat = 30.0

    @model_validator(mode="after")
    def _check(self) -> Time:
        steps = self.duration_s / self.dt_s
        if steps > MAX_STEPS:
            raise ValueError(f"duration_s: {steps:.3g} steps of dt_s, above the limit of "
                             f"{MAX_STEPS:,} steps (docs/limits.md)")
        return self

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))


class LayerSwitching(_Section):
    enabled: Flag = True
    p_ls: Prob = 0.4
    # Switching policy (docs/simulator.md, "Switching policies"): "paper-text" (Alg. 3, the
    # prose's p_ls one side / 2 p_ls both sides, docs/assumptions.md A19), "paper-listing"
    # (Alg. 3 as printed, the two swapped), "gap-checked" (paper-text, but only into a
    # landing gap >= d_safe predicted at arrival, request aborted if it closes),
    # "assignment" (a MILP per decision step, A24).
    policy: Literal["paper-text", "paper-listing", "gap-checked", "assignment"] = "paper-text"
    backoff_window_initial: Annotated[PosInt, Field(le=MAX_BACKOFF_WINDOW)] = 4
    backoff_window_cap: Annotated[PosInt, Field(le=MAX_BACKOFF_WINDOW)] = 32
    # Simulator choices (docs/simulator.md, layer switching):
    min_target_layer: NonNegInt = 1  # the ground (0) is not a cruise layer
    density_window_m: PosFloat = 500.0  # local traffic density window (+/-) for the target
    competition_range_m: PosFloat = 1000.0  # requests farther apart do not compete
    # assignment policy: weight of one manoeuvre [s of conflict time], prediction horizon
    # [s], HiGHS time limit per decision [s] (then Alg. 3 decides, an event says so)
    assignment_switch_cost_s: NonNegFloat = 0.5
    assignment_horizon_s: Annotated[PosFloat, Field(le=60.0)] = 10.0
    assignment_time_limit_s: Annotated[PosFloat, Field(le=10.0)] = 0.05
    # delays [s] of the assignment's deferred options (docs/simulator.md): the same
    # switches started later, never started themselves; () = decide about now only
    assignment_defer_s: Annotated[tuple[PosFloat, ...], Field(max_length=4)] = (1.0,)

    @model_validator(mode="after")
    def _check(self) -> LayerSwitching:
        if self.backoff_window_initial > self.backoff_window_cap:
            raise ValueError("backoff_window_initial: exceeds backoff_window_cap")
        # each delay is a CPF flight of the whole fleet per decision: within the horizon
        if any(d > self.assignment_horizon_s for d in self.assignment_defer_s):
            raise ValueError("assignment_defer_s: a delay exceeds assignment_horizon_s")
        return self


# -------------------------------------------------------------------------- aircraft
class AircraftSpec(_Section):
    x_m: Real
    layer: NonNegInt
    speed_mps: PosFloat | None = None  # None: the layer's expected speed


class AircraftGenerator(_Section):
    n_per_layer: Annotated[NonNegInt, Field(le=MAX_AIRCRAFT)] = 5
    layers: Annotated[tuple[NonNegInt, ...], Field(max_length=MAX_LAYERS)] = (1, 2)
    x0_m: Real = 50.0
    spacing_m: PosFloat = 150.0
    # 15 m (was 20): initial gaps >= 150 - 2*15 = 120 m > d_safe(60 m/s) = 112 m, so no
    # generator seed starts in conflict (with 20 m some seeds did; docs/reproduce.md).
    jitter_m: NonNegFloat = 15.0
    # None: the run's seed (``uamopt simulate --seed``) draws the jitter; a number pins it
    seed: Seed | None = None
    # "spaced": x0_m + k spacing_m + jitter (conflict-free for the defaults); "uniform":
    # n_per_layer positions per layer drawn uniformly in range_m (the paper's Fig. 13
    # placement, which starts in conflict when the layer is crowded).
    placement: Literal["spaced", "uniform"] = "spaced"
    range_m: Point = (0.0, 2000.0)


class Aircraft(_Section):
    """Either an explicit ``list`` of aircraft or a ``generator``."""

    list: Annotated[tuple[AircraftSpec, ...], Field(max_length=MAX_AIRCRAFT)] | None = None
    generator: AircraftGenerator | None = None
    # False (default): a start with two aircraft in conflict is an input error; True: the
    # simulation opens with those conflicts (overcrowded layers, paper Fig. 13).
    allow_start_in_conflict: Flag = False

    @model_validator(mode="after")
    def _check(self) -> Aircraft:
        if (self.list is None) == (self.generator is None):
            raise ValueError("give exactly one of 'list' or 'generator'")
        if self.list is not None and len(self.list) == 0:
            raise ValueError("list: no aircraft")
        return self


# ---------------------------------------------------------------- network calculus
class Netcalc(_Section):
    """Dual-plane delay analysis (Sec. III-B). Units: Mb, Mb/s, s (docs/assumptions.md A12).

    ``loads_mbps`` are offered loads [Mb/s] (``loads_mb``, its name in 0.1, is read
    as the same field): packets of ``packet_size_mb``
    arrive as a Poisson process of rate ``load / packet_size_mb`` per second.
    ``split_step_s`` is the lattice on which the infimum over delay splits
    t1 + t2 + ... = t is taken; ``None`` means the gcd of the TTLs (then the grid
    infimum equals the continuous one, because each retry CCDF is a step function
    of its TTL). ``union_horizon_s`` is how far back the union bound over the
    backlog interval is summed term by term before a Chernoff tail takes over.
    """

    service_model: Literal["corrected", "paper"] = "corrected"
    rate_omni_mbps: PosFloat = 20.0
    rate_control_mbps: PosFloat = 20.0  # RTS / CTS / RTR
    control_message_mb: PosFloat = 3.0
    rate_direct_mbps: PosFloat = 40.0
    rate_bs_ris_mbps: PosFloat = 100.0
    rate_ris_ac_mbps: PosFloat = 80.0
    zeta: NonNegFloat = 0.1
    success_probability: Annotated[Real, Field(gt=0, le=1)] = 0.9
    ttl_rts_s: PosFloat = 0.05
    ttl_cts_s: PosFloat = 0.05
    ttl_rtr_s: PosFloat = 0.05
    packet_size_mb: PosFloat = 1.0
    loads_mbps: Annotated[tuple[PosFloat, ...], Field(max_length=MAX_GRID_POINTS)] = tuple(float(x) for x in range(1, 61))
    delay_target_s: PosFloat = 1.5
    delay_grid_s: Annotated[tuple[NonNegFloat, ...], Field(max_length=MAX_GRID_POINTS)] = tuple(round(0.05 * k, 10) for k in range(0, 101))
    split_step_s: PosFloat | None = None
    union_horizon_s: PosFloat = 60.0

    @model_validator(mode="before")
    @classmethod
    def _old_names(cls, data: Any) -> Any:
        """``loads_mb`` (a rate named like a data amount) is the old name of ``loads_mbps``."""
        if isinstance(data, dict) and "loads_mb" in data:
            if "loads_mbps" in data:
                raise ValueError("loads_mb: the old name of loads_mbps; give only loads_mbps")
            data = {("loads_mbps" if k == "loads_mb" else k): v for k, v in data.items()}
        return data

    @model_validator(mode="after")
    def _check(self) -> Netcalc:
        if len(self.loads_mbps) == 0:
            raise ValueError("loads_mbps: the load grid is empty")
        if len(self.delay_grid_s) < 2:
            raise ValueError("delay_grid_s: need at least two delays")
        if any(b <= a for a, b in zip(self.delay_grid_s, self.delay_grid_s[1:], strict=False)):
            raise ValueError("delay_grid_s: must be strictly increasing")
        if self.split_step_s is not None and self.split_step_s > self.delay_grid_s[-1]:
            raise ValueError("split_step_s: larger than the delay grid")
        if self.delay_target_s > self.delay_grid_s[-1]:
            raise ValueError("delay_target_s: beyond the end of delay_grid_s")
        from uamopt.physics.netcalc import split_step  # the step the analysis will use

        step = split_step(self)
        points = self.delay_grid_s[-1] / step
        if points > MAX_GRID_POINTS:
            raise ValueError(
                f"split_step_s: {points:.3g} delay-lattice points up to delay_grid_s[-1], "
                f"above the limit of {MAX_GRID_POINTS:,} (docs/limits.md)")
        # The union bound tabulates (delay lattice) x (backlog terms up to the horizon).
        cells = points * self.union_horizon_s / step
        if cells > MAX_NETCALC_CELLS:
            raise ValueError(
                f"union_horizon_s: {cells:.3g} cells (delay lattice x backlog terms), above "
                f"the limit of {MAX_NETCALC_CELLS:,} (docs/limits.md)")
        return self


# -------------------------------------------------------------------------- scenario
#: The families with an optimisation model (one module each in uamopt.formulations):
#: the one list every other part derives from.
OptimisationFamily = Literal["p1", "p2", "p3", "p4", "cpf_qp"]
OPTIMISATION_FAMILIES: tuple[str, ...] = get_args(OptimisationFamily)
Family = Literal["scenario", OptimisationFamily, "netcalc"]


class Scenario(_Section):
    """A whole instance. Defaults are the ``paper`` preset."""

    schema_: Literal["uamopt.problem/1"] = Field(SCHEMA, alias="schema")
    name: Name = "paper"
    family: Family = "scenario"
    preset: Literal["paper"] = "paper"
    description: Text = ""
    layers: Layers = Layers()
    airspace: Airspace = Airspace()
    base_station: BaseStation = BaseStation()
    ris: Ris = Ris()
    channel: Channel = Channel()
    interference: Interference | None = None
    safety: Safety = Safety()
    dynamics: Dynamics = Dynamics()
    cpf: Cpf = Cpf()
    time: Time = Time()
    planning: Planning = Planning()
    layer_switching: LayerSwitching = LayerSwitching()
    aircraft: Aircraft = Aircraft(generator=AircraftGenerator())
    netcalc: Netcalc = Netcalc()
    # Family-specific parameters (P1-P4, CPF-QP instances) are validated by their
    # formulation module; the schema only requires a table.
    problem: dict[str, Any] = Field(default_factory=dict)

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    @model_validator(mode="after")
    def _cross(self) -> Scenario:
        n_layers = len(self.layers.heights_m)
        fleet, gen = self.aircraft.list, self.aircraft.generator
        # Aircraft's own validator has required exactly one of list / generator
        n_aircraft = (len(fleet) if fleet is not None else
                      gen.n_per_layer * len(gen.layers) if gen is not None else 0)
        if n_aircraft > MAX_AIRCRAFT:
            raise ValueError(f"aircraft: {n_aircraft:,} aircraft, above the limit of "
                             f"{MAX_AIRCRAFT:,} (docs/limits.md)")
        if n_aircraft * self.time.n_steps > MAX_AIRCRAFT_STEPS:
            raise ValueError(
                f"time.duration_s: {n_aircraft:,} aircraft x {self.time.n_steps:,} steps, "
                f"above the limit of {MAX_AIRCRAFT_STEPS:,} aircraft-steps (docs/limits.md)")
        if self.dynamics.v_max_mps < max(self.layers.speeds_mps):
            raise ValueError("dynamics.v_max_mps: below the top layer's expected speed")
        lo, hi = self.airspace.x_min_m, self.airspace.x_max_m
        if self.safety.vertical_min_m >= self.layers.spacing_m:
            raise ValueError("safety.vertical_min_m: must be below the layer spacing, else "
                             "level flight in adjacent layers is a conflict")
        if self.ris.mounting == "stationary":
            x, h = self.ris.stationary_position_m  # type: ignore[misc]
            if not lo <= x <= hi:
                raise ValueError("ris.stationary_position_m: outside the airspace")
        if self.aircraft.list is not None:
            seen: dict[tuple[float, int], int] = {}
            for k, a in enumerate(self.aircraft.list):
                where = f"aircraft.list.{k}"
                if a.layer >= n_layers:
                    raise ValueError(f"{where}.layer: {a.layer} but only {n_layers} layers")
                if not lo <= a.x_m <= hi:
                    raise ValueError(f"{where}.x_m: {a.x_m} outside airspace [{lo}, {hi}]")
                if a.speed_mps is not None and a.speed_mps > self.dynamics.v_max_mps:
                    raise ValueError(f"{where}.speed_mps: exceeds dynamics.v_max_mps")
                key = (a.x_m, a.layer)
                if key in seen:
                    raise ValueError(
                        f"{where}: same position as aircraft.list.{seen[key]} "
                        f"(x = {a.x_m} m, layer {a.layer})"
                    )
                seen[key] = k
        else:
            g = self.aircraft.generator
            assert g is not None
            for n in g.layers:
                if not 0 <= n < n_layers:
                    raise ValueError(f"aircraft.generator.layers: no layer {n}")
            if len(set(g.layers)) != len(g.layers):
                raise ValueError("aircraft.generator.layers: a layer is listed twice")
            if g.placement == "uniform":
                r_lo, r_hi = g.range_m
                if not lo <= r_lo < r_hi <= hi:
                    raise ValueError(f"aircraft.generator.range_m: [{r_lo}, {r_hi}] must be an "
                                     f"increasing range inside the airspace [{lo}, {hi}]")
            else:
                if g.jitter_m >= g.spacing_m / 2:
                    raise ValueError("aircraft.generator.jitter_m: must be below spacing_m/2")
                last = g.x0_m + (g.n_per_layer - 1) * g.spacing_m + g.jitter_m
                if g.n_per_layer and (g.x0_m - g.jitter_m < lo or last > hi):
                    raise ValueError("aircraft.generator: aircraft would start outside the airspace")
        return self

    # ---------------------------------------------------------------- helpers
    def initial_aircraft(self, seed: int | None = None) -> tuple[Any, Any, Any]:
        """Initial (x_m[N], layer[N] int, speed_mps[N]) of every aircraft.

        The generator draws its jitter (``placement = "spaced"``) or the positions
        (``"uniform"``, sorted per layer) from ``numpy.random.default_rng(s)`` with ``s`` its
        own ``seed`` when the file pins one, else the run's ``seed`` (0 when not given).
        """
        import numpy as np

        speeds = np.asarray(self.layers.speeds_mps)
        if self.aircraft.list is not None:
            x = np.array([a.x_m for a in self.aircraft.list], dtype=float)
            layer = np.array([a.layer for a in self.aircraft.list], dtype=int)
            v = np.array(
                [a.speed_mps if a.speed_mps is not None else speeds[a.layer]
                 for a in self.aircraft.list], dtype=float)
            return x, layer, v
        g = self.aircraft.generator
        assert g is not None
        rng = np.random.default_rng(g.seed if g.seed is not None else (seed or 0))
        base = g.x0_m + g.spacing_m * np.arange(g.n_per_layer)
        xs, ls = [], []
        for n in g.layers:
            if g.placement == "uniform":
                xs.append(np.sort(rng.uniform(g.range_m[0], g.range_m[1], g.n_per_layer)))
            else:
                xs.append(base + rng.uniform(-g.jitter_m, g.jitter_m, g.n_per_layer))
            ls.append(np.full(g.n_per_layer, n, dtype=int))
        x = np.concatenate(xs) if xs else np.zeros(0)
        x = np.clip(x, self.airspace.x_min_m, self.airspace.x_max_m)
        layer = np.concatenate(ls) if ls else np.zeros(0, dtype=int)
        return x, layer, speeds[layer].astype(float)


def paper_literal_loop(sc: Scenario) -> Scenario:
    """The paper's loop, literally: P4 over one slot on the C1 ball without separation
    bounds, the goal a fixed point, no comfort terms (``uamopt reproduce --loop paper``,
    docs/planning.md)."""
    return sc.model_copy(update={
        "planning": sc.planning.model_copy(update={"reach": "paper", "horizon_s": None,
                                                   "accel_mps2": None, "goal": "fixed",
                                                   "goal_separation": False}),
        "cpf": sc.cpf.model_copy(update={"qp_w_daccel": 0.0, "jerk_max_mps3": None}),
    })


def default() -> Scenario:
    """The built-in default scenario: the ``paper`` preset."""
    return Scenario()


def from_mapping(data: dict[str, Any], *, source: str = "<mapping>") -> Scenario:
    """Validate a mapping (already parsed TOML) into a frozen Scenario."""
    require_schema(data, SCHEMA, source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise input_error(exc, source) from None


_ADAPTERS: dict[Any, TypeAdapter[Any]] = {}


def check(kind: Any, value: Any, field: str, file: str | None = None) -> Any:
    """``value`` validated as ``kind`` (one of the aliases above, e.g. :data:`Real`), for
    tables the schema leaves open (a family's ``[problem]`` table): the same rules as
    every schema field, or an :class:`InputError` naming ``field``."""
    adapter = _ADAPTERS.get(kind)
    if adapter is None:
        adapter = _ADAPTERS[kind] = TypeAdapter(kind)
    try:
        return adapter.validate_python(value)
    except ValidationError as exc:
        err = exc.errors()[0]
        sub = field_path(err["loc"])
        raise InputError(f"{err['msg'].removeprefix('Value error, ')}, got {shown(err.get('input'))}",
                         file=file, field=f"{field}.{sub}" if sub else field) from None


#: The repository's problems/, shipped inside the package (a symlink in the source tree,
#: real files in a wheel), so instances resolve by name in any install.
SHIPPED_PROBLEMS = Path(__file__).resolve().parent / "data" / "problems"


def shipped() -> list[str]:
    """Names of the shipped instance files, e.g. ``"p4/airborne-pi3"`` (``problems/`` paths
    without ``.toml``; study and suite files, which are not instances, left out)."""
    return sorted(p.relative_to(SHIPPED_PROBLEMS).with_suffix("").as_posix()
                  for p in SHIPPED_PROBLEMS.rglob("*.toml")
                  if p.parent.name not in ("studies", "suites"))


def resolve(path: str | Path) -> Path:
    """The file for an instance argument: an existing path as given, else a shipped
    instance by name (``"p4/airborne-pi3"``, with or without ``.toml``, or with a leading
    ``problems/``). Anything else is returned unchanged (reading it reports no such file).
    """
    p = Path(path)
    if p.exists():
        return p
    name = p.as_posix().removeprefix("problems/").removesuffix(".toml")
    if name and not p.is_absolute() and ".." not in Path(name).parts:
        cand = SHIPPED_PROBLEMS / f"{name}.toml"
        if cand.is_file():
            return cand
    return p


def load(path: str | Path) -> Scenario:
    """Load and validate one instance: a TOML file, or a shipped instance by name
    (:func:`resolve`, :func:`shipped`)."""
    p = resolve(path)
    if not p.exists():
        raise InputError("no such file, nor a shipped instance name (e.g. p4/airborne-pi3; "
                         "uamopt.scenario.shipped() lists them)", file=str(p))
    return from_mapping(read_toml(p), source=str(p))


def json_schema() -> dict[str, Any]:
    """JSON Schema of the instance files."""
    return Scenario.model_json_schema(by_alias=True)
