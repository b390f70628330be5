"""The one path from a public entry point's inputs to a vmapped, jitted function of one case.

Every aircraft answer (ground rolls, distances to the screen height, field-length-limited
weights) is a *lane*: a function of one case's aircraft, surface and operating inputs. This
module owns what they share:

* the operating conditions of every flight-manual chart (pressure altitude, ISA deviation,
  headwind, runway slope, tire inflation), their allowed ranges and safe substitutes;
* the eager boundary (type checks, errors naming the field, Model B force tables built for
  the weights asked, status codes turned into exceptions) in ``prepare`` and ``finish``;
* ``run_batched``, the jitted vmap that swaps an invalid case for a valid one (so that its lane
  costs no more than any other) and hands the lane its surface (``HardRunway``, Model A
  ``_Gears`` or Model B ``_TableGears``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from .._core.pytree import broadcast_batch, padded_batch
from .._core.status import Status, raise_on_status, raises_eagerly
from .._core.validate import (
    POSITIVE,
    Range,
    Rule,
    as_float,
    check_eager,
    fields_ok,
    floats,
    is_concrete,
    substitute,
)
from ..model_a._equilibrium import check_bekker_soil
from ..model_a._params import BekkerSoil
from ..model_b._layer import ViscoelasticSoil
from ..model_b._soiltable import GearTables, gear_tables
from ._aircraft import Aircraft, aircraft_valid_mask, check_aircraft, load_aircraft
from ._atmosphere import ALTITUDE_RANGE, ISA_DEVIATION_RANGE
from ._gear import _gears, _hard_runway, _table_gears
from ._surface import SURFACE_RULES, default_surface_inputs, resolve_surface

#: Headwind components the model covers [kt] (negative: tailwind). Flight manuals chart tailwinds
#: to 10-15 kt; the wider range leaves room for carrier-style wind over the deck.
HEADWIND_RANGE = Range(-30.0, 60.0)
#: Runway slopes the model covers [%] (uphill positive); Eq. 24's W sin(slope) is taken as W slope.
SLOPE_RANGE = Range(-20.0, 20.0)

#: The operating conditions every answer shares: allowed range and the safe value of an invalid lane.
CONDITION_RULES = {
    "altitude_ft": Rule(ALTITUDE_RANGE, 0.0),
    "inflation_psi": Rule(POSITIVE, 60.0),
    "isa_deviation_c": Rule(ISA_DEVIATION_RANGE, 0.0),
    "headwind_kt": Rule(HEADWIND_RANGE, 0.0),
    "slope_pct": Rule(SLOPE_RANGE, 0.0),
}

Ground = BekkerSoil | ViscoelasticSoil | GearTables | None


def with_defaults(inputs: dict, *, hard_runway: bool, **defaults) -> dict:
    """``inputs`` with the conditions left out at the standard day, no wind and a level field, the
    braking of the default surface (``hard_runway`` or ``sand``, ``_surface``) and the other
    ``defaults`` given (e.g. the screen height): the batched entries' inputs."""
    day = {k: 0.0 for k in CONDITION_RULES if k != "inflation_psi"}
    return {**day, **default_surface_inputs(hard_runway), **defaults, **inputs}


def given_conditions(conditions: dict) -> dict:
    """Conditions as entries of an entry point's ``given``: key -> (the caller's name, value); the
    surface's braking fields are named ``surface.<field>``."""
    return {k: (f"surface.{k}" if k in SURFACE_RULES else k, v) for k, v in conditions.items()}


def landing_surface(surface, soil) -> dict:
    """The braking conditions of a landing on ``soil`` with ``surface`` (``resolve_surface``)."""
    s = resolve_surface(surface, hard_runway=soil is None)
    return {k: getattr(s, k) for k in SURFACE_RULES}


def day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct) -> dict:
    """The screen height and the day's conditions of a field answer, keyed by their rules."""
    return {
        "screen_height_ft": screen_height_ft,
        "isa_deviation_c": isa_deviation_c,
        "headwind_kt": headwind_kt,
        "slope_pct": slope_pct,
    }


@functools.cache
def _safe_aircraft():
    """The bundled C-130E: a valid case substituted for an invalid aircraft under jit."""
    return jax.tree_util.tree_map(float, load_aircraft("c130e_reference"))


