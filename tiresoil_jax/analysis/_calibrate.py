"""Inverse soil calibration: fit soil parameters to measured ground rolls (optax).

The loss is the weighted mean squared relative error of the predicted ground
rolls, minimised by Levenberg-Marquardt with a trust bound (default) or L-BFGS
(``optax.scale_by_lbfgs``, Armijo line search) in a transformed space that keeps
every parameter physical (log for positive ones, a scaled logit for the bounded
ones: the Bekker exponent n in (0, 2), Poisson's ratio in (0, 0.5)). Model A
(Bekker) rolls come from the Bekker gear forces; Model B (viscoelastic) rolls
from force tables rebuilt from the trial soil at
every step, on one grid fixed by the runs, so the loss is a smooth function of
E, G, eta2 with IFT gradients through every contact solve. At the optimum the
Gauss-Newton approximation J^T W J of the Hessian gives standard errors, and a
near-singular J^T W J is reported as non-identifiability instead of a confident
number. I/O (CSV/Parquet, JSON, PNG) lives in the small functions at the end.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import json
import math
import pathlib
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.fit import lbfgs, levenberg_marquardt
from .._core.pytree import padded_batch, replace
from .._core.status import status_message
from .._core.validate import Range, as_float, check_choice, check_eager, check_int_option
from ..model_a._params import BekkerSoil
from ..model_a._presets import bekker_soil
from ..model_b._layer import VISCOELASTIC_SOILS, ViscoelasticSoil, viscoelastic_soil
from ..model_b._soiltable import aircraft_spring_tires, gear_grid, gear_tables, gear_tables_on_grid
from ..vehicle._aircraft import Aircraft, aircraft_provenance, bundled_aircraft_names, load_aircraft
from ..vehicle._atmosphere import ground_speed_kt
from ..vehicle._cases import CONDITION_RULES
from ..vehicle._groundroll import either_ground_roll, landing_ground_roll, takeoff_ground_roll

REQUIRED_COLUMNS = (
    "operation",
    "aircraft",
    "gross_weight_lb",
    "altitude_ft",
    "speed_kt",
    "inflation_psi",
    "ground_roll_ft",
)
#: ``speed_kt_eas`` (equivalent airspeed, the sweep's speed column) may replace ``speed_kt`` (the
#: true airspeed at lift-off or touchdown, which is the ground speed: the runs have no wind).
OPTIONAL_COLUMNS = ("weight", "soil_model", "speed_kt_eas")
_POSITIVE_COLUMNS = ("gross_weight_lb", "speed_kt", "inflation_psi", "ground_roll_ft")

#: Parameters a Model A fit may take, with their transform to an unbounded u.
BEKKER_PARAMETERS = {
    "k_phi": "log",  # [lb/in^(n+2)]
    "k_c": "log",  # [lb/in^(n+1)]
    "n": "logit2",  # in (0, 2)
    "density_slug_ft3": "log",
}
#: Parameters a Model B fit may take. eta2 = E / m is the Kelvin dashpot [psi s]; the fit moves
#: E, E2, eta2 (not m) independently, and the ones not fitted keep the initial soil's values.
VISCOELASTIC_PARAMETERS = {
    "E_psi": "log",
    "E2_psi": "log",
    "G_psi": "log",
    "eta2_psi_s": "log",
    "density_lb_s2_in4": "log",
    "damping": "log",
    "thickness_in": "log",
    "nu": "logit_half",  # in (0, 0.5)
}
SOIL_MODELS = {"bekker": BEKKER_PARAMETERS, "viscoelastic": VISCOELASTIC_PARAMETERS}
_DEFAULT_INITIAL = {"bekker": "paper_sand", "viscoelastic": "ci160"}
_DEFAULT_PARAMS = {"bekker": ("k_phi",), "viscoelastic": ("E_psi", "G_psi")}
#: J^T W J (columns scaled to unit norm) with a condition number above this is "not identifiable".
IDENTIFIABILITY_CONDITION = 1e8
#: A parameter whose standard error exceeds this fraction of its value is "not identifiable".
IDENTIFIABILITY_RELATIVE_ERROR = 0.5
#: Two parameters whose estimates correlate beyond this (in magnitude) are reported as correlated.
IDENTIFIABILITY_CORRELATION = 0.99
#: The largest change of a transformed parameter in one Levenberg-Marquardt step, and in L-BFGS's first
#: (log: a factor e^0.5).
TRUST_STEP = 0.5
#: The fitters of ``calibrate(method=...)`` (``_core/fit.py``).
FIT_METHODS = ("levenberg-marquardt", "lbfgs")


class MeasurementError(ValueError):
    """A measurements table that cannot be used, with the row and column named."""


def load_measurements(source):
    """Read and validate a measurements table (CSV or Parquet path, or a DataFrame) -> DataFrame.

    One row per flight-test run; columns ``REQUIRED_COLUMNS`` plus optional
    ``weight`` (relative weight of the run in the fit, default 1) and
    ``soil_model``. ``speed_kt`` is the true airspeed at lift-off (takeoff) or
    touchdown (landing), which is the ground speed (the runs have no wind column);
    ``speed_kt_eas``, the equivalent airspeed as a sweep writes it, may be given
    instead (converted at the row's altitude, ISA). Raises ``MeasurementError`` naming the row and column of the
    first bad value.
    """
    import pandas as pd

    if isinstance(source, pd.DataFrame):
        frame, name = source.copy(), "measurements"
    else:
        path = pathlib.Path(source)
        if not path.is_file():
            raise MeasurementError(f"measurements file {str(path)!r} does not exist")
        frame = pd.read_parquet(path) if path.suffix in (".parquet", ".pq") else pd.read_csv(path)
        name = path.name
    if "speed_kt_eas" in frame.columns and "speed_kt" in frame.columns:
        raise MeasurementError(
            f"{name}: both speed_kt (true airspeed) and speed_kt_eas (equivalent airspeed); give one"
        )
    eas = "speed_kt_eas" in frame.columns
    if eas:
        frame = frame.rename(columns={"speed_kt_eas": "speed_kt"})
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise MeasurementError(f"{name}: missing column(s) {missing}; required: {list(REQUIRED_COLUMNS)}")
    unknown = [c for c in frame.columns if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise MeasurementError(
            f"{name}: unknown column(s) {unknown}; allowed: {list(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)}"
        )
    if len(frame) == 0:
        raise MeasurementError(f"{name}: no rows")
    if "weight" not in frame.columns:
        frame["weight"] = 1.0
    frame = frame.reset_index(drop=True)

    def bad(row, column, value, allowed):
        if eas and column == "speed_kt":
            column = "speed_kt_eas"
        return MeasurementError(
            f"{name}: row {row} (data line {row + 2}), column {column!r}: {value!r} {allowed}"
        )

    for column in ("gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi", "ground_roll_ft", "weight"):
        values = pd.to_numeric(frame[column], errors="coerce")
        for row in np.flatnonzero(~np.isfinite(values.to_numpy(dtype=float))):
            raise bad(int(row), column, frame[column][row], "is not a finite number")
        frame[column] = values.astype(float)
        low = (
            frame[column] <= 0
            if column in _POSITIVE_COLUMNS
            else frame[column] < 0
            if column == "weight"
            else None
        )
        if low is not None and low.any():
            row = int(np.flatnonzero(low.to_numpy())[0])
            allowed = "must be >= 0" if column == "weight" else "must be > 0"
            raise bad(row, column, float(frame[column][row]), allowed)
    altitude_rule = CONDITION_RULES["altitude_ft"].allowed  # the ground rolls' own bound (ISA troposphere)
    outside = ~altitude_rule.ok(frame["altitude_ft"].to_numpy())
    if outside.any():
        row = int(np.flatnonzero(outside)[0])
        raise bad(row, "altitude_ft", float(frame["altitude_ft"][row]), f"is outside {altitude_rule} ft")
    for row, op in enumerate(frame["operation"]):
        if op not in ("takeoff", "landing"):
            raise bad(row, "operation", op, "must be 'takeoff' or 'landing'")
    names = set(bundled_aircraft_names())
    for row, ac in enumerate(frame["aircraft"]):
        if not isinstance(ac, str) or (ac not in names and not pathlib.Path(ac).is_file()):
            raise bad(
                row, "aircraft", ac, f"is neither a bundled aircraft {sorted(names)} nor an existing file"
            )
    if "soil_model" in frame.columns:
        for row, model in enumerate(frame["soil_model"]):
            if isinstance(model, str) and model not in ("bekker", "viscoelastic"):
                raise bad(row, "soil_model", model, "must be 'bekker' or 'viscoelastic'")
    if float(frame["weight"].sum()) <= 0:
        raise MeasurementError(f"{name}: column 'weight' sums to zero: nothing to fit")
    if eas:  # the ground rolls take the true airspeed: V = V_eas / sqrt(sigma), ISA
        frame["speed_kt"] = np.asarray(
            ground_speed_kt(
                jnp.asarray(frame["speed_kt"].to_numpy()), jnp.asarray(frame["altitude_ft"].to_numpy())
            )
        )
    return frame


def synthetic_measurements(
    soil: BekkerSoil | ViscoelasticSoil,
    count: int = 20,
    *,
    seed: int = 0,
    noise: float = 0.0,
    aircraft: str = "c130e_reference",
    inflation_psi=None,
):
    """Synthetic flight tests on ``soil``: a measurements DataFrame computed with the toolkit.

    Every 4th run is a landing (touchdown 95-108 kt), the rest takeoffs
    (lift-off 80-100 kt); gross weight 105,000-140,000 lb, altitude 0-5000 ft,
    all uniform random from ``seed``; inflation uniform in 45-90 psi, or drawn
    from the values ``inflation_psi`` lists. ``noise`` is the relative standard
    deviation of Gaussian errors added to the ground rolls. A ``ViscoelasticSoil``
    (Model B) gets one set of force tables for all runs, on the grid
    ``calibrate`` builds for the same runs. Raises if a run has no ground roll
    on this soil (overloaded, or it cannot take off).
    """
    import pandas as pd

    rng = np.random.default_rng(seed)
    ac = load_aircraft(aircraft)
    op = np.where(np.arange(count) % 4 == 3, "landing", "takeoff")
    w = rng.uniform(105e3, 140e3, count)
    h = rng.uniform(0.0, 5000.0, count)
    v = np.where(op == "takeoff", rng.uniform(80.0, 100.0, count), rng.uniform(95.0, 108.0, count))
    p = (
        rng.uniform(45.0, 90.0, count)
        if inflation_psi is None
        else rng.choice(np.asarray(inflation_psi, dtype=float), count)
    )
    forces = (
        gear_tables(ac, soil, gross_weight_lb=w, inflation_psi=p)
        if isinstance(soil, ViscoelasticSoil)
        else soil
    )
    d = np.empty(count)
    for name, roll in _ROLLS.items():
        i = op == name
        d[i] = np.asarray(roll(ac, forces, w[i], h[i], v[i], p[i]).distance_ft)
    d = d * (1.0 + noise * rng.standard_normal(count))
    frame = pd.DataFrame(
        {
            "operation": op,
            "aircraft": aircraft,
            "gross_weight_lb": w,
            "altitude_ft": h,
            "speed_kt": v,
            "inflation_psi": p,
            "ground_roll_ft": d,
        }
    )
    frame["soil_model"] = "viscoelastic" if isinstance(soil, ViscoelasticSoil) else "bekker"
    return frame


_UPPER = {"logit2": 2.0, "logit_half": 0.5}  # the bounded transforms: p = upper * sigmoid(u)


def _forward(kind, u):
    if kind == "log":
        return jnp.exp(u)
    return _UPPER[kind] * jax.nn.sigmoid(u)


def _inverse(kind, p):
    if kind == "log":
        return math.log(p)
    return math.log(p / (_UPPER[kind] - p))


def _dforward(kind, u):
    """dp/du at u (numpy), for the delta-method standard errors."""
    if kind == "log":
        return np.exp(u)
    s = 1.0 / (1.0 + np.exp(-u))
    return _UPPER[kind] * s * (1.0 - s)


def _physical(u, params, kinds) -> dict:
    """{parameter: physical value} of the transformed vector u."""
    return {p: _forward(k, u[i]) for i, (p, k) in enumerate(zip(params, kinds))}


def _in_range(kind, value) -> bool:
    return value > 0 and (kind == "log" or value < _UPPER[kind])


def _get(soil, name):
    """A fit parameter's value in ``soil`` (eta2 = E / m is derived)."""
    if name == "eta2_psi_s":
        return soil.E_psi / soil.E_over_eta2_per_s
    return getattr(soil, name)


def _soil_with(soil0, values: dict):
    """``soil0`` with the fit parameters ``values``; for Model B eta2 is held unless fitted (m = E / eta2)."""
    if isinstance(soil0, BekkerSoil):
        return replace(soil0, **values)
    changes = {k: v for k, v in values.items() if k != "eta2_psi_s"}
    eta2 = values.get("eta2_psi_s", _get(soil0, "eta2_psi_s"))
    changes["E_over_eta2_per_s"] = changes.get("E_psi", soil0.E_psi) / eta2
    return replace(soil0, **changes)


def _initial_soil(soil_model: str, initial):
    if initial is None:
        initial = _DEFAULT_INITIAL[soil_model]
    kind = BekkerSoil if soil_model == "bekker" else ViscoelasticSoil
    if isinstance(initial, str):
        return bekker_soil(initial) if soil_model == "bekker" else viscoelastic_soil(initial)
    if not isinstance(initial, kind):
        names = "a bekker_soil name" if soil_model == "bekker" else f"one of {list(VISCOELASTIC_SOILS)}"
        raise TypeError(
            f"initial must be a {kind.__name__} or {names} for soil_model={soil_model!r}, "
            f"got {type(initial).__name__}"
        )
    return initial


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """Outcome of ``calibrate`` (physical units throughout)."""

    params: dict  #: fitted values
    std_errors: dict  #: Gauss-Newton standard errors (nan where J^T W J is singular, or no dof is left)
    correlation: np.ndarray  #: correlation matrix of the fitted parameters
    #: per parameter: False when J^T W J is near-singular in its direction, its standard error exceeds
    #: IDENTIFIABILITY_RELATIVE_ERROR of its value, it correlates with another beyond
    #: IDENTIFIABILITY_CORRELATION, or there are no more runs than parameters
    identifiable: dict
    condition_number: float  #: of the column-scaled J^T W J
    soil: BekkerSoil | ViscoelasticSoil  #: the fitted soil
    residuals: object  #: pandas.DataFrame, per run: inputs, measured, predicted, relative residual
    history: list  #: loss after each iteration
    iterations: int
    converged: bool
    message: str
    #: (a, b, r): pairs whose estimates correlate beyond IDENTIFIABILITY_CORRELATION
    correlated: list = dataclasses.field(default_factory=list)
    #: {parameter: "log" | "logit2" | "logit_half"}: the transform u = t(p) the fit moved in
    transforms: dict = dataclasses.field(default_factory=dict)
    #: Gauss-Newton covariance of the transformed parameters u (params' order); std_errors and
    #: correlation are its first-order image in physical units (``SoilDistribution.from_calibration``)
    transformed_covariance: np.ndarray | None = None

    @property
    def headline(self) -> str:
        """One line: whether this fit can be used (the first line of every report)."""
        if not self.converged:
            return f"FIT DID NOT CONVERGE: {self.message}"
        bad = [p for p, ok in self.identifiable.items() if not ok]
        if bad:
            return f"FIT CONVERGED, BUT NOT IDENTIFIABLE: {', '.join(bad)}"
        if self.correlated:
            pairs = ", ".join(f"{a}/{b} r = {r:+.3f}" for a, b, r in self.correlated)
            return f"fit converged ({self.message}); strongly correlated: {pairs}"
        return f"fit converged ({self.message})"

    def to_dict(self) -> dict:
        return {
            "headline": self.headline,
            "params": self.params,
            "std_errors": self.std_errors,
            "identifiable": self.identifiable,
            "condition_number": self.condition_number,
            "correlation": np.asarray(self.correlation).tolist(),
            "soil": {f.name: float(getattr(self.soil, f.name)) for f in dataclasses.fields(self.soil)},
            # what each aircraft name of the runs stood for: its file, braking model and calibration
            "aircraft": {
                str(a): aircraft_provenance(a)
                for a in dict.fromkeys(
                    self.residuals["aircraft"] if "aircraft" in self.residuals.columns else []
                )
            },
            "residuals": self.residuals.to_dict(orient="records"),
            "history": [float(x) for x in self.history],
            "iterations": self.iterations,
            "converged": self.converged,
            "message": self.message,
            "correlated": [list(c) for c in self.correlated],
            "transforms": self.transforms,
            "transformed_covariance": (
                None
                if self.transformed_covariance is None
                else np.asarray(self.transformed_covariance).tolist()
            ),
        }

    def to_json(self, path) -> pathlib.Path:
        path = pathlib.Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=float))
        return path

    def plot(self, path) -> pathlib.Path:
        """Predicted vs measured ground roll, one marker per run (PNG)."""
        from ..plots import subplots

        r = self.residuals
        fig, ax = subplots(figsize=(5, 5))
        for op, marker in (("takeoff", "o"), ("landing", "s")):
            sub = r[r.operation == op]
            ax.plot(sub.ground_roll_ft, sub.predicted_ft, marker, label=op, alpha=0.8)
        lo, hi = (
            float(r[["ground_roll_ft", "predicted_ft"]].min().min()),
            float(r[["ground_roll_ft", "predicted_ft"]].max().max()),
        )
        ax.plot([lo, hi], [lo, hi], "k-", lw=1, label="predicted = measured")
        ax.set_xlabel("measured ground roll [ft]")
        ax.set_ylabel("predicted ground roll [ft]")
        fitted = ", ".join(f"{k} = {v:.4g} +- {self.std_errors[k]:.2g}" for k, v in self.params.items())
        ax.set_title(
            f"{self.headline}\n{fitted}",
            fontsize=8,
            color="black" if self.converged and all(self.identifiable.values()) else "red",
        )
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = pathlib.Path(path)
        fig.savefig(path, dpi=120)
        return path


