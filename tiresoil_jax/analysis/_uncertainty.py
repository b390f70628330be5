"""Soil uncertainty to risk: soil distributions and their propagation to takeoff answers (Model A).

A ``SoilDistribution`` is a multivariate normal of the scattered Bekker parameters in the
transformed space the calibration uses (log for the positive moduli and the density, a scaled
logit for the exponent n in (0, 2)), so every sample is a physical soil. Its soil is the median:
the centre of that normal. ``propagate`` turns it into the distribution of one takeoff answer per
case, by Monte Carlo (one compiled batch of samples x conditions, the same samples for every
condition and call with the same seed: common random numbers) or by the delta method from the
exact forward-mode gradients, whose validity it checks at the soils three standard deviations
along the gradient instead of assuming it.

I/O-free; the statistics (sorting, counting) run in NumPy at the edge, on the compiled
programs' outputs.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from .._core.pytree import replace
from .._core.status import Status
from .._core.validate import POSITIVE, Range, as_float, check_choice, check_eager, check_int_option
from ..model_a._params import BekkerSoil
from ..model_b._cbraxis import CbrTables, cbr_axis_tables, tables_at_cbr
from ..model_b._layer import ViscoelasticSoil
from ..model_b._strength import CBR_RANGE, soil_from_cbr
from ..vehicle._cases import day, given_conditions, prepare
from ..vehicle._fielddist import DISTANCE_RULES, distance_batched
from ..vehicle._groundroll import LAG_STEPS, ROLL_RULES, SPEED_NODES, _ground_roll_batched
from ..vehicle._maxweight import BASES, MAX_WEIGHT_RULES, LimitedBy, max_weight_batched
from ._calibrate import BEKKER_PARAMETERS, CalibrationResult, _dforward, _forward, _in_range, _inverse

QUANTITIES = ("ground_roll", "distance", "can_take_off", "max_takeoff_weight")
METHODS = ("monte_carlo", "linear")
SAMPLERS = ("random", "sobol")
#: The percentiles every result reports [%].
PERCENTILES = (50.0, 90.0, 99.0)
#: The linear answer is trusted when, at the soils +-3 standard deviations along the gradient, the
#: model differs from its linearisation by at most this fraction of the 3-sigma change.
LINEAR_TOLERANCE = 0.5
#: How far along the gradient the linear method checks itself [standard deviations].
CHECK_SIGMAS = 3.0
#: Lanes per compiled Monte Carlo chunk (samples x conditions): ground rolls under vmap run until the
#: slowest lane of a chunk is done, and about a thousand lanes keep that cost and the memory small.
CHUNK_LANES = 1024
MAX_SAMPLES = 10_000_000
#: CI / CBR of ``from_readings(cone_index_psi=...)`` by default: the Harper Lake soil's (spec 04).
CI_PER_CBR = 40.0
#: A Model B lognormal may put at most this much of its mass outside CBR [2, 6] (it is truncated there).
MAX_TRUNCATED_MASS = 1e-3
#: ... and it is truncated at its median x/÷ exp(SUPPORT_SIGMAS sigma) too (2e-9 of its mass), which
#: bounds the CBR axis its force tables must cover.
SUPPORT_SIGMAS = 6.0


def _median(soil, name) -> float:
    value = np.asarray(getattr(soil, name), dtype=float)
    if value.shape != ():
        raise ValueError(f"soil.{name} has shape {value.shape}: a distribution's soil is one soil (scalars)")
    return float(value)


def _covariance_or_raise(name: str, cov: np.ndarray, k: int) -> np.ndarray:
    cov = np.asarray(cov, dtype=float)
    if cov.shape != (k, k):
        raise ValueError(f"{name} has shape {cov.shape}; expected ({k}, {k})")
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} has non-finite entries")
    if not np.allclose(cov, cov.T, rtol=1e-10, atol=1e-14 * max(1.0, float(np.abs(cov).max()))):
        raise ValueError(f"{name} is not symmetric")
    eig = np.linalg.eigvalsh(cov)
    if eig.min() < -1e-10 * max(1e-300, float(np.abs(eig).max())):
        raise ValueError(
            f"{name} is not positive semi-definite (smallest eigenvalue {eig.min():.3g}); "
            "a covariance or correlation must be"
        )
    return 0.5 * (cov + cov.T)


@dataclasses.dataclass(frozen=True, eq=False)
class SoilDistribution:
    """A distribution of Bekker soils: u = transform(params) ~ Normal(center, covariance).

    Attributes:
        soil: the median soil (``BekkerSoil`` of scalars); its fields that do not scatter are held.
        params: the scattered fields (names of ``BEKKER_PARAMETERS``).
        transforms: each one's transform: ``"log"`` (positive) or ``"logit2"`` (n in (0, 2)).
        covariance: (k, k) covariance of the transformed parameters (dimensionless: log units).
        source: where it came from (``"std"``, ``"calibration"``).

    Build it with ``from_std`` (scatter in physical units, first order) or ``from_calibration``
    (a fit's Gauss-Newton covariance). It is a pytree-free frozen record: ``propagate`` reads it
    at the edge and hands the compiled programs arrays.
    """

    soil: BekkerSoil | ViscoelasticSoil
    params: tuple
    transforms: tuple
    covariance: np.ndarray
    source: str = "std"
    #: Model B: the median CBR (the soil is ``soil_from_cbr`` of it) ...
    cbr: float | None = None
    #: ... and the CBR interval [lo, hi] the lognormal is truncated to (inside [2, 6]).
    cbr_support: tuple | None = None

    @property
    def model(self) -> str:
        """``"A"`` (Bekker soils) or ``"B"`` (Model B soils along the CBR axis)."""
        return "B" if self.cbr is not None else "A"

    @property
    def center(self) -> np.ndarray:
        """The transformed median u0, shape (k,)."""
        if self.cbr is not None:
            return np.array([math.log(self.cbr)])
        return np.array([_inverse(k, _median(self.soil, p)) for p, k in zip(self.params, self.transforms)])

    @property
    def std(self) -> dict:
        """First-order physical standard deviation of each scattered field: sigma_u |dp/du| at u0."""
        u0 = self.center
        sd = np.sqrt(np.maximum(np.diag(self.covariance), 0.0))
        return {
            p: float(sd[i] * _dforward(k, u0[i]))
            for i, (p, k) in enumerate(zip(self.params, self.transforms))
        }

    def soil_at(self, u) -> BekkerSoil | ViscoelasticSoil:
        """The soils at transformed parameters ``u`` of shape (..., k): fields of shape (...) (jnp)."""
        u = jnp.asarray(u, dtype=float)
        if self.cbr is not None:
            return soil_from_cbr(jnp.exp(u[..., 0]))
        return _soil_at(self.soil, self.params, self.transforms, u)

    def sample_u(self, samples: int, *, seed: int = 0, sampler: str = "random") -> np.ndarray:
        """``samples`` draws of the transformed parameters, shape (samples, k).

        ``"random"``: ``jax.random.normal`` from ``PRNGKey(seed)``; ``"sobol"``: a scrambled Sobol'
        sequence (scipy.stats.qmc, seeded), mapped through the normal's inverse CDF (``samples`` a
        power of two, the sequence's balance). Correlated by the covariance's symmetric square root.
        """
        samples = check_int_option("samples", samples, 1, MAX_SAMPLES)
        seed = check_int_option("seed", seed, 0, 2**63 - 1)
        check_choice("sampler", sampler, SAMPLERS)
        k = len(self.params)
        if sampler == "random":
            z = np.asarray(jax.random.normal(jax.random.PRNGKey(seed), (samples, k), dtype=jnp.float64))
        else:
            if samples & (samples - 1):
                raise ValueError(
                    f"samples = {samples} with sampler='sobol' must be a power of two (e.g. "
                    f"{1 << max(0, samples.bit_length() - 1)} or {1 << samples.bit_length()}): the Sobol' "
                    "sequence is balanced only at powers of two"
                )
            from scipy.special import ndtri
            from scipy.stats import qmc

            z = ndtri(qmc.Sobol(d=k, scramble=True, seed=seed).random(samples))
        eig, vec = np.linalg.eigh(self.covariance)
        root = (vec * np.sqrt(np.maximum(eig, 0.0))) @ vec.T  # symmetric: zero scatter stays zero
        if self.cbr_support is not None:  # one parameter, truncated: the inverse CDF on its support
            from scipy.special import ndtr, ndtri

            sigma = float(root[0, 0])
            if sigma > 0:
                lo, hi = (ndtr((math.log(b) - self.center[0]) / sigma) for b in self.cbr_support)
                z = ndtri(lo + (hi - lo) * ndtr(z))
        return self.center[None, :] + z @ root.T

    def sample(
        self, samples: int, *, seed: int = 0, sampler: str = "random"
    ) -> BekkerSoil | ViscoelasticSoil:
        """``samples`` soils: a ``BekkerSoil`` (``ViscoelasticSoil``, Model B) of fields of shape (samples,)."""
        u = self.sample_u(samples, seed=seed, sampler=sampler)
        return jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (samples,)), self.soil_at(u))

    # -- constructors ---------------------------------------------------------------------------

    @classmethod
    def from_std(cls, soil: BekkerSoil, std: Mapping[str, float | str], correlation=None) -> SoilDistribution:
        """Scatter given by hand about a median soil, in physical units.

        Args:
            soil: the median soil (``BekkerSoil`` of scalars, e.g. ``bekker_soil("paper_sand")``).
            std: {field: standard deviation in the field's units, or a string "P%": P percent of
                the soil's value (a coefficient of variation)}, e.g. ``{"k_phi": "12%", "n": 0.05}``;
                fields of ``BEKKER_PARAMETERS``. Lognormal for the positive fields, logit-normal for n,
                with sigma_u = std / |dp/du| at the median (the given std is the first-order one).
            correlation: optional (k, k) correlation matrix of the transformed fields, in ``std``'s
                order (default: independent).
        """
        if not isinstance(soil, BekkerSoil):
            raise TypeError(
                f"soil must be a BekkerSoil (Model A), got {type(soil).__name__}; a Model B soil "
                "distribution scatters along the CBR axis: SoilDistribution.from_readings(cbr=[...])"
            )
        if not isinstance(std, Mapping) or not std:
            raise ValueError(
                "std must be a non-empty mapping {field: standard deviation}, e.g. {'k_phi': 4.0}"
            )
        params, kinds, sigma = [], [], []
        for name, s in std.items():
            if name not in BEKKER_PARAMETERS:
                raise ValueError(f"std: unknown field {name!r}; allowed: {list(BEKKER_PARAMETERS)}")
            kind = BEKKER_PARAMETERS[name]
            median = _median(soil, name)
            s = _std_value(f"std[{name!r}]", s, median)
            check_eager(f"std[{name!r}]", s, Range(0.0, math.inf, upper_open=True))
            if not _in_range(kind, median):
                raise ValueError(
                    f"soil.{name} = {median!r} cannot scatter "
                    f"{'lognormally: it must be > 0' if kind == 'log' else 'in (0, 2): it must lie inside'}"
                )
            u0 = _inverse(kind, median)
            params.append(name)
            kinds.append(kind)
            sigma.append(s / float(_dforward(kind, u0)))
        sigma = np.array(sigma)
        corr = np.eye(len(params)) if correlation is None else np.asarray(correlation, dtype=float)
        corr = _covariance_or_raise("correlation", corr, len(params))
        if not np.allclose(np.diag(corr), 1.0):
            raise ValueError(f"correlation must have a unit diagonal, got {np.diag(corr).tolist()}")
        soil = jax.tree_util.tree_map(lambda v: np.asarray(v, dtype=float), soil)
        return cls(soil, tuple(params), tuple(kinds), corr * np.outer(sigma, sigma), "std")

    @classmethod
    def from_readings(
        cls,
        *,
        cbr=None,
        cone_index_psi=None,
        ci_per_cbr: float = CI_PER_CBR,
        bekker: Mapping[str, object] | None = None,
        soil: BekkerSoil | None = None,
        of: str = "readings",
    ) -> SoilDistribution:
        """A distribution fitted to field readings: CBR or cone index (Model B), or Bekker plate tests (Model A).

        Args:
            cbr: CBR readings (1-D, at least 2). Model B: a lognormal of CBR (the mean and the sample
                standard deviation of log CBR), its soils ``soil_from_cbr(CBR)``.
            cone_index_psi: cone index readings [psi], read as CBR = CI / ``ci_per_cbr``. The default
                40 is the ratio of the Harper Lake soil of Model B (spec 04): soil-specific, give your
                site's.
            bekker: Model A: {field: readings} of ``BEKKER_PARAMETERS`` fields from plate-sinkage
                tests, with ``soil`` (a ``BekkerSoil``) for the fields not read. A normal of the
                transformed readings (log; scaled logit for n): with their sample covariance when
                every field has the same number of readings (paired tests), else independent. No
                published mapping from CBR or cone index to Bekker values is known (spec 04), so
                Model A takes Bekker readings, not CBR.
            of: ``"readings"``: the scatter of single readings (one takeoff meets a soil like one
                reading: readings over a season, or a runway whose strength is one unknown);
                ``"mean"``: the uncertainty of the site's mean soil from N readings (the covariance
                / N), for a roll that averages a soil varying along its length.

        ``soil_from_cbr`` spans the paper's soils, CBR 2 to 6. A reading outside is refused by its
        index, and so is a lognormal with more than 0.1 % of its soils outside; the distribution is
        truncated to [2, 6] and to its median x/÷ exp(6 sigma) (at most 0.1 % of its mass), so every
        sample is a soil the model covers.
        """
        check_choice("of", of, ("readings", "mean"))
        given = [
            name
            for name, v in (("cbr", cbr), ("cone_index_psi", cone_index_psi), ("bekker", bekker))
            if v is not None
        ]
        if len(given) != 1:
            raise ValueError(
                f"from_readings takes exactly one of cbr, cone_index_psi or bekker; got {given or 'none'}"
            )
        if bekker is not None:
            return cls._from_bekker_readings(bekker, soil, of)
        if soil is not None:
            raise ValueError("from_readings: soil is for bekker readings (Model B soils come from the CBR)")
        ratio = float(np.asarray(as_float("ci_per_cbr", ci_per_cbr)))
        check_eager("ci_per_cbr", ratio, POSITIVE)
        name = "cbr" if cbr is not None else "cone_index_psi"
        values = _readings(name, cbr if cbr is not None else cone_index_psi)
        cbrs = values if cbr is not None else values / ratio
        outside = np.flatnonzero(~CBR_RANGE.ok(cbrs))
        if outside.size:
            i = int(outside[0])
            read = "" if cbr is not None else f" (CBR {cbrs[i]:.4g} at ci_per_cbr = {ratio:g})"
            raise ValueError(
                f"{name}[{i}] = {values[i]:g}{read} is outside CBR {CBR_RANGE}, the soils Model B's "
                "soil_from_cbr covers (the paper's four soils); such a site is outside the model"
            )
        logs = np.log(cbrs)
        mu = float(logs.mean())
        sigma = float(logs.std(ddof=1)) / (math.sqrt(len(logs)) if of == "mean" else 1.0)
        return cls.from_cbr(math.exp(mu), sigma, source=f"{len(logs)} {name} readings")

    @classmethod
    def from_cbr(cls, cbr: float, sigma_log: float, *, source: str = "cbr") -> SoilDistribution:
        """Model B soils ``soil_from_cbr(CBR)`` with CBR lognormal about the median ``cbr``.

        ``sigma_log`` is the standard deviation of log CBR (about the coefficient of variation of
        CBR when small). Refused (a ValueError with the numbers) when more than 0.1 % of the
        lognormal lies outside CBR [2, 6], the soils ``soil_from_cbr`` covers; the rest is
        truncated to [2, 6] and at 6 sigma (``cbr_support``).
        """
        cbr = float(np.asarray(as_float("cbr", cbr)))
        check_eager("cbr", cbr, CBR_RANGE)
        sigma = float(np.asarray(as_float("sigma_log", sigma_log)))
        check_eager("sigma_log", sigma, Range(0.0, 5.0))
        mu = math.log(cbr)
        lo_log, hi_log = math.log(CBR_RANGE.lower), math.log(CBR_RANGE.upper)
        if sigma > 0:
            from scipy.special import ndtr

            mass = float(ndtr((lo_log - mu) / sigma) + ndtr((mu - hi_log) / sigma))
            if mass > MAX_TRUNCATED_MASS:
                raise ValueError(
                    f"the lognormal of the {source} (median CBR {cbr:.3g}, sigma of log CBR {sigma:.3g}) "
                    f"puts {100 * mass:.2g} % of its soils outside CBR {CBR_RANGE}, the soils "
                    f"soil_from_cbr covers (at most {100 * MAX_TRUNCATED_MASS:g} %)"
                )
        support = (
            max(CBR_RANGE.lower, math.exp(mu - SUPPORT_SIGMAS * sigma)),
            min(CBR_RANGE.upper, math.exp(mu + SUPPORT_SIGMAS * sigma)),
        )
        soil = jax.tree_util.tree_map(lambda v: np.asarray(v, dtype=float), soil_from_cbr(cbr))
        return cls(soil, ("cbr",), ("log",), np.array([[sigma * sigma]]), source, cbr, support)

    @classmethod
    def _from_bekker_readings(cls, bekker, soil, of) -> SoilDistribution:
        if not isinstance(soil, BekkerSoil):
            raise TypeError(
                "from_readings(bekker=...) needs soil, a BekkerSoil holding the fields not read, got "
                f"{type(soil).__name__}"
            )
        if not isinstance(bekker, Mapping) or not bekker:
            raise ValueError("bekker must be a non-empty mapping {field: readings}, e.g. {'k_phi': [30, 36]}")
        params, kinds, columns = [], [], []
        for name, values in bekker.items():
            if name not in BEKKER_PARAMETERS:
                raise ValueError(f"bekker: unknown field {name!r}; allowed: {list(BEKKER_PARAMETERS)}")
            kind = BEKKER_PARAMETERS[name]
            values = _readings(f"bekker[{name!r}]", values)
            bad = [i for i, v in enumerate(values) if not _in_range(kind, v)]
            if bad:
                allowed = "> 0" if kind == "log" else "in (0, 2)"
                raise ValueError(
                    f"bekker[{name!r}][{bad[0]}] = {values[bad[0]]:g}: a reading must be {allowed}"
                )
            params.append(name)
            kinds.append(kind)
            columns.append(np.array([_inverse(kind, v) for v in values]))
        counts = np.array([len(c) for c in columns], dtype=float)
        if len(set(counts)) == 1:  # paired tests: the sample covariance
            cov = np.atleast_2d(np.cov(np.stack(columns), ddof=1))
        else:
            cov = np.diag([np.var(c, ddof=1) for c in columns])
        if of == "mean":  # the covariance of the mean (off-diagonals only for paired tests: equal counts)
            cov = cov / np.sqrt(np.outer(counts, counts))
        center = [float(c.mean()) for c in columns]
        fields = {p: np.asarray(_forward(k, c), dtype=float) for p, k, c in zip(params, kinds, center)}
        soil = jax.tree_util.tree_map(lambda v: np.asarray(v, dtype=float), replace(soil, **fields))
        cov = _covariance_or_raise("the readings' covariance", cov, len(params))
        return cls(soil, tuple(params), tuple(kinds), cov, "bekker readings")

    @classmethod
    def from_calibration(cls, result: CalibrationResult) -> SoilDistribution:
        """The fitted soil and the fit's Gauss-Newton covariance, in the fit's transformed space.

        A fit that did not converge, or with a parameter that is not identifiable (its standard
        error is not to be trusted), is refused with the reason: propagating it would give a
        confident number from an undetermined soil.
        """
        if not isinstance(result, CalibrationResult):
            raise TypeError(
                f"result must be a CalibrationResult (from calibrate), got {type(result).__name__}"
            )
        if not isinstance(result.soil, BekkerSoil):
            raise TypeError(
                "from_calibration: Model B fits (E, G, eta2) are not propagated: Model B soil "
                "distributions scatter along the CBR axis only (from_readings(cbr=...)); fit a Bekker soil"
            )
        if not result.converged:
            raise ValueError(f"from_calibration: the fit did not converge ({result.message})")
        bad = [p for p, ok in result.identifiable.items() if not ok]
        if bad:
            raise ValueError(f"from_calibration: {bad} not identifiable from the runs; {result.headline}")
        if result.transformed_covariance is None:
            raise ValueError("from_calibration: this result carries no transformed covariance")
        params = tuple(result.params)
        cov = _covariance_or_raise("the calibration's covariance", result.transformed_covariance, len(params))
        soil = jax.tree_util.tree_map(lambda v: np.asarray(v, dtype=float), result.soil)
        return cls(soil, params, tuple(result.transforms[p] for p in params), cov, "calibration")


def _std_value(name: str, value, median: float) -> float:
    """A standard deviation in the field's units from a number, or from "P%" of the median's value."""
    if isinstance(value, str):
        text = value.strip()
        try:
            if not text.endswith("%"):
                raise ValueError
            return float(text[:-1]) / 100.0 * median
        except ValueError:
            raise ValueError(
                f"{name} = {value!r}: write a number in the field's units or a percentage like '25%'"
            ) from None
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} = {value!r}: write a number in the field's units or a percentage like '25%'")
    return float(np.asarray(as_float(name, value)))


def _readings(name: str, values) -> np.ndarray:
    """Field readings as a 1-D float array of at least two finite positive values (else a ValueError)."""
    values = np.asarray(as_float(name, values), dtype=float)
    if values.ndim != 1 or values.size < 2:
        raise ValueError(
            f"{name} must be a 1-D list of at least 2 readings (a scatter needs two), got shape {values.shape}"
        )
    bad = np.flatnonzero(~POSITIVE.ok(values))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{name}[{i}] = {values[i]:g} must be {POSITIVE}")
    return values


def _soil_at(soil, params, kinds, u):
    """``soil`` with ``params`` at the transformed values u[..., i] (traceable)."""
    changes = {p: _forward(k, u[..., i]) for i, (p, k) in enumerate(zip(params, kinds))}
    fields = {f.name: getattr(soil, f.name) for f in dataclasses.fields(soil)}
    fields.update(changes)
    out = object.__new__(type(soil))
    for name, value in fields.items():
        object.__setattr__(out, name, jnp.asarray(value, dtype=float))
    return out


# -- the quantities ------------------------------------------------------------------------------


def _answer(quantity, with_speed, options, ac, soil, inputs, tables=None):
    """(value, can take off, status, exact gradient) of every case: value = distance [ft] (inf when
    it cannot take off) or the field-length-limited weight [lb]; exact gradient False where the
    value sits on a boundary whose sensitivity the solve does not compute (a weight limited by a
    tire or by the roll no longer reaching lift-off: its gradient reads 0). ``soil`` is a Bekker soil,
    or with ``tables`` ((nose, main) Model B ``ForceTable``s) an index per case into them."""
    all_main, speed_nodes, lag_steps, basis = options
    if quantity == "max_takeoff_weight":
        out = max_weight_batched(
            ac,
            soil,
            inputs,
            tables,
            landing=False,
            basis=basis,
            all_main=all_main,
            speed_nodes=speed_nodes,
            lag_steps=lag_steps,
        )
        exact = (out.limited_by == LimitedBy.FIELD_LENGTH) | (out.limited_by == LimitedBy.MAX_WEIGHT)
        return out.gross_weight_lb, out.fits, out.status, exact
    # to lift-off at the given speed, or to the screen height at the aircraft's own speeds
    roll = quantity == "ground_roll" or (quantity == "can_take_off" and with_speed)
    out = (_ground_roll_batched if roll else distance_batched)(
        ac,
        soil,
        inputs,
        tables,
        landing=False,
        all_main=all_main,
        speed_nodes=speed_nodes,
        lag_steps=lag_steps,
    )
    return out.distance_ft, out.can_take_off, out.status, jnp.ones_like(out.can_take_off)


def _rows(soil, ndim):
    """Soil fields of shape (R,) -> (R, 1, ..., 1): the sample axis in front of the conditions."""
    return jax.tree_util.tree_map(lambda v: jnp.reshape(v, jnp.shape(v) + (1,) * ndim), soil)


def _surface(soil, names, kinds, u, axis_tables):
    """(soil, tables) of ``_answer`` at the transformed parameters u (..., k): a Bekker soil of
    fields (...), or, for a Model B distribution (``axis_tables``: ``CbrTables``), the interpolated
    tables of the soils at CBR exp(u) flattened to one axis and each case's index into them."""
    if axis_tables is None:
        return _soil_at(soil, names, kinds, u), None
    cbr = jnp.exp(u[..., 0])
    tables = tables_at_cbr(axis_tables, cbr.reshape(-1))
    index = jnp.arange(cbr.size, dtype=jnp.int32).reshape(cbr.shape)
    return index, (tables.nose, tables.main)


@functools.partial(jax.jit, static_argnames=("names", "kinds", "quantity", "with_speed", "options"))
def _sampled(ac, soil, u, inputs, axis_tables, *, names, kinds, quantity, with_speed, options):
    """The answers at the soils u (R, k), for every condition: leaves (R,) + the conditions' shape."""
    ndim = max((jnp.ndim(v) for v in jax.tree_util.tree_leaves(inputs)), default=0)
    surface, tables = _surface(soil, names, kinds, u, axis_tables)
    return _answer(quantity, with_speed, options, ac, _rows(surface, ndim), inputs, tables)[:3]


@functools.partial(jax.jit, static_argnames=("names", "kinds", "quantity", "with_speed", "options"))
def _tangent(ac, soil, u, direction, inputs, axis_tables, *, names, kinds, quantity, with_speed, options):
    """The answers at the soils u and their derivatives along ``direction`` (both (R,) + the
    conditions' shape + (k,)): forward mode through every gear solve (implicit function theorem)."""

    def value(t):
        surface, tables = _surface(soil, names, kinds, u + t * direction, axis_tables)
        v, can, status, exact = _answer(quantity, with_speed, options, ac, surface, inputs, tables)
        return v, (can, status, exact)

    v, dv, (can, status, exact) = jax.jvp(value, (jnp.asarray(0.0),), (jnp.asarray(1.0),), has_aux=True)
    return v, dv, can, status, exact


# -- the result ----------------------------------------------------------------------------------


class LinearCheck(enum.IntEnum):
    """Why a linear (delta-method) answer is or is not given (``Propagation.linear_check`` codes)."""

    OK = 0  #: the model is within LINEAR_TOLERANCE of its linearisation at +-3 sigma
    MEDIAN_FAILED = 1  #: the median soil itself has no answer (its status is not OK, or it cannot take off)
    CLIFF = 2  #: a soil 3 sigma along the gradient cannot take off (or has no answer): use Monte Carlo
    NONLINEAR = 3  #: the answer at +-3 sigma departs from the linear one by more than LINEAR_TOLERANCE
    #: the median's answer sits on a boundary whose sensitivity is not computed (a maximum weight
    #: limited by a tire or by the roll no longer reaching lift-off): use Monte Carlo
    NO_GRADIENT = 4


@dataclasses.dataclass(frozen=True, eq=False)
class Propagation:
    """The distribution of a takeoff answer over a ``SoilDistribution``, per case (NumPy arrays of
    the conditions' broadcast shape).

    ``mean``, ``std`` and the percentiles are of the soils that take off (distance quantities: an
    aircraft that cannot take off has no distance; ``p_can_take_off`` says how many). The
    percentiles are order statistics of all samples, so with 5 % that cannot take off P99 is inf.
    A linear answer that fails its check (``linear_check`` not OK) is NaN, never a number.
    """

    quantity: str
    method: str
    samples: int  #: Monte Carlo samples (0 for the linear method)
    units: str
    deterministic: np.ndarray  #: the answer at the median soil
    mean: np.ndarray
    std: np.ndarray
    mean_se: np.ndarray  #: Monte Carlo standard error of the mean (0 for the linear method)
    percentiles: dict  #: {50.0: P50, 90.0: P90, 99.0: P99}
    confidence: float
    #: distance: the distance not exceeded with probability ``confidence``; max_takeoff_weight: the
    #: weight that fits with that probability (the 1 - confidence quantile of the maximum weight)
    at_confidence: np.ndarray
    p_can_take_off: np.ndarray  #: max_takeoff_weight: P(some weight fits)
    p_can_take_off_se: np.ndarray  #: its Monte Carlo standard error sqrt(p (1 - p) / N)
    p_fits: np.ndarray  #: P(distance <= field_length_ft) (distance quantities; NaN without a field length)
    p_fits_se: np.ndarray
    p_overload: np.ndarray  #: P(a tire is overloaded on the sampled soil): counted as cannot take off
    status: np.ndarray  #: OK, or the code of samples that failed otherwise (NOT_CONVERGED, ...)
    sensitivities: dict | None = None  #: linear: {field: d answer / d field at the median}, physical units
    linear_check: np.ndarray | None = None  #: linear: ``LinearCheck`` codes
    nonlinearity: np.ndarray | None = None  #: linear: departure from the linearisation at +-3 sigma / 3 sigma

    def to_frame(self):
        """One row per case (the arrays broadcast together, flattened in C order): a pandas DataFrame
        with the answer's unit in the value columns' names (``mean_ft``, ``p90_lb``, ...)."""
        import pandas as pd

        u = {"ft": "_ft", "lb": "_lb"}.get(self.units, "")
        columns = {
            f"deterministic{u}": self.deterministic,
            f"mean{u}": self.mean,
            f"std{u}": self.std,
            f"mean_se{u}": self.mean_se,
            **{f"p{q:g}{u}": v for q, v in self.percentiles.items()},
            f"at_confidence{u}": self.at_confidence,
            "p_can_take_off": self.p_can_take_off,
            "p_can_take_off_se": self.p_can_take_off_se,
            "p_fits": self.p_fits,
            "p_fits_se": self.p_fits_se,
            "p_overload": self.p_overload,
            "status": self.status,
        }
        if self.linear_check is not None:
            columns["linear_check"] = self.linear_check
            columns["nonlinearity"] = self.nonlinearity
            columns.update({f"d_d_{p}": v for p, v in (self.sensitivities or {}).items()})
        arrays = np.broadcast_arrays(*(np.asarray(v) for v in columns.values()))
        return pd.DataFrame({k: a.ravel() for k, a in zip(columns, arrays)})


# -- propagate -----------------------------------------------------------------------------------


def _inputs(quantity, aircraft, soil, gross_weight_lb, speed_kt, altitude_ft, inflation_psi, conditions):
    """(aircraft floats, soil floats, inputs) checked eagerly against the entry's rules."""
    base = {"altitude_ft": ("altitude_ft", altitude_ft), "inflation_psi": ("inflation_psi", inflation_psi)}
    if quantity == "max_takeoff_weight":
        given = {"field_length_ft": ("field_length_ft", conditions.pop("field_length_ft")), **base}
        rules = MAX_WEIGHT_RULES
    elif quantity == "ground_roll" or speed_kt is not None:
        given = {
            "gross_weight_lb": ("gross_weight_lb", gross_weight_lb),
            "speed_kt": ("speed_kt", speed_kt),
            **base,
        }
        conditions.pop("screen_height_ft")
        rules = ROLL_RULES
    else:
        given = {"gross_weight_lb": ("gross_weight_lb", gross_weight_lb), **base}
        rules = DISTANCE_RULES
    given.update(given_conditions(conditions))
    ac, soil, inputs, _, _ = prepare("propagate", aircraft, soil, given, rules, "raise")
    return ac, soil, inputs


def propagate(
    quantity: str,
    distribution: SoilDistribution,
    *,
    aircraft,
    altitude_ft,
    inflation_psi,
    gross_weight_lb=None,
    speed_kt=None,
    field_length_ft=None,
    confidence: float = 0.9,
    method: str = "monte_carlo",
    samples: int = 4096,
    seed: int = 0,
    sampler: str = "random",
    screen_height_ft=50.0,
    isa_deviation_c=0.0,
    headwind_kt=0.0,
    slope_pct=0.0,
    basis: str = "screen",
    all_main_tires_drag: bool = True,
    speed_nodes: int = SPEED_NODES,
    lag_steps: int = LAG_STEPS,
    tables: CbrTables | None = None,
) -> Propagation:
    """The distribution of a takeoff answer when the soil is uncertain (Model A or Model B soils).

    Args:
        quantity: ``"ground_roll"`` (to lift-off at ``speed_kt``, true airspeed [kt]; as
            ``takeoff_ground_roll``), ``"distance"`` (to ``screen_height_ft``; ``takeoff_distance``),
            ``"can_take_off"`` (the roll reaches lift-off and the aircraft climbs: from the ground
            roll when ``speed_kt`` is given, else from the distance) or ``"max_takeoff_weight"``
            (the field-length-limited weight for ``field_length_ft``; ``max_takeoff_weight``).
        distribution: a ``SoilDistribution``.
        aircraft, altitude_ft [ft], inflation_psi [psi], gross_weight_lb [lb] (not for
            max_takeoff_weight), field_length_ft [ft] (max_takeoff_weight; for the distances it
            adds P(distance <= field_length_ft)), and the day's conditions: as the entry points
            named above. Every condition broadcasts; the results have the broadcast shape.
        confidence: in (0, 1), for ``at_confidence``.
        method: ``"monte_carlo"``: ``samples`` soils (``sampler`` ``"random"`` from ``seed``, or
            ``"sobol"``), the same for every condition (common random numbers); ``"linear"``: the
            delta method, mean = the answer at the median soil, variance g^T Sigma g with g the
            exact forward-mode gradient in the transformed parameters, checked at the soils
            +-3 sigma along the gradient, or along the covariance's principal axis where the
            gradient is zero (``linear_check``: NaN answers where it fails; ``NO_GRADIENT`` for a
            maximum weight limited by a tire or by lift-off, whose sensitivity is not computed).
        tables: Model B only: ``cbr_axis_tables`` built beforehand, to share them between calls
            (their nodes must span the distribution's ``cbr_support``; cases whose loads or
            inflation lie outside their grid are ``OUT_OF_TABLE``). Default: built for this call's
            weights (for max_takeoff_weight the aircraft's weight range) and inflations.

    Inputs are checked eagerly (a ValueError naming the field, the value and its range). Every
    sample soil is physical by construction; a sample whose gear solve fails is counted in
    ``status``, one whose tire is overloaded in ``p_overload`` (it cannot take off).
    """
    check_choice("quantity", quantity, QUANTITIES)
    check_choice("method", method, METHODS)
    if not isinstance(distribution, SoilDistribution):
        raise TypeError(f"distribution must be a SoilDistribution, got {type(distribution).__name__}")
    check_choice("basis", basis, BASES)
    confidence = float(np.asarray(as_float("confidence", confidence)))
    check_eager("confidence", confidence, Range(0.0, 1.0, lower_open=True, upper_open=True))
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, 200)
    lag_steps = check_int_option("lag_steps", lag_steps, 1, 64)
    weight_answer = quantity == "max_takeoff_weight"
    if weight_answer:
        if field_length_ft is None:
            raise ValueError("quantity='max_takeoff_weight' needs field_length_ft")
        if gross_weight_lb is not None or speed_kt is not None:
            raise ValueError(
                "quantity='max_takeoff_weight' does not use gross_weight_lb or speed_kt (it finds the weight)"
            )
    else:
        if gross_weight_lb is None:
            raise ValueError(f"quantity={quantity!r} needs gross_weight_lb")
        if quantity == "ground_roll" and speed_kt is None:
            raise ValueError("quantity='ground_roll' needs speed_kt (the lift-off true airspeed [kt])")
        if quantity == "distance" and speed_kt is not None:
            raise ValueError(
                "quantity='distance' does not use speed_kt (the aircraft's speed rule sets V_LOF)"
            )
    field = None
    if field_length_ft is not None:
        field = np.asarray(as_float("field_length_ft", field_length_ft), dtype=float)
        check_eager("field_length_ft", field, MAX_WEIGHT_RULES["field_length_ft"].allowed)
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    if weight_answer:
        conditions["field_length_ft"] = field
    model_b = distribution.model == "B"
    ac, soil, inputs = _inputs(
        quantity,
        aircraft,
        None if model_b else distribution.soil,
        gross_weight_lb,
        speed_kt,
        altitude_ft,
        inflation_psi,
        conditions,
    )
    shapes = [np.shape(v) for v in jax.tree_util.tree_leaves((ac, inputs))]
    shape = tuple(np.broadcast_shapes(*shapes))
    inputs = {k: jnp.broadcast_to(v, shape) for k, v in inputs.items()}
    axis_tables = None
    if tables is not None:
        if not model_b:
            raise ValueError(
                "tables: only a Model B distribution (from_readings / from_cbr) uses force tables"
            )
        if not isinstance(tables, CbrTables):
            raise TypeError(f"tables must be CbrTables (from cbr_axis_tables), got {type(tables).__name__}")
        nodes = np.asarray(tables.cbr_nodes)
        lo, hi = distribution.cbr_support
        if not (nodes[0] <= lo and hi <= nodes[-1]):
            raise ValueError(
                f"tables span CBR [{nodes[0]:g}, {nodes[-1]:g}]; the distribution's support "
                f"[{lo:.4g}, {hi:.4g}] must lie inside (build them with cbr_axis_tables(aircraft, lo, hi, ...))"
            )
        axis_tables = tables
    elif model_b:  # one set of force tables along the CBR axis serves every sample soil
        weights = (
            np.concatenate([np.ravel(ac.min_operating_weight_lb), np.ravel(ac.max_takeoff_weight_lb)])
            if weight_answer  # the tables must span the weight search, as max_takeoff_weight's do
            else np.asarray(inputs["gross_weight_lb"])
        )
        axis_tables = cbr_axis_tables(
            aircraft,
            *distribution.cbr_support,
            gross_weight_lb=weights,
            inflation_psi=np.asarray(inputs["inflation_psi"]),
        )
    statics = {
        "names": distribution.params,
        "kinds": distribution.transforms,
        "quantity": quantity,
        "with_speed": speed_kt is not None,
        "options": (bool(all_main_tires_drag), speed_nodes, lag_steps, basis),
    }
    distance_field = None if weight_answer else field  # the distances' field length: statistics only
    common = {
        "quantity": quantity,
        "units": "lb" if weight_answer else ("probability" if quantity == "can_take_off" else "ft"),
        "confidence": confidence,
    }
    if method == "monte_carlo":
        return _monte_carlo(
            distribution,
            ac,
            (soil, axis_tables),
            inputs,
            statics,
            shape,
            distance_field,
            common,
            samples,
            seed,
            sampler,
        )
    return _linear(distribution, ac, (soil, axis_tables), inputs, statics, shape, distance_field, common)


