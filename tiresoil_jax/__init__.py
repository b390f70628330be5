"""tiresoil_jax: aircraft tires on unprepared soil, vectorised in JAX.

Model A (Bekker sinkage + dynamic soil pressure on a flattening tire) is
available as pure, jit/vmap-able, differentiable functions of parameter
pytrees; ``tire_equilibrium`` is the batched public entry point.

Importing it changes two process-wide settings, both stated first in the README's
"Using it from Python" with their opt-outs: float64 is enabled
(``TIRESOIL_JAX_ENABLE_X64=0`` before importing keeps JAX's float32 default), and
two XLA:CPU flags are added to XLA_FLAGS, a scheduler one and a code-generation one
(``TIRESOIL_JAX_KEEP_XLA_FLAGS=1`` leaves XLA_FLAGS alone). Nothing else global is
touched: plots never select a matplotlib backend.
"""

import os as _os

# Two XLA:CPU flags, each appended to XLA_FLAGS unless the user has set it. They must be set
# before the backend starts, so importing tiresoil_jax before running any JAX computation
# applies them; TIRESOIL_JAX_KEEP_XLA_FLAGS=1 leaves XLA_FLAGS alone.
# - The concurrency-optimised scheduler intermittently deadlocks its thread pool on the
#   Model B kernel graphs (many independent vmapped branches) on a 2-core machine: 0 of 5
#   runs finished without the flag, 9 of 9 with it (see benchmarks/README.md).
# - The MLIR fusion emitters spend most of a Model A / Model B program's compile time on its
#   ~1,000 fused kernels; the elemental emitters compile the same programs 25-35 % faster
#   and run them as fast (benchmarks/README.md). (Per-program ``compiler_options`` would
#   keep it out of the user's programs, but JAX refuses them on a jit nested in another,
#   which is how every public function is used inside a user's jit.)
_FLAGS = (
    "--xla_cpu_enable_concurrency_optimized_scheduler=false",
    "--xla_cpu_use_fusion_emitters=false",
)
if _os.environ.get("TIRESOIL_JAX_KEEP_XLA_FLAGS", "0") != "1":
    for _flag in _FLAGS:
        if _flag.split("=")[0] not in _os.environ.get("XLA_FLAGS", ""):
            _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " " + _flag).strip()

import jax as _jax

if _os.environ.get("TIRESOIL_JAX_ENABLE_X64", "1") != "0":
    _jax.config.update("jax_enable_x64", True)

from ._core.pytree import replace
from ._core.status import (
    InvalidInputError,
    NotConvergedError,
    OutOfTableError,
    OverloadError,
    Status,
    StatusError,
    status_message,
)
from ._core.units import dynamic_pressure_psi
from ._version import __version__
from .analysis._calibrate import (
    CalibrationResult,
    MeasurementError,
    calibrate,
    load_measurements,
    synthetic_measurements,
)
from .analysis._sweep import (
    DEFAULT_SWEEP,
    SweepConfigError,
    SweepOutputError,
    load_config,
    plot_sweep,
    read_sweep,
    summarize_sweep,
    sweep,
)
from .analysis._uncertainty import LinearCheck, Propagation, SoilDistribution, propagate
from .model_a._bekker import (
    SoilForces,
    arc_from_flat,
    bekker_integral,
    critical_speed_kt,
    dynamic_forces,
    flat_depth_in,
    soil_forces,
    static_forces,
)
from .model_a._equilibrium import TireEquilibrium, tire_equilibrium
from .model_a._params import BekkerSoil, Tire
from .model_a._presets import BEKKER_SOIL_DESCRIPTIONS, BEKKER_SOILS, bekker_soil
from .model_b._cbraxis import CbrTables, cbr_axis_tables
from .model_b._contact import (
    RollingContact,
    rolling_contact,
    rolling_contact_at_height,
    rut_depth_in,
    soil_profile_in,
)
from .model_b._layer import (
    VISCOELASTIC_SOILS,
    ViscoelasticSoil,
    elastic_soil,
    element_kernels,
    point_kernels,
    surface_compliance,
    viscoelastic_soil,
)
from .model_b._soiltable import ForceTable, GearTables, aircraft_spring_tires, force_table, gear_tables
from .model_b._springtire import SpringTire, fit_spring_constants, pi_tire, pressure_area_tire, rigid_load_lb
from .model_b._strength import (
    cbr_from_cone_index,
    cone_index,
    cone_index_curve,
    soil_from_cbr,
    thickness_from_cone_index,
)
from .vehicle._aircraft import Aircraft, bundled_aircraft_names, load_aircraft
from .vehicle._atmosphere import Atmosphere, isa
from .vehicle._enginefail import (
    Dominated,
    EngineFailure,
    accelerate_go,
    accelerate_stop,
    balanced_field_length,
)
from .vehicle._fielddist import (
    LandingDistance,
    TakeoffDistance,
    climb_gradient,
    landing_air_distance,
    landing_distance,
    stall_speed_kt,
    takeoff_air_distance,
    takeoff_distance,
)
from .vehicle._gear import GearState, gear_equilibrium, thrust_lbf
from .vehicle._groundroll import (
    MARGINAL_ACCEL_G,
    GroundRoll,
    landing_braking,
    landing_ground_roll,
    takeoff_ground_roll,
)
from .vehicle._inflation import InflationLimit, OptimalInflation, optimal_inflation, tire_inflation_range
from .vehicle._maxweight import LimitedBy, MaxWeight, max_landing_weight, max_takeoff_weight
from .vehicle._surface import Surface, named_surface, surface_descriptions, surface_names