@functools.partial(jax.jit, static_argnames=("lane", "rules", "all_main", "options", "builds_gears"))
def run_batched(
    aircraft: Aircraft, soil, inputs: dict, tables=None, *, lane, rules, all_main, options, builds_gears=False
):
    """``lane`` on every case of the broadcast of ``aircraft``, ``soil`` and ``inputs``, vmapped.

    ``rules`` is a tuple of (name, Rule) pairs naming every key of ``inputs``. The surface is
    ``soil`` None (hard runway), a ``BekkerSoil`` (Model A) or, with ``tables`` = (nose, main)
    ``ForceTable``s with a leading soil axis K, an int32 index per case into them (Model B).
    ``lane(ac, gears, x, ok, options)`` gets the case's aircraft, surface, safe inputs (``x``,
    valid values everywhere) and validity ``ok``, and returns its (masked) result. With
    ``builds_gears`` the lane gets, in place of the surface at ``x["inflation_psi"]``, the function
    inflation -> surface (one pressure for both gears, or (2,) nose and main [psi]; ``frozen=True``:
    differentiable in the inflation only): for a lane that varies the inflation itself.
    """
    rules = dict(rules)
    safe_ac = _safe_aircraft()

    def one(ac, soil, inputs):
        ok = fields_ok(rules, **inputs)
        ac_ok = aircraft_valid_mask(ac)
        ok = ok & ac_ok
        ac = jax.tree_util.tree_map(lambda x, s: jnp.where(ac_ok, x, s), ac, safe_ac)
        x = substitute(rules, ok, **inputs)

        def surface_at(inflation_psi, frozen=False):
            # frozen: no gradients but the inflation's (a lane's search over the inflation)
            a, s, t = (
                jax.tree_util.tree_map(jax.lax.stop_gradient, (ac, soil, tables))
                if frozen
                else (ac, soil, tables)
            )
            if t is None and s is None:
                main_psi = jnp.broadcast_to(inflation_psi, (2,))[1]
                return _hard_runway(a, main_psi)
            if t is None:
                return _gears(a, s, inflation_psi, all_main)
            nose, main = (jax.tree_util.tree_map(lambda v: v[s], tab) for tab in t)
            return _table_gears(a, nose, main, inflation_psi, all_main)

        if builds_gears:
            return lane(ac, surface_at, x, ok, options)
        if tables is None:
            gears = surface_at(x["inflation_psi"])
        else:  # an invalid lane reads its tables at a node (the substitute may lie outside them)
            first_node = tables[1].inflation_nodes_psi[soil, 0]
            gears = surface_at(jnp.where(ok, inputs["inflation_psi"], first_node))
        return lane(ac, gears, x, ok, options)

    return broadcast_batch(jax.vmap(one), aircraft, soil, inputs)


def prepare(entry: str, aircraft, soil, given: dict, rules: dict, on_error: str, table_weights=None):
    """The eager boundary of an entry point: (aircraft as floats, soil or soil index, inputs, tables, eager).

    ``given`` maps each rule key to (the caller's name for it, value). Inputs become float arrays
    (a TypeError naming a non-number). Called eagerly with ``on_error="raise"``, every field
    outside its range is a ValueError naming it (aircraft and soil fields too). A
    ``ViscoelasticSoil`` is turned into force tables for ``table_weights`` (default: the gross
    weights) and the inflations, which must then be concrete.
    """
    raises = raises_eagerly(on_error)
    if not isinstance(aircraft, Aircraft):
        raise TypeError(f"aircraft must be an Aircraft (see load_aircraft), got {type(aircraft).__name__}")
    if soil is not None and not isinstance(soil, (BekkerSoil, ViscoelasticSoil, GearTables)):
        raise TypeError(
            "soil must be a BekkerSoil (Model A), a ViscoelasticSoil or GearTables (Model B) or "
            f"None (hard runway), got {type(soil).__name__}"
        )
    inputs = {key: as_float(name, value) for key, (name, value) in given.items()}
    ac = floats("aircraft", aircraft)
    eager = raises and is_concrete(ac, inputs)
    if eager:
        check_aircraft(aircraft)
        for key, (name, _) in given.items():
            check_eager(name, inputs[key], rules[key].allowed)
    tables = None
    if isinstance(soil, BekkerSoil):
        soil = floats("soil", soil)
        if eager and is_concrete(soil):
            check_bekker_soil(soil, (aircraft.nose_width_in, aircraft.main_width_in))
    elif soil is not None:
        if isinstance(soil, ViscoelasticSoil):
            weights = inputs.get("gross_weight_lb") if table_weights is None else table_weights
            inflations = inputs["inflation_psi"]
            if weights is None or not is_concrete(weights, inflations):
                raise TypeError(
                    f"{entry}: with a ViscoelasticSoil the weights and inflations must be concrete (they "
                    "size the force tables); build them with gear_tables() and pass those instead"
                )
            # gear_tables checks the soil (always: the tables are built from it, whatever on_error says).
            soil = gear_tables(aircraft, soil, gross_weight_lb=weights, inflation_psi=inflations)
        tables = (soil.nose, soil.main)
        soil = jnp.zeros((), jnp.int32)  # one soil: index 0 of the tables
    return ac, soil, inputs, tables, eager


def padded_call(batched: Callable, aircraft, soil, inputs: dict, tables, **static):
    """``batched(aircraft, soil, inputs, tables, **static)`` on the canonical padded batch of the cases
    (``padded_batch``: one compiled program per bucket of batch sizes), shaped back like the broadcast."""
    (aircraft, soil, inputs), unpad = padded_batch(aircraft, soil, inputs)
    return unpad(batched(aircraft, soil, inputs, tables, **static))


def finish(entry: str, out, eager: bool, detail: Callable | None = None):
    """``out``, after raising the first bad case's StatusError when called eagerly with on_error='raise'."""
    if eager and is_concrete(out.status):
        raise_on_status(entry, out.status, detail or roll_detail)
    return out


#: An eager call checks every input field first, so a case that is still INVALID_INPUT is one whose
#: wind leaves the aircraft no positive ground speed at lift-off or touchdown (its speed is derived).
WIND_DETAIL = (
    "headwind_kt is at least the lift-off or touchdown airspeed of this case: the ground speed "
    "airspeed - headwind_kt must be > 0"
)


def roll_detail(code, idx):
    """What a bad ground-roll case means, for the eager error."""
    return {
        Status.INVALID_INPUT: WIND_DETAIL,
        Status.OUT_OF_TABLE: "needs Model B soil forces outside its force tables (a tire load above the grid, "
        "or an overloaded tire at a grid node)",
        Status.OVERLOAD: "a tire is overloaded on this soil: its load exceeds what it carries before its "
        "deflection limit",
        Status.NOT_CONVERGED: "the gear solve did not converge",
    }.get(code)