def _aircraft_rows(names, aircraft) -> Aircraft:
    """One Aircraft pytree whose fields are per-row arrays."""
    if aircraft is not None:
        return jax.tree_util.tree_map(lambda x: jnp.full(len(names), x, dtype=float), aircraft)
    cache = {name: load_aircraft(name) for name in dict.fromkeys(names)}
    rows = [cache[name] for name in names]
    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.array(xs, dtype=float)), *rows)


_ROLLS = {"takeoff": takeoff_ground_roll, "landing": landing_ground_roll}
#: Model A's rolls of one group: an operation's, or both (the last column says which: 1 a landing).
_GROUP_ROLLS = {**_ROLLS, "either": either_ground_roll}


def _with_jacobian(rolls, u):
    """(distance, status, d distance / du) of ``rolls(u) -> (distance, status)``, forward mode."""

    def with_aux(u):
        d, status = rolls(u)
        return d, (d, status)

    jac, (d, status) = jax.jacfwd(with_aux, has_aux=True)(u)
    return d, status, jac


@functools.partial(jax.jit, static_argnames=("op", "params", "kinds", "runs"))
def _rolls_and_jacobian(u, soil0, ac, cols, *, op, params, kinds, runs):
    """Model A ground rolls (runs,) of one group, their statuses and Jacobian (runs, params) in u.

    ``op``: "takeoff", "landing", or "either" (both, ``either_ground_roll``: the last column of
    ``cols`` says which, 1 a landing). Compiled once per (op, parameter set, run count) and reused
    by later fits. Forward mode: a handful of parameters.
    """

    def rolls(u):
        soil = _soil_with(soil0, _physical(u, params, kinds))
        out = _GROUP_ROLLS[op](ac, soil, *cols, on_error="status")
        return out.distance_ft, out.status

    return tuple(v[:runs] for v in _with_jacobian(rolls, u))


