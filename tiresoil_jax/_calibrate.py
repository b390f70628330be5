"""Inverse soil calibration: fit soil parameters to measured ground rolls (optax).

The loss is the weighted mean squared relative error of the predicted ground
rolls, minimised by L-BFGS (``optax.scale_by_lbfgs``, Armijo line search) in a
transformed space that keeps every parameter physical (log for positive ones,
a scaled logit for the Bekker exponent n in (0, 2)). At the optimum the
Gauss-Newton approximation J^T W J of the Hessian gives standard errors, and a
near-singular J^T W J is reported as non-identifiability instead of a confident
number. I/O (CSV/Parquet, JSON, PNG) lives in the small functions at the end.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._aircraft import Aircraft, bundled_aircraft_names, load_aircraft
from ._groundroll import _OPERATION_RULES, landing_ground_roll, takeoff_ground_roll
from ._params import BekkerSoil
from ._presets import bekker_soil

REQUIRED_COLUMNS = ("operation", "aircraft", "gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi",
                    "ground_roll_ft")
OPTIONAL_COLUMNS = ("weight", "soil_model")
_POSITIVE_COLUMNS = ("gross_weight_lb", "speed_kt", "inflation_psi", "ground_roll_ft")

#: Parameters a Model A fit may take, with their transform to an unbounded u.
BEKKER_PARAMETERS = {
    "k_phi": "log",  # [lb/in^(n+2)]
    "k_c": "log",  # [lb/in^(n+1)]
    "n": "logit2",  # in (0, 2)
    "density_slug_ft3": "log",
}
#: J^T W J (columns scaled to unit norm) with a condition number above this is "not identifiable".
IDENTIFIABILITY_CONDITION = 1e8


class MeasurementError(ValueError):
    """A measurements table that cannot be used, with the row and column named."""


def load_measurements(source):
    """Read and validate a measurements table (CSV or Parquet path, or a DataFrame) -> DataFrame.

    One row per flight-test run; columns ``REQUIRED_COLUMNS`` plus optional
    ``weight`` (relative weight of the run in the fit, default 1) and
    ``soil_model``. Raises ``MeasurementError`` naming the row and column of the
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
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise MeasurementError(f"{name}: missing column(s) {missing}; required: {list(REQUIRED_COLUMNS)}")
    unknown = [c for c in frame.columns if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise MeasurementError(f"{name}: unknown column(s) {unknown}; allowed: "
                               f"{list(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)}")
    if len(frame) == 0:
        raise MeasurementError(f"{name}: no rows")
    if "weight" not in frame.columns:
        frame["weight"] = 1.0
    frame = frame.reset_index(drop=True)

    def bad(row, column, value, allowed):
        return MeasurementError(f"{name}: row {row} (data line {row + 2}), column {column!r}: {value!r} {allowed}")

    for column in ("gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi", "ground_roll_ft", "weight"):
        values = pd.to_numeric(frame[column], errors="coerce")
        for row in np.flatnonzero(~np.isfinite(values.to_numpy(dtype=float))):
            raise bad(int(row), column, frame[column][row], "is not a finite number")
        frame[column] = values.astype(float)
        low = frame[column] <= 0 if column in _POSITIVE_COLUMNS else frame[column] < 0 if column == "weight" else None
        if low is not None and low.any():
            row = int(np.flatnonzero(low.to_numpy())[0])
            allowed = "must be >= 0" if column == "weight" else "must be > 0"
            raise bad(row, column, float(frame[column][row]), allowed)
    altitude_rule = _OPERATION_RULES["altitude_ft"]  # the ground rolls' own bound (ISA troposphere)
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
            raise bad(row, "aircraft", ac, f"is neither a bundled aircraft {sorted(names)} nor an existing file")
    if "soil_model" in frame.columns:
        for row, model in enumerate(frame["soil_model"]):
            if isinstance(model, str) and model not in ("bekker", "viscoelastic"):
                raise bad(row, "soil_model", model, "must be 'bekker' or 'viscoelastic'")
    if float(frame["weight"].sum()) <= 0:
        raise MeasurementError(f"{name}: column 'weight' sums to zero: nothing to fit")
    return frame


def synthetic_measurements(soil: BekkerSoil, count: int = 20, *, seed: int = 0, noise: float = 0.0,
                           aircraft: str = "c130e_reference"):
    """Synthetic flight tests on ``soil``: a measurements DataFrame computed with the toolkit.

    Every 4th run is a landing (touchdown 95-108 kt), the rest takeoffs
    (lift-off 80-100 kt); gross weight 105,000-140,000 lb, altitude 0-5000 ft,
    inflation 45-90 psi, all uniform random from ``seed``. ``noise`` is the
    relative standard deviation of Gaussian errors added to the ground rolls.
    """
    import pandas as pd

    rng = np.random.default_rng(seed)
    ac = load_aircraft(aircraft)
    op = np.where(np.arange(count) % 4 == 3, "landing", "takeoff")
    w = rng.uniform(105e3, 140e3, count)
    h = rng.uniform(0.0, 5000.0, count)
    v = np.where(op == "takeoff", rng.uniform(80.0, 100.0, count), rng.uniform(95.0, 108.0, count))
    p = rng.uniform(45.0, 90.0, count)
    d = np.empty(count)
    for name, roll in (("takeoff", takeoff_ground_roll), ("landing", landing_ground_roll)):
        i = op == name
        d[i] = np.asarray(roll(ac, soil, w[i], h[i], v[i], p[i]).distance_ft)
    d = d * (1.0 + noise * rng.standard_normal(count))
    return pd.DataFrame({"operation": op, "aircraft": aircraft, "gross_weight_lb": w, "altitude_ft": h,
                         "speed_kt": v, "inflation_psi": p, "ground_roll_ft": d})


def _forward(kind, u):
    if kind == "log":
        return jnp.exp(u)
    return 2.0 * jax.nn.sigmoid(u)  # logit2: (0, 2)


def _inverse(kind, p):
    if kind == "log":
        return math.log(p)
    return math.log(p / (2.0 - p))


def _dforward(kind, u):
    """dp/du at u (numpy), for the delta-method standard errors."""
    if kind == "log":
        return np.exp(u)
    s = 1.0 / (1.0 + np.exp(-u))
    return 2.0 * s * (1.0 - s)


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """Outcome of ``calibrate`` (physical units throughout)."""

    params: dict  #: fitted values
    std_errors: dict  #: Gauss-Newton standard errors (nan where not identifiable)
    correlation: np.ndarray  #: correlation matrix of the fitted parameters
    identifiable: dict  #: per parameter: False when J^T W J is near-singular in its direction
    condition_number: float  #: of the column-scaled J^T W J
    soil: BekkerSoil  #: the fitted soil
    residuals: object  #: pandas.DataFrame, per run: inputs, measured, predicted, relative residual
    history: list  #: loss after each iteration
    iterations: int
    converged: bool
    message: str

    def to_dict(self) -> dict:
        return {
            "params": self.params,
            "std_errors": self.std_errors,
            "identifiable": self.identifiable,
            "condition_number": self.condition_number,
            "correlation": np.asarray(self.correlation).tolist(),
            "soil": {f.name: float(getattr(self.soil, f.name)) for f in dataclasses.fields(self.soil)},
            "residuals": self.residuals.to_dict(orient="records"),
            "history": [float(x) for x in self.history],
            "iterations": self.iterations,
            "converged": self.converged,
            "message": self.message,
        }

    def to_json(self, path) -> pathlib.Path:
        path = pathlib.Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=float))
        return path

    def plot(self, path) -> pathlib.Path:
        """Predicted vs measured ground roll, one marker per run (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        r = self.residuals
        fig, ax = plt.subplots(figsize=(5, 5))
        for op, marker in (("takeoff", "o"), ("landing", "s")):
            sub = r[r.operation == op]
            ax.plot(sub.ground_roll_ft, sub.predicted_ft, marker, label=op, alpha=0.8)
        lo, hi = float(r[["ground_roll_ft", "predicted_ft"]].min().min()), float(
            r[["ground_roll_ft", "predicted_ft"]].max().max())
        ax.plot([lo, hi], [lo, hi], "k-", lw=1, label="predicted = measured")
        ax.set_xlabel("measured ground roll [ft]")
        ax.set_ylabel("predicted ground roll [ft]")
        fitted = ", ".join(f"{k} = {v:.4g} +- {self.std_errors[k]:.2g}" for k, v in self.params.items())
        ax.set_title(fitted, fontsize=8)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = pathlib.Path(path)
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return path


def _aircraft_rows(names, aircraft) -> Aircraft:
    """One Aircraft pytree whose fields are per-row arrays."""
    if aircraft is not None:
        return jax.tree_util.tree_map(lambda x: jnp.full(len(names), x, dtype=float), aircraft)
    cache = {name: load_aircraft(name) for name in dict.fromkeys(names)}
    rows = [cache[name] for name in names]
    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.array(xs, dtype=float)), *rows)


_ROLLS = {"takeoff": takeoff_ground_roll, "landing": landing_ground_roll}


@functools.partial(jax.jit, static_argnames=("op", "params", "kinds"))
def _rolls_and_jacobian(u, soil0, ac, cols, *, op, params, kinds):
    """Ground rolls (runs,) of one operation and their Jacobian (runs, params) w.r.t. the transformed u.

    Compiled once per (operation, parameter set, run count) and reused by later
    fits; takeoff and landing compile separately (one large program compiles
    slower than two). Forward mode: a handful of parameters.
    """
    def rolls(u):
        soil = dataclasses.replace(soil0, **{p: _forward(k, u[i]) for i, (p, k) in enumerate(zip(params, kinds))})
        return _ROLLS[op](ac, soil, *cols, on_error="status").distance_ft

    return rolls(u), jax.jacfwd(rolls)(u)


def calibrate(measurements, aircraft: Aircraft | None = None, soil_model: str = "bekker",
              params=("k_phi",), *, initial: BekkerSoil | str = "paper_sand", max_iterations: int = 100,
              tolerance: float = 1e-10, memory_size: int = 10) -> CalibrationResult:
    """Fit soil parameters to measured ground rolls.

    Args:
        measurements: a table accepted by ``load_measurements`` (path or DataFrame).
        aircraft: an ``Aircraft`` used for every run; None (default) loads each
            row's ``aircraft`` (bundled name or TOML file).
        soil_model: ``"bekker"`` (Model A). ``"viscoelastic"`` (Model B) needs
            the Model B issue and raises until then.
        params: names from ``BEKKER_PARAMETERS`` to fit; the others stay at
            ``initial``'s values.
        initial: the starting soil (a ``BekkerSoil`` or a named preset).
        max_iterations, tolerance: the optimizer stops after ``max_iterations``
            or when the gradient norm (transformed space) is below ``tolerance``
            x (1 + loss), or when a step no longer changes the parameters.

    The optimizer is optax's L-BFGS preconditioner (``optax.scale_by_lbfgs``)
    with an Armijo backtracking line search on the exact loss; loss and gradient
    come from one compiled residual-and-Jacobian function (the Jacobian is
    needed for the standard errors anyway). Deterministic: no random start.
    Returns a ``CalibrationResult``; warns (``UserWarning``) when a parameter is
    not identifiable from the data.
    """
    import optax
    import pandas as pd

    if soil_model == "viscoelastic":
        raise NotImplementedError("soil_model='viscoelastic' needs Model B (the viscoelastic-layer issue), "
                                  "which is not built yet; use soil_model='bekker'")
    if soil_model != "bekker":
        raise ValueError(f"soil_model = {soil_model!r}; allowed: 'bekker', 'viscoelastic'")
    params = tuple(params)
    if not params:
        raise ValueError("params is empty: name at least one of " + ", ".join(BEKKER_PARAMETERS))
    for p in params:
        if p not in BEKKER_PARAMETERS:
            raise ValueError(f"params: unknown parameter {p!r}; allowed for soil_model='bekker': "
                             f"{list(BEKKER_PARAMETERS)}")
    if len(set(params)) != len(params):
        raise ValueError(f"params lists a parameter twice: {list(params)}")
    frame = load_measurements(measurements)
    soil0 = bekker_soil(initial) if isinstance(initial, str) else initial
    for p in params:
        value = float(getattr(soil0, p))
        if not (value > 0 and (p != "n" or value < 2)):
            raise ValueError(f"initial soil: {p} = {value!r} must be inside the fit's range "
                             f"({'(0, 2)' if p == 'n' else '> 0'})")
    soil0 = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), soil0)
    ac_rows = _aircraft_rows(list(frame["aircraft"]), aircraft)
    kinds = tuple(BEKKER_PARAMETERS[p] for p in params)
    measured = jnp.asarray(frame["ground_roll_ft"].to_numpy())
    w = frame["weight"].to_numpy()
    weights = w / w.sum()
    groups = []
    for op in ("takeoff", "landing"):
        idx = np.flatnonzero(frame["operation"].to_numpy() == op)
        if len(idx):
            cols = tuple(jnp.asarray(frame[c].to_numpy()[idx]) for c in ("gross_weight_lb", "altitude_ft",
                                                                         "speed_kt", "inflation_psi"))
            ac = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], ac_rows)
            groups.append((op, idx, ac, cols))
    measured_np = np.asarray(measured)

    def evaluate(u):
        predicted, jac = np.zeros(len(frame)), np.zeros((len(frame), len(params)))
        for op, idx, ac, cols in groups:
            d, dd = _rolls_and_jacobian(u, soil0, ac, cols, op=op, params=params, kinds=kinds)
            predicted[idx], jac[idx] = np.asarray(d), np.asarray(dd)
        r = predicted / measured_np - 1.0
        jac = jac / measured_np[:, None]
        with np.errstate(invalid="ignore", over="ignore"):  # a trial step may leave the feasible soils
            return r, jac, float(np.sum(weights * r * r)), 2.0 * (weights * r) @ jac

    u = jnp.array([_inverse(k, float(getattr(soil0, p))) for p, k in zip(params, kinds)])
    solver = optax.scale_by_lbfgs(memory_size=memory_size)
    precondition = jax.jit(solver.update)
    state = solver.init(u)
    r, jac, value, grad = evaluate(u)
    history = [value]
    converged, message = False, f"stopped after max_iterations = {max_iterations}"
    if not np.isfinite(value):
        message = "loss is not finite at the start (a run is overloaded or cannot take off on this soil)"
    for _ in range(max_iterations if np.isfinite(value) else 0):
        gnorm = float(np.linalg.norm(grad))
        if gnorm <= tolerance * (1.0 + value):
            converged, message = True, "gradient below tolerance"
            break
        direction, state = precondition(jnp.asarray(grad), state, u)
        direction = -np.asarray(direction)
        if float(direction @ grad) >= 0:  # not a descent direction: fall back to the gradient
            direction = -grad
        # First steps: at most a factor e^0.5 in any positive parameter.
        biggest = float(np.max(np.abs(direction)))
        t = min(1.0, 0.5 / biggest) if len(history) == 1 else 1.0
        slope = float(direction @ grad)
        while True:
            u_try = u + t * jnp.asarray(direction)
            r_try, jac_try, value_try, grad_try = evaluate(u_try)
            if np.isfinite(value_try) and value_try <= value + 1e-4 * t * slope:
                break
            t *= 0.5
            if t * biggest < 1e-14:
                break
        if not (np.isfinite(value_try) and value_try <= value):
            converged = gnorm < 1e-6
            message = "line search found no decrease (at the round-off floor)" if converged else \
                "line search failed: the loss is not finite or does not decrease along the L-BFGS direction"
            break
        u, r, jac, value, grad = u_try, r_try, jac_try, value_try, grad_try
        history.append(value)
    u_np = np.asarray(u)
    values = {p: float(_forward(k, u_np[i])) for i, (p, k) in enumerate(zip(params, kinds))}

    # Gauss-Newton covariance: cov_u = s^2 (J^T W J)^-1, W = run weights, s^2 = weighted residual variance.
    W = weights * len(r)
    jtj = jac.T @ (W[:, None] * jac)
    scale = np.sqrt(np.maximum(np.diag(jtj), 1e-300))
    scaled = jtj / np.outer(scale, scale)
    eig, vec = np.linalg.eigh(scaled)
    cond = float(eig.max() / max(eig.min(), 1e-300))
    dof = max(len(r) - len(params), 1)
    s2 = float(np.sum(W * r * r) / dof)
    identifiable = {p: True for p in params}
    if cond > IDENTIFIABILITY_CONDITION or not np.all(np.isfinite(jtj)):
        weak = vec[:, np.argmin(eig)]
        for i, p in enumerate(params):
            if abs(weak[i]) > 0.1:
                identifiable[p] = False
        bad = [p for p, ok in identifiable.items() if not ok]
        warnings.warn(f"calibrate: {bad} not identifiable from these runs (condition number of J^T W J = "
                      f"{cond:.3g}); their values and standard errors are not to be trusted", stacklevel=2)
    cov_scaled = np.linalg.pinv(scaled)
    cov_u = s2 * cov_scaled / np.outer(scale, scale)
    dpdu = np.array([_dforward(k, u_np[i]) for i, k in enumerate(kinds)])
    cov_p = cov_u * np.outer(dpdu, dpdu)
    sd = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
    std_errors = {p: (float(sd[i]) if identifiable[p] else math.nan) for i, p in enumerate(params)}
    corr = cov_p / np.outer(np.maximum(sd, 1e-300), np.maximum(sd, 1e-300))
    table = frame[list(REQUIRED_COLUMNS) + ["weight"]].copy()
    table["predicted_ft"] = (r + 1.0) * frame["ground_roll_ft"].to_numpy()
    table["relative_residual"] = r
    soil = dataclasses.replace(soil0, **{p: jnp.asarray(v) for p, v in values.items()})
    return CalibrationResult(values, std_errors, corr, identifiable, cond, soil, pd.DataFrame(table),
                             history, len(history) - 1, converged, message)