__all__ = [
    "BEKKER_SOILS",
    "BEKKER_SOIL_DESCRIPTIONS",
    "DEFAULT_SWEEP",
    "MARGINAL_ACCEL_G",
    "VISCOELASTIC_SOILS",
    "Aircraft",
    "Atmosphere",
    "BekkerSoil",
    "CalibrationResult",
    "CbrTables",
    "Dominated",
    "EngineFailure",
    "ForceTable",
    "GearState",
    "GearTables",
    "GroundRoll",
    "InflationLimit",
    "InvalidInputError",
    "LandingDistance",
    "LimitedBy",
    "LinearCheck",
    "MaxWeight",
    "MeasurementError",
    "NotConvergedError",
    "OptimalInflation",
    "OutOfTableError",
    "OverloadError",
    "Propagation",
    "RollingContact",
    "SoilDistribution",
    "SoilForces",
    "SpringTire",
    "Status",
    "StatusError",
    "Surface",
    "SweepConfigError",
    "SweepOutputError",
    "TakeoffDistance",
    "Tire",
    "TireEquilibrium",
    "ViscoelasticSoil",
    "__version__",
    "accelerate_go",
    "accelerate_stop",
    "aircraft_spring_tires",
    "arc_from_flat",
    "balanced_field_length",
    "bekker_integral",
    "bekker_soil",
    "bundled_aircraft_names",
    "calibrate",
    "cbr_axis_tables",
    "cbr_from_cone_index",
    "climb_gradient",
    "cone_index",
    "cone_index_curve",
    "critical_speed_kt",
    "dynamic_forces",
    "dynamic_pressure_psi",
    "elastic_soil",
    "element_kernels",
    "fit_spring_constants",
    "flat_depth_in",
    "force_table",
    "gear_equilibrium",
    "gear_tables",
    "isa",
    "landing_air_distance",
    "landing_braking",
    "landing_distance",
    "landing_ground_roll",
    "load_aircraft",
    "load_config",
    "load_measurements",
    "max_landing_weight",
    "max_takeoff_weight",
    "named_surface",
    "optimal_inflation",
    "pi_tire",
    "plot_sweep",
    "point_kernels",
    "pressure_area_tire",
    "propagate",
    "read_sweep",
    "replace",
    "rigid_load_lb",
    "rolling_contact",
    "rolling_contact_at_height",
    "rut_depth_in",
    "soil_forces",
    "soil_from_cbr",
    "soil_profile_in",
    "stall_speed_kt",
    "static_forces",
    "status_message",
    "summarize_sweep",
    "surface_compliance",
    "surface_descriptions",
    "surface_names",
    "sweep",
    "synthetic_measurements",
    "takeoff_air_distance",
    "takeoff_distance",
    "takeoff_ground_roll",
    "thickness_from_cone_index",
    "thrust_lbf",
    "tire_equilibrium",
    "tire_inflation_range",
    "viscoelastic_soil",
]