@functools.partial(jax.jit, static_argnames=("params", "kinds", "order"))
def _tables_and_jacobian(u, soil0, tires, grid, *, params, kinds, order):
    """Model B: the force tables of the trial soil (leading axis of one soil) on the fixed ``grid``,
    and their Jacobian in u (every leaf with a trailing parameter axis): the IFT tangents of
    every table node's contact solve."""

    def tables(u):
        soil = _soil_with(soil0, _physical(u, params, kinds))
        t = jax.tree_util.tree_map(lambda v: v[None], gear_tables_on_grid(tires, soil, grid, order))
        return t, t

    jac, tables = jax.jacfwd(tables, has_aux=True)(u)
    return tables, jac


@functools.partial(jax.jit, static_argnames=("op",))
def _table_rolls_and_jacobian(tables, tables_jacobian, ac, cols, *, op):
    """Model B ground rolls (runs,) of one operation on ``tables``, their statuses and their Jacobian
    (runs, params) in u: forward mode along the tables' own tangents (the chain rule), so that
    the table program and each operation's roll program compile (and are cached) apart."""

    def rolls(s):
        t = jax.tree_util.tree_map(lambda v, j: v + j @ s, tables, tables_jacobian)
        out = _ROLLS[op](ac, t, *cols, on_error="status")
        return out.distance_ft, out.status

    size = jax.tree_util.tree_leaves(tables_jacobian)[0].shape[-1]
    return _with_jacobian(rolls, jnp.zeros(size, dtype=float))