def _order_statistic(values, q, axis=0):
    """The q-quantile (0..1) of ``values`` along ``axis`` as an order statistic (NaN ignored, inf kept)."""
    return np.nanquantile(values, q, axis=axis, method="inverted_cdf")


def _chunk_rows(samples: int, cases: int) -> int:
    """Samples per compiled chunk: about CHUNK_LANES lanes, at most the next power of two of the
    samples (so small and large runs of one batch shape share few compiled programs)."""
    return max(1, min(CHUNK_LANES // max(cases, 1), 1 << max(0, samples - 1).bit_length()))


def _monte_carlo(dist, ac, ground, inputs, statics, shape, field, common, samples, seed, sampler):
    u = dist.sample_u(samples, seed=seed, sampler=sampler)
    rows = _chunk_rows(len(u), int(np.prod(shape)))
    out = []
    for start in range(0, len(u), rows):  # the edge: equal chunks (one compiled shape), the last padded
        chunk = u[start : start + rows]
        pad = rows - len(chunk)
        # row 0 of every chunk is the median soil (the deterministic answer, from the same program)
        chunk = np.concatenate([dist.center[None, :], chunk, np.repeat(chunk[-1:], pad, axis=0)])
        v, can, status = _sampled(ac, ground[0], jnp.asarray(chunk), inputs, ground[1], **statics)
        out.append([np.asarray(x)[: rows + 1 - pad] for x in (v, can, status)])
    deterministic = np.where(out[0][2][0] == Status.OK, out[0][0][0], np.nan)
    v, can, status = (np.concatenate([part[1:] for part in parts]) for parts in zip(*out))
    n = float(samples)
    ok = status == Status.OK
    overload = status == Status.OVERLOAD
    other = ~ok & ~overload
    weight_answer = common["quantity"] == "max_takeoff_weight"
    # The answer of every sample with one: an overloaded tire cannot take off (distance inf, weight 0).
    answered = np.where(ok, v, np.where(overload, 0.0 if weight_answer else np.inf, np.nan))
    can = ok & can
    p_can = can.mean(axis=0)
    finite = np.where(can & np.isfinite(answered), answered, np.nan)
    if common["quantity"] == "can_take_off":
        value = can.astype(float)
        mean, std = p_can, np.sqrt(p_can * (1 - p_can))
        mean_se = std / math.sqrt(n)
        percentiles = {q: _order_statistic(np.where(other, np.nan, value), q / 100) for q in PERCENTILES}
        at_confidence = _order_statistic(np.where(other, np.nan, value), 1 - common["confidence"])
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            count = np.sum(np.isfinite(finite), axis=0)
            mean = np.where(count > 0, np.nansum(finite, axis=0) / np.maximum(count, 1), np.nan)
            std = np.sqrt(
                np.where(
                    count > 1, np.nansum((finite - mean) ** 2, axis=0) / np.maximum(count - 1, 1), np.nan
                )
            )
            mean_se = std / np.sqrt(np.maximum(count, 1))
        percentiles = {q: _order_statistic(answered, q / 100) for q in PERCENTILES}
        q_conf = 1 - common["confidence"] if weight_answer else common["confidence"]
        at_confidence = _order_statistic(answered, q_conf)
    p_fits = np.full(shape, np.nan)
    if field is not None:  # field lengths broadcast against the conditions: p_fits has that shape
        out_shape = np.broadcast_shapes(shape, field.shape)
        lift = (len(v),) + (1,) * (len(out_shape) - len(shape)) + shape
        p_fits = np.mean(can.reshape(lift) & (answered.reshape(lift) <= field), axis=0)
    codes = np.where(other, status, 0)
    first_other = np.take_along_axis(codes, np.argmax(other, axis=0)[None], axis=0)[0]
    return Propagation(
        method="monte_carlo",
        samples=int(samples),
        deterministic=np.asarray(deterministic),
        mean=np.asarray(mean),
        std=np.asarray(std),
        mean_se=np.asarray(mean_se),
        percentiles={q: np.asarray(p) for q, p in percentiles.items()},
        at_confidence=np.asarray(at_confidence),
        p_can_take_off=np.asarray(p_can),
        p_can_take_off_se=np.sqrt(p_can * (1 - p_can) / n),
        p_fits=np.asarray(p_fits),
        p_fits_se=np.sqrt(p_fits * (1 - p_fits) / n),
        p_overload=overload.mean(axis=0),
        status=np.asarray(first_other, dtype=np.int32),
        **common,
    )


def _linear(dist, ac, ground, inputs, statics, shape, field, common):
    k = len(dist.params)
    rows = max(k, 2)
    u0 = dist.center
    cov = dist.covariance
    nd = len(shape)

    def full(x):  # (rows, k) -> (rows,) + shape + (k,)
        x = np.asarray(x, dtype=float).reshape((rows,) + (1,) * nd + (k,))
        return jnp.asarray(np.broadcast_to(x, (rows,) + shape + (k,)))

    eye = np.eye(k)[[min(i, k - 1) for i in range(rows)]]
    v, dv, can, status, exact = (
        np.asarray(x)
        for x in _tangent(
            ac, ground[0], full(np.tile(u0, (rows, 1))), full(eye), inputs, ground[1], **statics
        )
    )
    f0, can0, st0, exact0 = v[0], can[0], status[0], exact[0]
    g = np.moveaxis(dv[:k], 0, -1)  # shape + (k,): d answer / d u
    with np.errstate(invalid="ignore"):
        var = np.einsum("...i,ij,...j->...", g, cov, g)
    sigma = np.sqrt(np.maximum(var, 0.0))
    safe = np.where(sigma > 0, sigma, 1.0)[..., None]
    shift = CHECK_SIGMAS * np.einsum("ij,...j->...i", cov, g) / safe
    shift = np.where(np.isfinite(shift), shift, 0.0)
    # A zero gradient (a weight at the aircraft's maximum) has no direction to check along: check
    # along the covariance's principal axis instead, where any change at all is a departure.
    eig, vec = np.linalg.eigh(cov)
    principal = CHECK_SIGMAS * np.sqrt(max(float(eig[-1]), 0.0)) * vec[:, -1]
    shift = np.where((sigma > 0)[..., None], shift, principal)
    checks = np.broadcast_to(u0, (rows,) + shape + (k,)).copy()
    checks[0] = u0 + shift
    checks[1] = u0 - shift
    v2, _, can2, st2, _ = (
        np.asarray(x)
        for x in _tangent(
            ac, ground[0], jnp.asarray(checks), jnp.zeros_like(checks), inputs, ground[1], **statics
        )
    )
    weight_answer = common["quantity"] == "max_takeoff_weight"
    center_ok = (st0 == Status.OK) & can0 & np.isfinite(f0)
    ends_ok = (st2[:2] == Status.OK).all(axis=0) & can2[:2].all(axis=0) & np.isfinite(v2[:2]).all(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = np.stack([f0 + CHECK_SIGMAS * sigma, f0 - CHECK_SIGMAS * sigma])
        departure = np.max(np.abs(v2[:2] - expected), axis=0)
        flat = departure <= 1e-9 * np.maximum(np.abs(f0), 1.0)
        nonlinearity = np.where(
            sigma > 0, departure / (CHECK_SIGMAS * safe[..., 0]), np.where(flat, 0.0, np.inf)
        )
    check = np.select(
        [~center_ok, ~exact0, ~ends_ok, nonlinearity > LINEAR_TOLERANCE],
        [LinearCheck.MEDIAN_FAILED, LinearCheck.NO_GRADIENT, LinearCheck.CLIFF, LinearCheck.NONLINEAR],
        LinearCheck.OK,
    ).astype(np.int32)
    good = check == LinearCheck.OK
    nan = np.full(shape, np.nan)

    def given(x):
        return np.where(good, x, np.nan)

    from scipy.special import ndtr, ndtri  # the normal's CDF and quantile, at the edge

    z_conf = float(ndtri(common["confidence"]))
    if common["quantity"] == "can_take_off":
        mean, std = given(np.ones(shape)), given(np.zeros(shape))
        percentiles = {q: given(np.ones(shape)) for q in PERCENTILES}
        at_confidence = given(np.ones(shape))
    else:
        mean, std = given(f0), given(sigma)
        percentiles = {q: given(f0 + float(ndtri(q / 100)) * sigma) for q in PERCENTILES}
        at_confidence = given(f0 - z_conf * sigma if weight_answer else f0 + z_conf * sigma)
    p_fits = nan
    if field is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(sigma > 0, (field - f0) / safe[..., 0], np.where(field >= f0, np.inf, -np.inf))
        p_fits = given(ndtr(z))
    dpdu = np.array([float(_dforward(kind, u0[i])) for i, kind in enumerate(dist.transforms)])
    sensitivities = {
        p: np.where(center_ok & exact0, g[..., i] / dpdu[i], np.nan) for i, p in enumerate(dist.params)
    }
    return Propagation(
        method="linear",
        samples=0,
        deterministic=np.where(st0 == Status.OK, f0, np.nan),
        mean=mean,
        std=std,
        mean_se=given(np.zeros(shape)),
        percentiles=percentiles,
        at_confidence=at_confidence,
        p_can_take_off=given(np.ones(shape)),
        p_can_take_off_se=given(np.zeros(shape)),
        p_fits=p_fits,
        p_fits_se=np.where(np.isnan(p_fits), np.nan, 0.0),
        p_overload=given(np.zeros(shape)),
        status=np.where(st0 == Status.OVERLOAD, Status.OK, st0).astype(np.int32),
        sensitivities=sensitivities,
        linear_check=check,
        nonlinearity=np.asarray(nonlinearity),
        **common,
    )