class _TableGroup(NamedTuple):
    """One aircraft's Model B runs: u -> (distance, status, jacobian) of its takeoffs then landings."""

    tables: functools.partial  #: u -> (tables, their jacobian)
    rolls: tuple  #: per operation: (tables, jacobian) -> (distance, status, jacobian)

    def __call__(self, u):
        tables = self.tables(u)
        outs = [roll(*tables) for roll in self.rolls]
        return tuple(jnp.concatenate(parts) for parts in zip(*outs))

    def programs(self, u):
        """(jitted function, args, kwargs) of each compiled program a call runs, for ``_compile``."""
        shapes = jax.eval_shape(self.tables, u)
        return [(self.tables.func, (u,), self.tables.keywords)] + [
            (roll.func, shapes, roll.keywords) for roll in self.rolls
        ]


_INPUT_COLUMNS = ("gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi")


def _columns(frame, idx):
    return tuple(jnp.asarray(frame[c].to_numpy()[idx]) for c in _INPUT_COLUMNS)


#: A Model A fit of at least twice this many runs evaluates them as two halves side by side.
_HALF_MIN_RUNS = 8


def _bekker_groups(frame, aircraft, soil0, params, kinds):
    """[(row indices, u -> (distance, status, jacobian))]: all runs as one group, or (from
    2 x ``_HALF_MIN_RUNS`` runs) as two halves that run one compiled program side by side.

    Takeoffs and landings together run as ``either_ground_roll``, one program with one copy of the
    gear solve: two programs (one per operation) took the 2-core CPU about 14 s of compile (both at
    once, each 10-11 s alone) after 7.5 s of tracing, one takes about 12 s after 6 s. XLA:CPU runs
    a batch this small on one core, so the halves (every other run, the smaller one padded with a
    copy of its first run to the larger one's count: one program) run in two threads
    (``_run_groups``).
    """
    ac_rows = _aircraft_rows(list(frame["aircraft"]), aircraft)
    operation = frame["operation"].to_numpy()
    both = len(set(operation)) == 2
    count = len(frame)
    cols = _columns(frame, np.arange(count))
    if both:
        cols = (*cols, jnp.asarray((operation == "landing").astype(float)))
    parts = (
        [np.arange(count)] if count < 2 * _HALF_MIN_RUNS else [np.arange(0, count, 2), np.arange(1, count, 2)]
    )
    runs = len(parts[0])
    groups = []
    for idx in parts:
        take = np.concatenate([idx, np.repeat(idx[:1], runs - len(idx))])
        # Padded here, eagerly, as the entry point pads its batch (padded_batch; the padding is cut
        # off the result), so that its program pads nothing: padding inside it took one fused
        # kernel per aircraft field (66 of the takeoff program's 927).
        (ac, c), _ = padded_batch(*jax.tree_util.tree_map(lambda x, take=take: x[take], (ac_rows, cols)))
        rolls = functools.partial(
            _rolls_and_jacobian,
            soil0=soil0,
            ac=ac,
            cols=c,
            op="either" if both else str(operation[0]),
            params=params,
            kinds=kinds,
            runs=runs,
        )
        groups.append((idx, rolls))
    return groups


def _table_groups(frame, aircraft, soil0, params, kinds, order):
    """One group per aircraft: its runs share one set of force tables, on the grid of all its runs."""
    names = frame["aircraft"].to_numpy()
    keys = [None] if aircraft is not None else list(dict.fromkeys(names))
    groups = []
    for key in keys:
        ac = aircraft if key is None else load_aircraft(key)
        rows = np.arange(len(frame)) if key is None else np.flatnonzero(names == key)
        grid = gear_grid(
            ac,
            gross_weight_lb=frame["gross_weight_lb"].to_numpy()[rows],
            inflation_psi=frame["inflation_psi"].to_numpy()[rows],
        )
        ops, idx, cols = [], [], []
        for op in ("takeoff", "landing"):
            i = rows[frame["operation"].to_numpy()[rows] == op]
            if len(i):
                ops.append(op)
                idx.append(i)
                cols.append(_columns(frame, i))
        grid = jax.tree_util.tree_map(jnp.asarray, grid)
        ac = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), ac)
        tables = functools.partial(
            _tables_and_jacobian,
            soil0=soil0,
            tires=aircraft_spring_tires(ac),
            grid=grid,
            params=params,
            kinds=kinds,
            order=order,
        )
        rolls = tuple(
            functools.partial(_table_rolls_and_jacobian, ac=ac, cols=c, op=op) for op, c in zip(ops, cols)
        )
        groups.append((np.concatenate(idx), _TableGroup(tables, rolls)))
    return groups


def _programs(fn, u):
    """(jitted function, args, kwargs) of the compiled programs that ``fn(u)`` runs."""
    if isinstance(fn, _TableGroup):
        return fn.programs(u)
    return [(fn.func, (u,), fn.keywords)]


def _signature(program):
    """What identifies a compiled program: the function, its static arguments and its array shapes
    (the halves of a Model A fit are one program: compiled once)."""
    f, args, kwargs = program
    leaves, tree = jax.tree_util.tree_flatten((args, kwargs))
    return f, tree, tuple((jnp.shape(x), jnp.result_type(x)) if hasattr(x, "shape") else x for x in leaves)


def _compile(groups, u):
    """Compile every program of the groups ahead of the first evaluation, side by side.

    Why: XLA:CPU compiles one program on one core (with the elemental emitters the package
    selects) and releases the GIL meanwhile. So each program is traced and lowered here, one
    after the other (tracing is Python: two at once only share the GIL), and its compile is
    handed to a thread at once, to run beside the next program's tracing and the other compiles
    (2-core CPU; Model A's takeoff and landing programs, when they were two: 36 s one after the
    other, 28 s traced side by side, 22 s like this; Model A is now one program, Model B still
    runs a table program and one per operation). A program compiled ahead (AOT) is the one jit's cache returns
    at the first call. Only compiles run in threads: the Model B table build is never run
    concurrently with anything (``gear_tables`` says why).
    """
    programs = list({_signature(p): p for _, fn in groups for p in _programs(fn, u)}.values())
    with concurrent.futures.ThreadPoolExecutor(len(programs)) as pool:
        compiles = [pool.submit(f.lower(*args, **kwargs).compile) for f, args, kwargs in programs]
        for done in compiles:
            done.result()


def _run_groups(groups, u):
    """Each group's (distance, status, jacobian) at u. Model A's groups (ground rolls only: the
    halves of the runs) run in threads of their own."""
    if len(groups) == 1 or any(isinstance(fn, _TableGroup) for _, fn in groups):
        return [fn(u) for _, fn in groups]
    with concurrent.futures.ThreadPoolExecutor(len(groups)) as pool:
        return list(pool.map(lambda group: jax.block_until_ready(group[1](u)), groups))


def calibrate(
    measurements,
    aircraft: Aircraft | None = None,
    soil_model: str | None = None,
    params=None,
    *,
    initial: BekkerSoil | ViscoelasticSoil | str | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-10,
    memory_size: int = 10,
    order: int = 12,
    method: str = "levenberg-marquardt",
) -> CalibrationResult:
    """Fit soil parameters to measured ground rolls.

    Args:
        measurements: a table accepted by ``load_measurements`` (path or DataFrame).
        aircraft: an ``Aircraft`` used for every run; None (default) loads each
            row's ``aircraft`` (bundled name or TOML file).
        soil_model: ``"bekker"`` (Model A) or ``"viscoelastic"`` (Model B); None
            takes the measurements' ``soil_model`` column (one value), else
            ``"bekker"``.
        params: names from ``BEKKER_PARAMETERS`` or ``VISCOELASTIC_PARAMETERS``
            to fit (default ``("k_phi",)`` / ``("E_psi", "G_psi")``); the others
            stay at ``initial``'s values.
        initial: the starting soil (a ``BekkerSoil`` / ``ViscoelasticSoil`` or a
            named one; default ``paper_sand`` / ``ci160``).
        max_iterations, tolerance: the optimizer stops after ``max_iterations``,
            or (L-BFGS) when the gradient norm (transformed space) is below
            ``tolerance`` x (1 + loss), or when a step no longer changes the parameters.
        order: Model B kernel quadrature order (as ``rolling_contact``).
        method: ``"levenberg-marquardt"`` (default): damped Gauss-Newton on the
            weighted relative residuals, every step within ``TRUST_STEP`` (a factor
            e^0.5 of each positive parameter), stopping when a step is below 1e-10
            in the transformed parameters; or ``"lbfgs"``: optax's L-BFGS
            preconditioner (``optax.scale_by_lbfgs``, ``memory_size``) with an
            Armijo backtracking line search on the exact loss, its first step capped
            the same way. Both in ``_core/fit.py``. On the synthetic benchmarks
            Levenberg-Marquardt takes 6-10 iterations where L-BFGS took 19-38
            (Model A k_phi, n: 8 / 19; Model B E, G: 6 / 38; E, G, eta2 from eta2
            at 3x and 0.3x: 10 / 35 and 7 / 31), each reaching the truth.

    Loss, residuals and Jacobian come from compiled residual-and-Jacobian
    programs (the Jacobian is needed for the standard errors anyway): Model A
    one for all runs, takeoffs and landings alike (``either_ground_roll``: one
    copy of the gear solve), Model B one for the force tables and their tangents and
    one per operation for the rolls on them; all are compiled side by side
    before the first step (``_compile``). Deterministic: no random start.

    Model B predictions use force tables on the grid ``gear_grid`` makes from
    all runs of an aircraft, rebuilt at every trial soil (2 x 27 x 7 x Np
    contact solves and their tangents per step: about 1.2 s for 2 parameters
    and 3 inflations on 2 CPU cores, the rolls included). ``takeoff_ground_roll`` with the fitted
    ``ViscoelasticSoil`` builds its grid from its own inputs, so it reproduces
    the fitted rolls to the table's interpolation error (about 1 %), not to
    round-off; pass ``gear_tables`` built from the measurements to match exactly.

    Returns a ``CalibrationResult``; warns (``UserWarning``) when a parameter is
    not identifiable from the data.
    """
    import pandas as pd

    max_iterations = check_int_option("max_iterations", max_iterations, 0, 100_000)
    memory_size = check_int_option("memory_size", memory_size, 1, 1000)
    check_eager("tolerance", as_float("tolerance", tolerance), Range(0.0, 1.0))
    check_choice("method", method, FIT_METHODS)
    frame = load_measurements(measurements)
    soil_model = _resolve_soil_model(frame, soil_model)
    params, kinds = _checked_params(soil_model, params)
    soil0 = _checked_initial(soil_model, initial, params, kinds)
    if soil_model == "bekker":
        groups = _bekker_groups(frame, aircraft, soil0, params, kinds)
    else:
        groups = _table_groups(frame, aircraft, soil0, params, kinds, order)
    measured_np = frame["ground_roll_ft"].to_numpy()
    w = frame["weight"].to_numpy()
    weights = w / w.sum()

    root_w = np.sqrt(weights)
    statuses = {}  # each evaluation's per-run status, by the parameters it was evaluated at

    def evaluate(u):
        """(weighted relative residuals, their Jacobian) at transformed parameters u."""
        predicted, jac = np.zeros(len(frame)), np.zeros((len(frame), len(params)))
        status = np.zeros(len(frame), dtype=int)
        for (idx, _), out in zip(groups, _run_groups(groups, u)):
            # (a group may carry padding runs after its own: ``_bekker_groups``)
            predicted[idx], status[idx], jac[idx] = (np.asarray(v)[: len(idx)] for v in out)
        statuses[np.asarray(u).tobytes()] = status
        r = predicted / measured_np - 1.0
        return root_w * r, (root_w / measured_np)[:, None] * jac

    u0 = np.array([_inverse(k, float(_get(soil0, p))) for p, k in zip(params, kinds)])
    _compile(groups, jnp.asarray(u0))
    if method == "lbfgs":
        fit = lbfgs(
            evaluate,
            u0,
            max_iterations=max_iterations,
            tolerance=tolerance,
            memory_size=memory_size,
            first_step=TRUST_STEP,
        )
    else:
        fit = levenberg_marquardt(evaluate, u0, max_iterations=max_iterations, max_step=TRUST_STEP)
    u_np = np.asarray(fit.u)
    r, jac, status = fit.residuals / root_w, fit.jacobian / root_w[:, None], statuses[u_np.tobytes()]
    message = fit.message
    if not np.isfinite(fit.history[0]):
        failed = np.flatnonzero(~np.isfinite(r))
        code = int(status[failed[0]])
        why = (
            status_message(code) if code != 0 else "the aircraft cannot take off (a(V) <= 0 before lift-off)"
        )
        message = (
            f"loss is not finite at the start: {len(failed)} run(s) have no ground roll on the initial "
            f"soil, first row {int(failed[0])} ({why})"
        )
    values = {p: float(v) for p, v in _physical(u_np, params, kinds).items()}
    errors = _uncertainty(r, jac, weights, u_np, params, kinds, values)
    if not all(errors.identifiable.values()):
        bad = [p for p, ok in errors.identifiable.items() if not ok]
        warnings.warn(
            f"calibrate: {bad} not identifiable from these runs ({'; '.join(errors.reasons)}); their "
            "values and standard errors are not to be trusted",
            stacklevel=2,
        )
    if errors.correlated:
        # The data pin down a combination better than the parts: say so, although with small
        # standard errors (noise-free or plentiful runs) each part is still determined.
        pairs = "; ".join(f"{a} and {b} at {c:+.4f}" for a, b, c in errors.correlated)
        warnings.warn(
            f"calibrate: strongly correlated estimates (|r| > {IDENTIFIABILITY_CORRELATION}): {pairs}; "
            "the runs determine their combination better than each one",
            stacklevel=2,
        )
    table = frame[list(REQUIRED_COLUMNS) + ["weight"]].copy()
    table["predicted_ft"] = (r + 1.0) * frame["ground_roll_ft"].to_numpy()
    table["relative_residual"] = r
    table["status"] = status
    return CalibrationResult(
        values,
        errors.std_errors,
        errors.correlation,
        errors.identifiable,
        errors.condition,
        _fitted_soil(soil0, values),
        pd.DataFrame(table),
        fit.history,
        len(fit.history) - 1,
        fit.converged,
        message,
        errors.correlated,
        dict(zip(params, kinds)),
        errors.covariance_u,
    )


def _resolve_soil_model(frame, soil_model):
    """The fit's soil model: the argument, else the measurements' one ``soil_model`` value, else "bekker"."""
    if soil_model is None:
        column = frame["soil_model"].dropna().unique() if "soil_model" in frame.columns else []
        if len(column) > 1:
            raise ValueError(
                f"measurements: column 'soil_model' mixes {sorted(column)}; fit one model at a time "
                "or pass soil_model="
            )
        soil_model = str(column[0]) if len(column) else "bekker"
    check_choice("soil_model", soil_model, SOIL_MODELS)
    if "soil_model" in frame.columns:
        other = frame["soil_model"].notna() & (frame["soil_model"] != soil_model)
        if other.any():
            row = int(np.flatnonzero(other.to_numpy())[0])
            raise MeasurementError(
                f"measurements: row {row}, column 'soil_model': {frame['soil_model'][row]!r} "
                f"differs from the fit's soil_model={soil_model!r}"
            )
    return soil_model


def _checked_params(soil_model, params):
    """(params, their transforms "log" / "logit..."), each a parameter the soil model has, once."""
    allowed = SOIL_MODELS[soil_model]
    params = _DEFAULT_PARAMS[soil_model] if params is None else tuple(params)
    if not params:
        raise ValueError("params is empty: name at least one of " + ", ".join(allowed))
    for p in params:
        if p not in allowed:
            raise ValueError(
                f"params: unknown parameter {p!r}; allowed for soil_model={soil_model!r}: {list(allowed)}"
            )
    if len(set(params)) != len(params):
        raise ValueError(f"params lists a parameter twice: {list(params)}")
    return params, tuple(allowed[p] for p in params)


def _checked_initial(soil_model, initial, params, kinds):
    """The starting soil (float arrays), each fitted parameter inside its transform's range."""
    soil0 = _initial_soil(soil_model, initial)
    for p, k in zip(params, kinds):
        value = float(np.asarray(_get(soil0, p)))
        if not _in_range(k, value):
            raise ValueError(
                f"initial soil: {p} = {value!r} must be inside the fit's range "
                f"({'> 0' if k == 'log' else f'(0, {_UPPER[k]:g})'})"
            )
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), soil0)


class _Errors(NamedTuple):
    std_errors: dict
    correlation: np.ndarray
    identifiable: dict
    condition: float
    correlated: list  #: (p, q, r) pairs with |r| above IDENTIFIABILITY_CORRELATION
    reasons: list  #: why a parameter is not identifiable, for the warning
    covariance_u: np.ndarray  #: of the transformed parameters


def _uncertainty(r, jac, weights, u, params, kinds, values) -> _Errors:
    """Gauss-Newton covariance cov_u = s^2 (J^T W J)^-1 (W = run weights, s^2 = weighted residual variance),
    mapped to the physical parameters, and the identifiability verdicts."""
    W = weights * len(r)
    jtj = jac.T @ (W[:, None] * jac)
    scale = np.sqrt(np.maximum(np.diag(jtj), 1e-300))
    scaled = jtj / np.outer(scale, scale)
    eig, vec = np.linalg.eigh(scaled)
    cond = float(eig.max() / max(eig.min(), 1e-300))
    dof = len(r) - len(params)
    # No residual degrees of freedom (as many runs as parameters): no error estimate is possible.
    s2 = float(np.sum(W * r * r) / dof) if dof > 0 else math.nan
    identifiable = {p: dof > 0 for p in params}
    reasons = [] if dof > 0 else [f"{len(r)} run(s) for {len(params)} parameter(s): no error estimate"]
    singular = set()
    if cond > IDENTIFIABILITY_CONDITION or not np.all(np.isfinite(jtj)):
        weak = vec[:, np.argmin(eig)]
        singular = {p for i, p in enumerate(params) if abs(weak[i]) > 0.1}
        reasons.append(f"condition number of J^T W J = {cond:.3g} (> {IDENTIFIABILITY_CONDITION:g})")
    cov_scaled = np.linalg.pinv(scaled)
    cov_u = s2 * cov_scaled / np.outer(scale, scale)
    dpdu = np.array([_dforward(k, u[i]) for i, k in enumerate(kinds)])
    cov_p = cov_u * np.outer(dpdu, dpdu)
    sd = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
    corr = cov_p / np.outer(np.maximum(sd, 1e-300), np.maximum(sd, 1e-300))
    for i, p in enumerate(params):
        rel = sd[i] / abs(values[p]) if values[p] != 0 else math.inf
        if rel > IDENTIFIABILITY_RELATIVE_ERROR:
            identifiable[p] = False
            reasons.append(
                f"{p}: standard error {rel:.0%} of its value (> {IDENTIFIABILITY_RELATIVE_ERROR:.0%})"
            )
    correlated = [
        (p, params[j], float(corr[i, j]))
        for i, p in enumerate(params)
        for j in range(i + 1, len(params))
        if abs(corr[i, j]) > IDENTIFIABILITY_CORRELATION
    ]
    for p in singular:
        identifiable[p] = False
    std_errors = {p: (float(sd[i]) if p not in singular else math.nan) for i, p in enumerate(params)}
    return _Errors(std_errors, corr, identifiable, cond, correlated, reasons, cov_u)


def _fitted_soil(soil0, values):
    """The starting soil with the fitted values (a default rut recovery rate E2 / eta2 follows them)."""
    soil = _soil_with(soil0, {p: jnp.asarray(v) for p, v in values.items()})
    if isinstance(soil, ViscoelasticSoil) and np.isclose(
        float(soil0.recovery_per_s), float(soil0.E_over_eta2_per_s * soil0.E2_psi / soil0.E_psi)
    ):
        soil = replace(soil, recovery_per_s=soil.E_over_eta2_per_s * soil.E2_psi / soil.E_psi)
    return soil
