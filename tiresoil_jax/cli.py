"""The ``tiresoil`` command line (I/O lives here, never in the jitted physics)."""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tomllib

import jax.numpy as jnp
import numpy as np

from . import __version__
from ._core.status import Status, status_message
from .analysis._frames import equilibrium_frame
from .model_a._equilibrium import tire_equilibrium
from .model_a._params import Tire
from .model_a._presets import BEKKER_SOIL_DESCRIPTIONS, BEKKER_SOILS, bekker_soil

# The C-130-class main tire, 56x20.00-20 (spec 04-reference-data.md), at the paper's pressures.
_MAIN_TIRE = {"radius_in": 28.0, "width_in": 20.0, "inflation_psi": 60.0, "carcass_psi": 6.0}
# ~135,000 lb gross with about 90 % on the four main tires.
_MAIN_LOAD_LB = 30000.0


def _add_case_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("tire (default: C-130-class 56x20.00-20 main tire at the paper's pressures)")
    g.add_argument(
        "--radius-in", type=float, default=_MAIN_TIRE["radius_in"], help="tire radius r [in] (%(default)s)"
    )
    g.add_argument(
        "--width-in", type=float, default=_MAIN_TIRE["width_in"], help="footprint width b [in] (%(default)s)"
    )
    g.add_argument(
        "--inflation-psi",
        type=float,
        default=_MAIN_TIRE["inflation_psi"],
        help="inflation p_i [psi] (%(default)s)",
    )
    g.add_argument(
        "--carcass-psi",
        type=float,
        default=_MAIN_TIRE["carcass_psi"],
        help="carcass pressure p_c [psi] (%(default)s)",
    )
    g.add_argument(
        "--max-deflection-in",
        type=float,
        default=None,
        help="bottoming deflection [in] (default 0.9 x width)",
    )
    s = p.add_argument_group("soil")
    s.add_argument(
        "--soil", default="paper_sand", choices=sorted(BEKKER_SOILS), help="named Bekker soil (%(default)s)"
    )
    c = p.add_argument_group("load")
    c.add_argument(
        "--load-lb", type=float, default=_MAIN_LOAD_LB, help="vertical load per tire [lb] (%(default)s)"
    )


def _tire(args) -> Tire:
    return Tire(args.radius_in, args.width_in, args.inflation_psi, args.carcass_psi, args.max_deflection_in)


def _cmd_demo(args) -> int:
    from .plots import subplots

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tire, soil = _tire(args), bekker_soil(args.soil)
    speeds = jnp.linspace(0.0, args.max_speed_kt, args.points)
    result = tire_equilibrium(tire, soil, args.load_lb, speeds)
    frame = equilibrium_frame(
        result,
        soil=args.soil,
        radius_in=args.radius_in,
        width_in=args.width_in,
        inflation_psi=args.inflation_psi,
        carcass_psi=args.carcass_psi,
        load_lb=args.load_lb,
        speed_kt=np.asarray(speeds),
    )
    csv = out / "model_a_drag_vs_speed.csv"
    frame.to_csv(csv, index=False)
    cols = [
        "speed_kt",
        "drag_lb",
        "sinkage_in",
        "deflection_in",
        "theta_rad",
        "dtheta_rad",
        "flattened",
        "above_critical",
    ]
    step = max(1, len(frame) // 16)
    print(
        f"Model A: {args.load_lb:g} lb on a {args.radius_in:g} x {args.width_in:g} in tire at "
        f"{args.inflation_psi:g} + {args.carcass_psi:g} psi, soil {args.soil}"
    )
    print(frame[cols].iloc[::step].to_string(index=False, float_format=lambda x: f"{x:10.4f}"))

    fig, (ax1, ax2) = subplots(2, 1, figsize=(7, 7), sharex=True)
    ax1.plot(frame.speed_kt, frame.drag_lb, color="C0")
    ax1.set_ylabel("soil drag F_x [lb]")
    ax2.plot(frame.speed_kt, frame.sinkage_in, color="C1", label="sinkage (rut depth)")
    ax2.plot(frame.speed_kt, frame.deflection_in, color="C2", label="tire deflection")
    ax2.set_ylabel("[in]")
    ax2.set_xlabel("ground speed [kt]")
    ax2.legend()
    crit = frame[frame.above_critical]
    if len(crit):
        for ax in (ax1, ax2):
            ax.axvline(crit.speed_kt.iloc[0], color="grey", ls="--", lw=0.8)
        ax1.annotate(
            "whole arc at the pressure cap (V >= V_cr)",
            (crit.speed_kt.iloc[0], crit.drag_lb.iloc[0]),
            textcoords="offset points",
            xytext=(-220, -30),
            fontsize=8,
        )
    ax1.set_title(f"Model A, {args.soil}: {args.load_lb:g} lb per tire, p_i = {args.inflation_psi:g} psi")
    fig.tight_layout()
    png = out / "model_a_drag_vs_speed.png"
    fig.savefig(png, dpi=120)
    print(f"\nwrote {csv}\nwrote {png}")
    return 0


def _cmd_soils(args) -> int:
    from .model_b._layer import VISCOELASTIC_SOILS

    print("Model A (Bekker): --soil NAME")
    # the column names are the BekkerSoil fields, the units those of their names
    print(f"{'name':23s} {'k_c':>10s} {'k_phi':>10s} {'n':>5s} {'density_slug_ft3':>16s}  description")
    print(f"{'':23s} {'lb/in^n+1':>10s} {'lb/in^n+2':>10s} {'':>5s} {'slug/ft^3':>16s}")
    for name, s in BEKKER_SOILS.items():
        print(
            f"{name:23s} {s.k_c:10.4g} {s.k_phi:10.4g} {s.n:5.2f} {s.density_slug_ft3:16.2f}  "
            f"{BEKKER_SOIL_DESCRIPTIONS[name]}"
        )
    print("\nModel B (viscoelastic layer): --soil NAME, or --soil cbr:N for N in [2, 6] (soil_from_cbr)")
    print(f"{'name':8s} {'E_psi':>8s} {'G_psi':>8s} {'nu':>5s} {'thickness_in':>12s}  description")
    print(f"{'':8s} {'psi':>8s} {'psi':>8s} {'':>5s} {'in':>12s}")
    for name, s in VISCOELASTIC_SOILS.items():
        print(
            f"{name:8s} {float(s.E_psi):8.0f} {float(s.G_psi):8.0f} {float(s.nu):5.2f} {float(s.thickness_in):12.1f}"
            f"  the paper's cone-index {name[2:]} soil"
        )
    return 0


def _cmd_equilibrium(args) -> int:
    result = tire_equilibrium(_tire(args), bekker_soil(args.soil), args.load_lb, args.speed_kt)
    print(
        f"Model A tire equilibrium on {args.soil}: {args.load_lb:g} lb at {args.speed_kt:g} kt, "
        f"p_i = {args.inflation_psi:g} psi"
    )
    for name, value in result._asdict().items():
        v = np.asarray(value)
        if name == "status":
            text = f"{Status(int(v))} ({status_message(v)})"
        elif v.dtype == bool:
            text = "yes" if bool(v) else "no"
        else:  # 6 significant digits: the solver's tolerance, not its rounding noise
            text = f"{float(v):.6g}"
        print(f"{name:20s} {text}")
    return 0 if int(result.status) == 0 else 1


def _cmd_aircraft(args) -> int:
    from .vehicle._aircraft import _data_dir, bundled_aircraft_names

    print("bundled aircraft (--aircraft NAME, the sweep's aircraft, the measurements' aircraft column):")
    for name in bundled_aircraft_names():
        doc = tomllib.loads((_data_dir() / f"{name}.toml").read_text())
        print(f"  {name:20s} {doc.get('description', '')}")
    print("or the path of an aircraft TOML file (data/c130e_reference.toml shows every field)")
    return 0


def _cmd_reproduce_pi(args) -> int:
    from .reproduce import _pi

    default = {
        "pi-drag-sinkage": "out/pi_drag_sinkage.csv",
        "pi-contact": "out/pi_contact.csv",
        "pi-cone-index": "out/pi_cone_index.csv",
    }[args.what]
    out = pathlib.Path(args.out or default)
    out.parent.mkdir(parents=True, exist_ok=True)
    png = out.with_suffix(".png")
    if args.what == "pi-drag-sinkage":
        frame = _pi.drag_sinkage_sweep(points=args.points, springs=args.springs)
        _pi.plot_drag_sinkage(frame, png)
        summary = []
        for name, g in frame.groupby("soil", sort=False):
            low = g[(g.speed_ratio >= 0.1) & (g.speed_ratio <= 0.7)]
            summary.append(
                {
                    "soil": name,
                    "min drag ratio (0.1-0.7)": low.drag_ratio.min(),
                    "drag peak at V/V_s": g.speed_ratio.iloc[int(np.argmax(g.drag_ratio.values))],
                    "peak drag ratio": g.drag_ratio.max(),
                    "sinkage peak at V/V_s": g.speed_ratio.iloc[int(np.argmax(g.sinkage_ratio.values))],
                    "peak sinkage ratio": g.sinkage_ratio.max(),
                    "failed cases": int((g.status != 0).sum()),
                }
            )
        import pandas as pd

        print(pd.DataFrame(summary).to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    elif args.what == "pi-contact":
        frame, result, profile = _pi.contact_cases(springs=args.springs)
        _pi.plot_contact(frame, result, profile, png)
        pd_profile = pathlib.Path(str(out.with_suffix("")) + "_profile.csv")
        import pandas as pd

        prof = pd.DataFrame(profile[1].T, columns=[f"z_in_at_{r:g}" for r in frame.speed_ratio])
        prof.insert(0, "x_in", profile[0])
        prof.to_csv(pd_profile, index=False)
        print(f"wrote {pd_profile}")
        print(frame.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    else:
        frame = _pi.cone_index_table()
        _pi.plot_cone_index(frame, png)
        print(frame.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    frame.to_csv(out, index=False)
    print(f"\nwrote {out}\nwrote {png}")
    return 0


def _cmd_reproduce(args) -> int:
    from .reproduce import _lockheed

    if args.what.startswith("pi-"):
        return _cmd_reproduce_pi(args)
    if args.what == "lockheed-calibration":
        out = pathlib.Path(args.out or "out/c130e_reference_calibration.toml")
        out.parent.mkdir(parents=True, exist_ok=True)
        path, _fitted, _residuals = _lockheed.run_calibration(out)
        print(path.read_text())
        print(
            f"wrote {path} (copy it to data/{_lockheed.CALIBRATION_FILE} to make it the bundled calibration)"
        )
        return 0
    out = pathlib.Path(args.out or "out/lockheed_tables.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    frame = _lockheed.reproduce_tables()
    frame.to_csv(out, index=False)
    png = out.with_suffix(".png")
    _lockheed.plot_tables(frame, png)
    calibrated = (_lockheed._data_dir() / _lockheed.CALIBRATION_FILE).is_file()
    if not calibrated:
        print(
            "NOTE: no stored no-soil calibration yet; the aircraft uses the [estimate] values of "
            "data/c130e_reference.toml, so the no-soil column is not expected to match the paper.\n"
        )
    wide = frame.pivot_table(
        index=["table", "altitude_ft", "weight_condition"],
        columns="with_soil",
        values="ground_roll_ft",
        sort=False,
    )
    wide.columns = ["no_soil_ft", "with_soil_ft"]
    paper = (
        frame[~frame.with_soil].set_index(["table", "altitude_ft", "weight_condition"]).paper_ground_roll_ft
    )
    wide["paper_no_soil_ft"] = paper
    wide["no_soil_vs_paper_%"] = 100 * (wide.no_soil_ft / wide.paper_no_soil_ft - 1)
    print(wide.to_string(float_format=lambda x: f"{x:9.1f}"))
    print(f"\nwrote {out}\nwrote {png}")
    return 0


def _cmd_calibrate(args) -> int:
    import warnings

    from .analysis._calibrate import calibrate

    params = None if args.params is None else tuple(p.strip() for p in args.params.split(",") if p.strip())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = calibrate(
            args.measurements,
            soil_model=args.soil_model,
            params=params,
            initial=args.initial_soil,
            max_iterations=args.max_iterations,
        )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fit.to_json(out)
    png = fit.plot(out.with_suffix(".png"))
    print(fit.headline)
    for name, value in fit.params.items():
        print(
            f"{name:18s} {value:12.6g} +- {fit.std_errors[name]:.3g}"
            + ("" if fit.identifiable[name] else "   NOT IDENTIFIABLE")
        )
    res = fit.residuals.relative_residual
    print(
        f"{len(res)} runs; rms relative residual {float((res**2).mean() ** 0.5):.3%}; "
        f"{fit.iterations} iterations ({fit.message})"
    )
    for w in caught:
        print(f"WARNING: {w.message}", file=sys.stderr)
    print(f"wrote {out}\nwrote {png}")
    # 1: not converged (max_iterations reached, line search failed); 3: converged but not identifiable
    return 1 if not fit.converged else (3 if not all(fit.identifiable.values()) else 0)


def _compilation_cache() -> str | None:
    """Use JAX's persistent compilation cache for the CLI (TIRESOIL_JAX_CACHE_DIR; empty disables)."""

    import jax

    path = os.environ.get(
        "TIRESOIL_JAX_CACHE_DIR", str(pathlib.Path.home() / ".cache" / "tiresoil_jax" / "xla")
    )
    if not path:
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return path


def _host_devices(count: int | None) -> int | None:
    """Split the CPU into ``count`` JAX devices (default: one per core) so that the sweep's sharded batch
    uses every core: XLA:CPU runs a vmapped while-loop on one thread per device. Public route:
    ``jax_num_cpu_devices``, which JAX accepts only before its backend starts (None is returned then,
    and when XLA_FLAGS already forces a device count)."""

    import jax

    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return None
    if count is None:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if count and count > 1:
        try:
            jax.config.update("jax_num_cpu_devices", count)
        except RuntimeError:  # the backend already started (e.g. main() called in a running session)
            return None
    return count


def _cmd_sweep(args) -> int:
    import time
    import warnings

    from .analysis._sweep import (
        COLLECT_LIMIT,
        case_count,
        default_config_toml,
        load_config,
        plot_sweep,
        summarize_sweep,
        sweep,
    )
    from .analysis._tablecache import default_cache_dir

    if args.write_config:
        path = pathlib.Path(args.write_config)
        if path.exists():
            raise ValueError(f"--write-config {path}: exists; give a new file name")
        path.write_text(default_config_toml())
        print(f"wrote {path} (the default sweep; edit it, then: tiresoil sweep {path} --out DIR)")
        return 0
    cfg = load_config(args.config)  # fails on a bad config before anything is computed
    if args.chunk_size is not None:
        cfg = load_config({**cfg, "run": {**cfg["run"], "chunk_size": args.chunk_size}})
    _host_devices(args.host_devices)
    _compilation_cache()  # a second run of a sweep skips its compiles
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        # Notes (e.g. the part of a Model B grid with no contact equilibrium) print as they arise.
        warnings.simplefilter("always")
        warnings.showwarning = lambda message, *_a, **_k: print(f"note: {message}", file=sys.stderr)
        # Above COLLECT_LIMIT cases nothing holds the whole sweep: the summary and the plots stream its parts.
        total = case_count(cfg)
        big = total > COLLECT_LIMIT
        frame = sweep(
            cfg,
            args.out,
            quiet=args.quiet,
            max_chunks=args.max_chunks,
            collect=not big,
            table_cache=default_cache_dir(),
        )
    dt = time.perf_counter() - t0
    out = pathlib.Path(args.out)
    source = out if big else frame
    summary = summarize_sweep(source)
    n, ok = int(summary["cases"].sum()), int(summary["ok"].sum())
    pngs = plot_sweep(source, out) if n else []
    print(f"{n} cases in {out / 'cases'} ({ok} ok, {n - ok} not computed) in {dt:.1f} s")
    if n:
        print(summary.to_string(float_format=lambda v: f"{v:.3g}"))
    for p in pngs:
        print(f"wrote {p}")
    if n < total:
        again = " ".join(
            ["tiresoil sweep", *([str(args.config)] if args.config else []), "--out", str(out)]
            + ([f"--chunk-size {args.chunk_size}"] if args.chunk_size is not None else [])
        )
        print(
            f"sweep INCOMPLETE: {n:,} of {total:,} cases done (--max-chunks {args.max_chunks}); "
            f"the summary and plots cover those only. Resume with: {again}"
        )
    return 0


# ---- field performance: single cases and the flight-manual charts -----------------------------

_HARD = ("hard", "hard_runway", "none")


def _surface(name: str):
    """(label, soil) of a soil name: a Bekker preset (Model A), a Model B preset (ci80...), cbr:N
    (Model B at a CBR in [2, 6]) or 'hard' (no soil)."""
    from .model_b._layer import VISCOELASTIC_SOILS
    from .model_b._strength import soil_from_cbr

    key = name.strip()
    if key.lower() in _HARD:
        return "hard runway", None
    if key in BEKKER_SOILS:
        return f"{key} (Model A)", bekker_soil(key)
    if key in VISCOELASTIC_SOILS:
        return f"{key} (Model B)", VISCOELASTIC_SOILS[key]
    low = key.lower().replace("=", ":")
    if low.startswith("cbr"):
        text = low[3:].lstrip(":")
        try:
            cbr = float(text)
        except ValueError:
            cbr = None
        if cbr is None or not 2.0 <= cbr <= 6.0:
            raise ValueError(f"soil {name!r}: a CBR soil is written cbr:N with N in [2, 6] (e.g. cbr:3)")
        return f"CBR {cbr:g} (Model B)", soil_from_cbr(cbr)
    known = ", ".join([*BEKKER_SOILS, *VISCOELASTIC_SOILS])
    raise ValueError(f"unknown soil {name!r}; known: hard, cbr:N (N in [2, 6]), {known}")


def _aircraft(name: str):
    from .vehicle._aircraft import load_aircraft

    return load_aircraft(name)


def _add_condition_options(p: argparse.ArgumentParser, *, single_case: bool = True) -> None:
    """The aircraft and the day's conditions; with ``single_case``, the soil and the weights too (the
    charts of ``tiresoil field`` take --soils and span the aircraft's weights)."""
    p.add_argument(
        "--aircraft",
        default="c130e_calibrated",
        help="bundled aircraft name (tiresoil aircraft lists them; c130e_calibrated: the reference "
        "with the stored no-soil calibration; c130e_reference: the data file's estimates) or a .toml "
        "file (%(default)s)",
    )
    if single_case:
        p.add_argument(
            "--soil",
            default="paper_sand",
            help="hard, a Bekker soil (tiresoil soils), a Model B soil (ci80 ...) or cbr:N (%(default)s)",
        )
        p.add_argument(
            "--weight-lb",
            type=float,
            nargs="+",
            default=[130000.0],
            help="gross weight(s) [lb] (%(default)s)",
        )
    p.add_argument("--altitude-ft", type=float, default=0.0, help="pressure altitude [ft] (%(default)s)")
    p.add_argument("--inflation-psi", type=float, default=60.0, help="tire inflation [psi] (%(default)s)")
    p.add_argument(
        "--isa-deviation-c", type=float, default=0.0, help="temperature above ISA [deg C] (%(default)s)"
    )
    p.add_argument(
        "--headwind-kt", type=float, default=0.0, help="headwind component [kt], tailwind < 0 (%(default)s)"
    )
    p.add_argument("--slope-pct", type=float, default=0.0, help="runway slope [%%], uphill > 0 (%(default)s)")
    p.add_argument(
        "--screen-height-ft", type=float, default=50.0, help="screen (obstacle) height [ft] (%(default)s)"
    )


def _conditions(args) -> dict:
    return {
        "isa_deviation_c": args.isa_deviation_c,
        "headwind_kt": args.headwind_kt,
        "slope_pct": args.slope_pct,
        "screen_height_ft": args.screen_height_ft,
    }


def _conditions_text(args) -> str:
    wind = (
        f"{args.headwind_kt:g} kt headwind" if args.headwind_kt >= 0 else f"{-args.headwind_kt:g} kt tailwind"
    )
    return (
        f"{args.altitude_ft:g} ft, ISA{args.isa_deviation_c:+g} C, {wind}, slope {args.slope_pct:+g} %, "
        f"{args.inflation_psi:g} psi, screen {args.screen_height_ft:g} ft"
    )


def _cmd_single(args, landing: bool) -> int:
    import pandas as pd

    from .vehicle._fielddist import landing_distance, takeoff_distance

    label, soil = _surface(args.soil)
    ac = _aircraft(args.aircraft)
    fn = landing_distance if landing else takeoff_distance
    w = np.asarray(args.weight_lb, float)
    extra = {"surface": args.surface} if landing else {}
    out = fn(
        ac, soil, w, args.altitude_ft, args.inflation_psi, on_error="status", **_conditions(args), **extra
    )
    if landing:
        label += f", braking on {args.surface or ('hard_runway' if soil is None else 'sand')}"

    if landing:
        cols = {
            "gross_weight_lb": w,
            "distance_ft": out.distance_ft,
            "approach_ft": out.approach_ft,
            "flare_ft": out.flare_ft,
            "ground_roll_ft": out.ground_roll_ft,
            "time_s": out.time_s,
            "approach_kt": out.approach_speed_kt,
            "touchdown_kt": out.touchdown_speed_kt,
        }
    else:
        cols = {
            "gross_weight_lb": w,
            "distance_ft": out.distance_ft,
            "ground_roll_ft": out.ground_roll_ft,
            "rotation_ft": out.rotation_ft,
            "air_ft": out.air_distance_ft,
            "time_s": out.time_s,
            "liftoff_kt": out.liftoff_speed_kt,
            "climb_gradient_%": 100 * np.asarray(out.climb_gradient),
            "can_take_off": out.can_take_off,
            "marginal": out.marginal,
        }
    frame = pd.DataFrame({k: np.asarray(v) for k, v in cols.items()})
    frame["status"] = [str(m) for m in np.atleast_1d(status_message(out.status))]
    what = "landing from" if landing else "takeoff to"
    print(
        f"{ac_label(args.aircraft)} {what} {args.screen_height_ft:g} ft on {label}; {_conditions_text(args)}"
    )
    print("(speeds: true airspeed; distances over the ground)")
    print(frame.to_string(index=False, float_format=lambda x: f"{x:10.1f}"))
    return 0 if bool(np.all(np.asarray(out.status) == 0)) else 1


def ac_label(name: str) -> str:
    return pathlib.Path(name).stem


def _cmd_takeoff(args) -> int:
    return _cmd_single(args, landing=False)


def _cmd_landing(args) -> int:
    return _cmd_single(args, landing=True)


def _chart_setup(args):
    """(aircraft, [(label, soil)] of --soils, the output folder (made), the day's conditions) of a
    per-soil chart command."""
    out = pathlib.Path(args.out)
    grounds = [_surface(s) for s in args.soils.split(",") if s.strip()]
    out.mkdir(parents=True, exist_ok=True)
    return _aircraft(args.aircraft), grounds, out, _conditions(args)


def _cmd_bfl(args) -> int:
    """Engine failure: go and stop distances vs V_EF per soil, and the balanced field length (CSV + PNG)."""
    import pandas as pd

    from .plots import subplots
    from .vehicle._enginefail import Dominated, accelerate_stop, balanced_field_length

    ac, grounds, out, cond = _chart_setup(args)
    w = float(args.weight_lb)
    curves, answers = [], []
    for label, soil in grounds:
        print(f"  {label} ...", file=sys.stderr, flush=True)
        kw = {"on_error": "status", "surface": args.surface, **cond}
        b = balanced_field_length(ac, soil, w, args.altitude_ft, args.inflation_psi, **kw)
        v_lof = float(b.liftoff_speed_kt) if np.isfinite(float(b.liftoff_speed_kt)) else 100.0
        v_ef = np.linspace(max(args.headwind_kt, 0.0), v_lof, args.points)
        e = accelerate_stop(
            ac, soil, w, args.altitude_ft, args.inflation_psi, engine_failure_speed_kt=v_ef, **kw
        )
        curves.append(
            pd.DataFrame(
                {
                    "soil": label,
                    "engine_failure_speed_kt": v_ef,
                    "v1_kt": np.asarray(e.v1_kt),
                    "go_distance_ft": np.asarray(e.go_distance_ft),
                    "stop_distance_ft": np.asarray(e.stop_distance_ft),
                    "status": [str(m) for m in np.atleast_1d(status_message(e.status))],
                }
            )
        )
        answers.append(
            {
                "soil": label,
                "gross_weight_lb": w,
                "balanced_field_length_ft": float(b.distance_ft),
                "v1_kt": float(b.v1_kt),
                "engine_failure_speed_kt": float(b.engine_failure_speed_kt),
                "liftoff_speed_kt": float(b.liftoff_speed_kt),
                "min_control_speed_kt": float(b.min_control_speed_kt),
                "clamped": bool(b.clamped),
                "dominated": Dominated(int(b.dominated)).name.lower(),
                "status": str(status_message(b.status)),
            }
        )
    curves, answers = pd.concat(curves, ignore_index=True), pd.DataFrame(answers)
    curves.to_csv(out / "go_stop.csv", index=False)
    answers.to_csv(out / "balanced_field_length.csv", index=False)
    fig, ax = subplots(figsize=(8, 5.5))
    for i, (label, _soil) in enumerate(grounds):
        c = curves[curves.soil == label]
        ax.plot(c.v1_kt, c.go_distance_ft, color=f"C{i}", label=f"{label}: go")
        ax.plot(c.v1_kt, c.stop_distance_ft, "--", color=f"C{i}", label=f"{label}: stop")
        a = answers[answers.soil == label].iloc[0]
        ax.plot([a.v1_kt], [a.balanced_field_length_ft], "o", color=f"C{i}", ms=8)
    ax.set_xlabel("V1 [kt TAS] (the engine fails one recognition interval earlier)")
    ax.set_ylabel(f"distance [ft] (go: to {args.screen_height_ft:g} ft; stop: to rest)")
    title = f"{ac_label(args.aircraft)} engine failure at {w:,.0f} lb, {_conditions_text(args)}"
    ax.set_title(title + "\n(o: balanced field length)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "balanced_field.png", dpi=120)
    print(title)
    print(answers.to_string(index=False, float_format=lambda x: f"{x:9.1f}"))
    print(f"wrote {out / 'go_stop.csv'}, {out / 'balanced_field_length.csv'}, {out / 'balanced_field.png'}")
    return 0 if (answers.status == "ok").all() else 1


def _cmd_inflation(args) -> int:
    """The best tire pressure per soil: the objective vs inflation, with the optimum marked (CSV + PNG)."""
    import pandas as pd

    from .plots import subplots
    from .vehicle._fielddist import takeoff_distance
    from .vehicle._inflation import limit_names, optimal_inflation, tire_inflation_range
    from .vehicle._maxweight import max_takeoff_weight

    ac, grounds, out, cond = _chart_setup(args)
    weight_obj = args.objective == "max_takeoff_weight"
    t_lo, t_hi = (float(v) for v in tire_inflation_range(ac, args.tires))
    lo = t_lo if args.min_psi is None else args.min_psi
    hi = t_hi if args.max_psi is None else args.max_psi
    pressures = np.linspace(lo, hi, args.points)
    case = {"field_length_ft": args.field_ft} if weight_obj else {"gross_weight_lb": args.weight_lb}
    curves, answers = [], []
    for label, soil in grounds:
        print(f"  {label} ...", file=sys.stderr, flush=True)
        best = optimal_inflation(
            ac,
            soil,
            altitude_ft=args.altitude_ft,
            inflation_psi=args.inflation_psi,
            objective=args.objective,
            inflation_range_psi=(lo, hi),
            tires=args.tires,
            on_error="status",
            **case,
            **cond,
        )
        if args.tires == "both":  # the curve (one pressure for every tire, as the other entry points)
            if weight_obj:
                c = max_takeoff_weight(
                    ac,
                    soil,
                    field_length_ft=args.field_ft,
                    altitude_ft=args.altitude_ft,
                    inflation_psi=pressures,
                    on_error="status",
                    **cond,
                )
                value = np.where(np.asarray(c.status) == 0, np.asarray(c.gross_weight_lb), np.nan)
            else:
                c = takeoff_distance(
                    ac, soil, args.weight_lb, args.altitude_ft, pressures, on_error="status", **cond
                )
                value = np.where(np.asarray(c.status) == 0, np.asarray(c.distance_ft), np.nan)
            curves.append(
                pd.DataFrame(
                    {
                        "soil": label,
                        "inflation_psi": pressures,
                        args.objective: value,
                        "status": [str(m) for m in np.atleast_1d(status_message(c.status))],
                    }
                )
            )
        answers.append(
            {
                "soil": label,
                "objective": args.objective,
                "tires": args.tires,
                "optimal_inflation_psi": float(best.inflation_psi),
                "optimum": float(best.objective),
                "nominal_inflation_psi": args.inflation_psi,
                "at_nominal": float(best.nominal_objective),
                "gain": float(best.gain),
                "slope_per_psi": float(best.slope),
                "limited_by": str(limit_names(best.limited_by)),
                "range_low_psi": float(best.range_low_psi),
                "range_high_psi": float(best.range_high_psi),
                "evaluations": int(best.evaluations),
                "status": str(status_message(best.status)),
            }
        )
    answers = pd.DataFrame(answers)
    answers.to_csv(out / "optimal_inflation.csv", index=False)
    written = [out / "optimal_inflation.csv"]
    unit = "lb" if weight_obj else "ft"
    what = (
        f"max takeoff weight in {args.field_ft:,.0f} ft"
        if weight_obj
        else f"takeoff distance at {args.weight_lb:,.0f} lb"
    )
    if curves:
        curves = pd.concat(curves, ignore_index=True)
        curves.to_csv(out / "inflation_curve.csv", index=False)
        fig, ax = subplots(figsize=(8, 5.5))
        for i, (label, _soil) in enumerate(grounds):
            c = curves[curves.soil == label]
            ax.plot(c.inflation_psi, c[args.objective], color=f"C{i}", label=label)
            a = answers[answers.soil == label].iloc[0]
            ax.plot([a.optimal_inflation_psi], [a.optimum], "o", color=f"C{i}", ms=8)
        ax.axvline(args.inflation_psi, color="0.5", lw=0.8, ls=":")
        ax.set_xlabel("inflation of every tire [psi] (dotted: nominal)")
        ax.set_ylabel(f"{what} [{unit}]")
        title = f"{ac_label(args.aircraft)} {what}, {_conditions_text(args)}"
        ax.set_title(title + "\n(o: the best inflation; a gap: a tire overloads there)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "inflation.png", dpi=120)
        written += [out / "inflation_curve.csv", out / "inflation.png"]
    print(f"{ac_label(args.aircraft)}: best inflation for the {what}, {_conditions_text(args)}")
    print(
        answers.drop(columns=["objective", "tires"]).to_string(
            index=False, float_format=lambda x: f"{x:9.1f}"
        )
    )
    print("wrote " + ", ".join(str(w) for w in written))
    return 0 if (answers.status == "ok").all() else 1


def _scatter(text: str) -> dict:
    """The ``from_std`` scatter of --std 'k_phi=25%,n=0.05': {field: number, or "P%" of the soil's
    value (a coefficient of variation)}."""
    std = {}
    for item in text.split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        relative = value.endswith("%")
        try:
            number = float(value[:-1] if relative else value)
        except ValueError:
            number = None
        if not sep or not name or number is None:
            raise ValueError(
                f"--std item {item.strip()!r}: write field=std or field=P% (e.g. k_phi=25%,n=0.05)"
            )
        std[name] = value if relative else number
    return std


def _numbers(option: str, text: str) -> list[float]:
    """A comma-separated list of numbers (a ValueError naming ``option`` and the bad item)."""
    values = []
    for item in text.split(","):
        try:
            values.append(float(item))
        except ValueError:
            raise ValueError(f"{option}: {item.strip()!r} is not a number (write e.g. 2.8,3.4,3.1)") from None
    return values


def _cmd_risk(args) -> int:
    """P(the takeoff fits the field) vs gross weight per soil under soil scatter, and the weight that
    fits with the given confidence (CSV + PNG)."""
    import pandas as pd

    from .analysis._uncertainty import SoilDistribution, propagate
    from .model_a._params import BekkerSoil
    from .plots import subplots

    ac, grounds, out, cond = _chart_setup(args)
    readings = {"cbr": args.cbr_readings, "cone_index_psi": args.ci_readings}
    readings = {k: _numbers(f"--{k.split('_')[0]}-readings", v) for k, v in readings.items() if v}
    if len(readings) > 1:
        raise ValueError("give --cbr-readings or --ci-readings, not both")
    if readings:  # one Model B curve: the soils along the CBR axis fitted to the site's readings
        ((kind, values),) = readings.items()
        dists = [
            (
                f"{'CBR' if kind == 'cbr' else 'CI'} readings (Model B)",
                SoilDistribution.from_readings(**{kind: values}, of=args.of),
            )
        ]
        grounds = [(label, None) for label, _ in dists]
    else:
        for label, soil in grounds:
            if not isinstance(soil, BekkerSoil):
                raise NotImplementedError(
                    f"tiresoil risk: {label} is not a Bekker soil; --std scatters Bekker fields. For Model B "
                    "soils give the site's readings: --cbr-readings 2.8,3.4,... or --ci-readings 120,140,..."
                )
        dists = [(label, SoilDistribution.from_std(soil, _scatter(args.std))) for label, soil in grounds]
    w_lo = float(ac.min_operating_weight_lb) if args.min_weight_lb is None else args.min_weight_lb
    w_hi = float(ac.max_takeoff_weight_lb) if args.max_weight_lb is None else args.max_weight_lb
    weights = np.linspace(w_lo, w_hi, args.points)
    mc = {"samples": args.samples, "seed": args.seed, "sampler": args.sampler, "confidence": args.confidence}
    day = {"altitude_ft": args.altitude_ft, "inflation_psi": args.inflation_psi, **cond}
    curves, answers = [], []
    for label, dist in dists:
        print(f"  {label} ...", file=sys.stderr, flush=True)
        d = propagate(
            "distance",
            dist,
            aircraft=ac,
            gross_weight_lb=weights,
            field_length_ft=args.field_ft,
            **mc,
            **day,
        )
        curves.append(
            pd.DataFrame(
                {
                    "soil": label,
                    "gross_weight_lb": weights,
                    "p_fits": d.p_fits,
                    "p_fits_se": d.p_fits_se,
                    "p_can_take_off": d.p_can_take_off,
                    "median_soil_distance_ft": d.deterministic,
                    "mean_distance_ft": d.mean,
                    "std_distance_ft": d.std,
                    "p50_distance_ft": d.percentiles[50.0],
                    "p90_distance_ft": d.percentiles[90.0],
                    "p99_distance_ft": d.percentiles[99.0],
                    "status": [str(m) for m in np.atleast_1d(status_message(d.status))],
                }
            )
        )
        row = {"soil": label, "std": ", ".join(f"{k}={v:.4g}" for k, v in dist.std.items())}
        if args.weight_at_confidence:
            w = propagate("max_takeoff_weight", dist, aircraft=ac, field_length_ft=args.field_ft, **mc, **day)
            row.update(
                {
                    "field_length_ft": args.field_ft,
                    "confidence": args.confidence,
                    "weight_at_confidence_lb": float(w.at_confidence),
                    "median_soil_max_weight_lb": float(w.deterministic),
                    "p50_max_weight_lb": float(w.percentiles[50.0]),
                    "status": str(status_message(w.status)),
                }
            )
        answers.append(row)
    curves, answers = pd.concat(curves, ignore_index=True), pd.DataFrame(answers)
    curves.to_csv(out / "risk_curve.csv", index=False)
    written = [out / "risk_curve.csv"]
    if args.weight_at_confidence:
        answers.to_csv(out / "weight_at_confidence.csv", index=False)
        written.append(out / "weight_at_confidence.csv")
    fig, ax = subplots(figsize=(8, 5.5))
    for i, (label, _soil) in enumerate(grounds):
        c = curves[curves.soil == label]
        ax.plot(c.gross_weight_lb, c.p_fits, "-o", ms=3, color=f"C{i}", label=label)
        lo, hi = np.clip(c.p_fits - 2 * c.p_fits_se, 0, 1), np.clip(c.p_fits + 2 * c.p_fits_se, 0, 1)
        ax.fill_between(c.gross_weight_lb, lo, hi, color=f"C{i}", alpha=0.15, lw=0)
        if args.weight_at_confidence:
            a = answers[answers.soil == label].iloc[0]
            ax.plot([a.weight_at_confidence_lb], [args.confidence], "D", color=f"C{i}", ms=7)
    ax.axhline(args.confidence, color="0.5", lw=0.8, ls=":")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("gross weight [lb]")
    ax.set_ylabel(f"P(takeoff distance to {args.screen_height_ft:g} ft <= {args.field_ft:,.0f} ft)")
    scatter = args.std if not readings else f"{len(values)} readings, scatter of the {args.of}"
    title = (
        f"{ac_label(args.aircraft)} on uncertain soil ({scatter}), {args.samples} {args.sampler} samples"
        f"\n{_conditions_text(args)}"
    )
    note = "band: +-2 Monte Carlo standard errors"
    if args.weight_at_confidence:
        note += f"; diamond: the weight that fits with {args.confidence:.0%} confidence"
    ax.set_title(f"{title}\n({note})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "risk.png", dpi=120)
    written.append(out / "risk.png")
    print(title)
    print(
        curves[
            ["soil", "gross_weight_lb", "p_fits", "p_fits_se", "p_can_take_off", "p90_distance_ft"]
        ].to_string(index=False, float_format=lambda x: f"{x:9.3f}")
    )
    if args.weight_at_confidence:
        print(answers.to_string(index=False, float_format=lambda x: f"{x:11.1f}"))
    print("wrote " + ", ".join(str(w) for w in written))
    statuses = list(curves.status) + (list(answers.status) if args.weight_at_confidence else [])
    return 0 if all(s == "ok" for s in statuses) else 1


def _cmd_field(args) -> int:
    """The two flight-manual charts: field length required vs weight, and max takeoff weight vs field."""
    import pandas as pd

    from .plots import subplots
    from .vehicle._fielddist import takeoff_distance
    from .vehicle._maxweight import limited_by_names, max_takeoff_weight

    ac = _aircraft(args.aircraft)
    surfaces = [_surface(s) for s in args.soils.split(",") if s.strip()]
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    w_lo, w_hi = float(ac.min_operating_weight_lb), float(ac.max_takeoff_weight_lb)
    weights = np.linspace(w_lo, w_hi, args.points)
    fields = np.linspace(args.min_field_ft, args.max_field_ft, args.points)
    cond = _conditions(args)
    need, limit = [], []
    for label, soil in surfaces:
        print(f"  {label} ...", file=sys.stderr, flush=True)
        d = takeoff_distance(
            ac, soil, weights, args.altitude_ft, args.inflation_psi, on_error="status", **cond
        )
        need.append(
            pd.DataFrame(
                {
                    "soil": label,
                    "gross_weight_lb": weights,
                    "field_length_required_ft": np.asarray(d.distance_ft),
                    "ground_roll_ft": np.asarray(d.ground_roll_ft),
                    "can_take_off": np.asarray(d.can_take_off),
                    "status": np.asarray(d.status),
                }
            )
        )
        m = max_takeoff_weight(
            ac,
            soil,
            field_length_ft=fields,
            altitude_ft=args.altitude_ft,
            inflation_psi=args.inflation_psi,
            on_error="status",
            **cond,
        )
        limit.append(
            pd.DataFrame(
                {
                    "soil": label,
                    "field_length_ft": fields,
                    "max_takeoff_weight_lb": np.asarray(m.gross_weight_lb),
                    "fits": np.asarray(m.fits),
                    "limited_by": limited_by_names(m.limited_by, not_ok="failed"),
                    "status": np.asarray(m.status),
                }
            )
        )
    need, limit = pd.concat(need, ignore_index=True), pd.concat(limit, ignore_index=True)
    title = f"{ac_label(args.aircraft)} takeoff, {_conditions_text(args)}"
    need.to_csv(out / "field_length_required.csv", index=False)
    limit.to_csv(out / "max_takeoff_weight.csv", index=False)

    fig, (ax1, ax2) = subplots(1, 2, figsize=(13, 5.5))
    for i, (label, _soil) in enumerate(surfaces):
        a = need[need.soil == label]
        ok = a.can_take_off & (a.status == 0)
        ax1.plot(a.gross_weight_lb[ok] / 1000, a.field_length_required_ft[ok], color=f"C{i}", label=label)
        stuck = a[~a.can_take_off & (a.status == 0)]
        if len(stuck):
            ax1.plot(stuck.gross_weight_lb / 1000, np.full(len(stuck), ax1.get_ylim()[1]), "x", color=f"C{i}")
        b = limit[limit.soil == label]
        fit = b.fits & (b.status == 0)
        ax2.plot(b.field_length_ft[fit], b.max_takeoff_weight_lb[fit] / 1000, color=f"C{i}", label=label)
    ax1.set_xlabel("gross weight [1000 lb]")
    ax1.set_ylabel(f"field length required to {args.screen_height_ft:g} ft [ft]")
    ax1.set_title("field length required (x: cannot take off)", fontsize=10)
    ax2.set_xlabel("available field length [ft]")
    ax2.set_ylabel("maximum takeoff weight [1000 lb]")
    ax2.set_title(
        f"field-length-limited weight (aircraft range {w_lo / 1000:g}-{w_hi / 1000:g}k lb)", fontsize=10
    )
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    png = out / "field_chart.png"
    fig.savefig(png, dpi=120)

    print(title)
    print("field length required [ft] (inf: cannot take off)")
    wide = need.pivot(index="gross_weight_lb", columns="soil", values="field_length_required_ft")
    print(
        wide[[s for s, _ in surfaces]]
        .iloc[:: max(1, len(wide) // 8)]
        .to_string(float_format=lambda x: f"{x:9.0f}")
    )
    print("\nmaximum takeoff weight [lb] (0: nothing fits)")
    wide = limit.pivot(index="field_length_ft", columns="soil", values="max_takeoff_weight_lb")
    print(
        wide[[s for s, _ in surfaces]]
        .iloc[:: max(1, len(wide) // 8)]
        .to_string(float_format=lambda x: f"{x:9.0f}")
    )
    for name in ("field_length_required.csv", "max_takeoff_weight.csv", "field_chart.png"):
        print(f"wrote {out / name}")
    bad = int((need.status != 0).sum() + (limit.status != 0).sum())
    if bad:
        print(f"WARNING: {bad} case(s) did not end OK (see the status columns)", file=sys.stderr)
    return 0 if bad == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tiresoil",
        description="Aircraft tires on unprepared soil: sinkage, soil drag, ground-roll sweeps and soil "
        "calibration. "
        "Units are the field's own: lb, in, psi, kt.",
        epilog="Start with 'tiresoil demo'; every subcommand has its own --help.",
    )
    parser.add_argument("--version", action="version", version=f"tiresoil_jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="Model A drag and sinkage vs speed (table, CSV and PNG)",
        description="Drag and sinkage vs ground speed for one tire on a Bekker soil "
        "(default: the C-130-class main tire on the paper's sand).",
    )
    _add_case_options(demo)
    demo.add_argument(
        "--max-speed-kt", type=float, default=150.0, help="top speed of the sweep [kt] (%(default)s)"
    )
    demo.add_argument("--points", type=int, default=76, help="number of speeds (%(default)s)")
    demo.add_argument("--out", default="out", help="output folder (%(default)s)")
    demo.set_defaults(func=_cmd_demo)

    eq = sub.add_parser(
        "equilibrium",
        help="one tire equilibrium, all outputs printed",
        description="One Model A tire equilibrium (Bekker sinkage and soil pressure on a flattening "
        "tire) at a load and ground speed: every output with its unit in its name.",
    )
    _add_case_options(eq)
    eq.add_argument("--speed-kt", type=float, default=0.0, help="ground speed [kt] (%(default)s)")
    eq.set_defaults(func=_cmd_equilibrium)

    rep = sub.add_parser(
        "reproduce",
        help="recompute the paper's tables (CSV, printed table, PNG)",
        description="Recompute a published table or figure from the bundled data and models, beside "
        "the published values where the spec gives them.",
    )
    rep.add_argument(
        "what",
        choices=["lockheed-tables", "lockheed-calibration", "pi-drag-sinkage", "pi-contact", "pi-cone-index"],
        help="lockheed-tables: the 32 cases of Tables 1 and 2; lockheed-calibration: re-fit the "
        "reference aircraft's unknowns to the paper's no-soil column; pi-drag-sinkage: Model B drag "
        "and sinkage ratios vs V/V_s on the four soils (Figs. 5, 6); pi-contact: the six CI 80 "
        "contact cases (Fig. 7); pi-cone-index: CI vs layer thickness (Fig. 4)",
    )
    rep.add_argument("--points", type=int, default=80, help="pi-drag-sinkage: speeds per soil (%(default)s)")
    rep.add_argument(
        "--springs",
        type=int,
        default=21,
        help="Model B: springs of the 23-in tire at the paper's 24/14 in spacing; 15 is the paper's "
        "arrangement, whose footprint is truncated at 9300 lb (%(default)s)",
    )
    rep.add_argument(
        "--out",
        default=None,
        help="output path (out/lockheed_tables.csv with a PNG beside it, "
        "or out/c130e_reference_calibration.toml, or out/pi_*.csv)",
    )
    rep.set_defaults(func=_cmd_reproduce)

    cal = sub.add_parser(
        "calibrate",
        help="fit soil parameters to measured ground rolls (JSON + PNG)",
        description="Fit soil parameters to flight-test ground rolls. MEASUREMENTS is a CSV or "
        "Parquet file with one row per run: operation, aircraft, gross_weight_lb, altitude_ft, "
        "speed_kt, inflation_psi, ground_roll_ft [, weight, soil_model]. speed_kt is the lift-off or "
        "touchdown true airspeed [kt], the ground speed of a run without wind; a speed_kt_eas column "
        "(equivalent airspeed, as a sweep writes it) may replace it. 'tiresoil aircraft' lists the "
        "aircraft names (c130e_calibrated: the reference with the paper's no-soil calibration).",
    )
    cal.add_argument("measurements", help="CSV or Parquet file of runs")
    cal.add_argument(
        "--soil-model",
        choices=["bekker", "viscoelastic"],
        default=None,
        help="Model A (bekker) or Model B (viscoelastic); default: the file's soil_model column, else bekker",
    )
    cal.add_argument(
        "--params",
        default=None,
        help="comma-separated; bekker: k_phi, k_c, n, density_slug_ft3 "
        "(default k_phi); viscoelastic: E_psi, E2_psi, G_psi, eta2_psi_s, density_lb_s2_in4, "
        "damping, thickness_in, nu (default E_psi,G_psi)",
    )
    cal.add_argument(
        "--initial-soil",
        default=None,
        help="named soil to start from (bekker: paper_sand; viscoelastic: ci160 by default)",
    )
    cal.add_argument(
        "--max-iterations", type=int, default=100, help="most iterations of the fit (%(default)s)"
    )
    cal.add_argument("--out", default="out/fit.json", help="JSON path; the PNG goes beside it (%(default)s)")
    cal.set_defaults(func=_cmd_calibrate)

    sw = sub.add_parser(
        "sweep",
        help="batch ground rolls over weight, altitude, inflation and soil (Parquet + PNG)",
        description="Run a sweep: the Cartesian product of the config's inputs, chunked, sharded "
        "over all JAX devices, written to OUT/cases/*.parquet with OUT/manifest.json; an "
        "interrupted run resumes. Without CONFIG: the bundled default (C-130-class aircraft, "
        "takeoff and landing, 100,000-155,000 lb, 0-6000 ft, 40-100 psi, CBR 2-6 (Model B) and "
        "the paper's sand (Model A): 59,892 cases).",
    )
    sw.add_argument("config", nargs="?", default=None, help="TOML sweep config (default: the bundled sweep)")
    sw.add_argument("--out", default="out/sweep", help="output folder (%(default)s)")
    sw.add_argument("--chunk-size", type=int, default=None, help="cases per chunk (config's run.chunk_size)")
    sw.add_argument("--max-chunks", type=int, default=None, help="stop after this many chunks (resume later)")
    sw.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sw.add_argument(
        "--write-config",
        metavar="FILE",
        default=None,
        help="write the default sweep config (every key, its unit, commented) to FILE and exit",
    )
    sw.add_argument(
        "--host-devices",
        type=int,
        default=None,
        help="CPU only: split the CPU into this many JAX devices (default: one per core; 1: off)",
    )
    sw.set_defaults(func=_cmd_sweep)

    for op in ("takeoff", "landing"):
        one = sub.add_parser(
            op,
            help=f"{op} distance to/from the screen height for one or a few weights (printed)",
            description=f"The {op} distance (screen height, ground roll, airborne parts) on a soil or "
            "a hard runway, at the day's conditions. Speeds follow from the stall speed (the aircraft's "
            "CL_max and speed ratios).",
        )
        _add_condition_options(one)
        if op == "landing":
            from .vehicle._surface import surface_descriptions

            one.add_argument(
                "--surface",
                choices=list(surface_descriptions()),
                default=None,
                help="the ground's braking effectiveness K and friction mu_b (default: hard_runway with "
                "--soil hard, sand on a soil): "
                + "; ".join(f"{k}: {v}" for k, v in surface_descriptions().items()),
            )
        one.set_defaults(func=_cmd_takeoff if op == "takeoff" else _cmd_landing)

    field = sub.add_parser(
        "field",
        help="flight-manual charts: field length required vs weight, max takeoff weight vs field (CSV + PNG)",
        description="For one aircraft and day: the takeoff field length required (to the screen "
        "height) vs gross weight, one curve per soil, and the field-length-limited maximum takeoff "
        "weight vs the available field length.",
    )
    _add_condition_options(field, single_case=False)
    field.add_argument(
        "--soils",
        default="hard,paper_sand,cbr:3,cbr:5",
        help="comma-separated soils, as --soil of 'tiresoil takeoff' (%(default)s)",
    )
    field.add_argument(
        "--points", type=int, default=15, help="weights and field lengths per curve (%(default)s)"
    )
    field.add_argument("--min-field-ft", type=float, default=1500.0, help="shortest field [ft] (%(default)s)")
    field.add_argument("--max-field-ft", type=float, default=9000.0, help="longest field [ft] (%(default)s)")
    field.add_argument("--out", default="out/field", help="output folder (%(default)s)")
    field.set_defaults(func=_cmd_field)

    bfl = sub.add_parser(
        "bfl",
        help="engine failure: accelerate-go / accelerate-stop vs V1 and the balanced field length (CSV + PNG)",
        description="For one aircraft, weight and day: the accelerate-go distance (to the screen height on "
        "n - 1 engines) and the accelerate-stop distance (brakes and reverse on n - 1 engines) against V1, "
        "one pair of curves per soil, with the balanced field length marked.",
    )
    _add_condition_options(bfl, single_case=False)
    bfl.add_argument("--weight-lb", type=float, default=140000.0, help="gross weight [lb] (%(default)s)")
    bfl.add_argument(
        "--soils",
        default="hard,paper_sand,cbr:3",
        help="comma-separated soils, as --soil of 'tiresoil takeoff' (%(default)s)",
    )
    bfl.add_argument(
        "--surface",
        default=None,
        help="braking surface of the stops (hard_runway, sand, sod_clay; default: by soil)",
    )
    bfl.add_argument("--points", type=int, default=21, help="engine-failure speeds per curve (%(default)s)")
    bfl.add_argument("--out", default="out/bfl", help="output folder (%(default)s)")
    bfl.set_defaults(func=_cmd_bfl)

    infl = sub.add_parser(
        "inflation",
        help="the best tire pressure per soil: takeoff distance (or max weight) vs inflation (CSV + PNG)",
        description="For one aircraft and day: the inflation within the tire's allowed range that "
        "minimises the takeoff distance to the screen height (or maximises the field-length-limited "
        "takeoff weight), per soil, found by gradient, with the objective against inflation and the "
        "optimum marked.",
    )
    _add_condition_options(infl, single_case=False)
    infl.add_argument("--weight-lb", type=float, default=140000.0, help="gross weight [lb] (%(default)s)")
    infl.add_argument(
        "--objective",
        choices=("takeoff_distance", "max_takeoff_weight"),
        default="takeoff_distance",
        help="minimise the distance at --weight-lb, or maximise the weight that fits --field-ft (%(default)s)",
    )
    infl.add_argument(
        "--field-ft", type=float, default=4000.0, help="field length of max_takeoff_weight [ft] (%(default)s)"
    )
    infl.add_argument(
        "--tires", choices=("both", "main", "nose"), default="both", help="tires set (%(default)s)"
    )
    infl.add_argument(
        "--soils",
        default="paper_sand,lete_sand,clay_thailand_38",
        help="comma-separated soils, as --soil of 'tiresoil takeoff' (%(default)s)",
    )
    infl.add_argument("--min-psi", type=float, default=None, help="lowest inflation (default: the tire's)")
    infl.add_argument("--max-psi", type=float, default=None, help="highest inflation (default: the tire's)")
    infl.add_argument("--points", type=int, default=35, help="pressures of the curve (%(default)s)")
    infl.add_argument("--out", default="out/inflation", help="output folder (%(default)s)")
    infl.set_defaults(func=_cmd_inflation)

    risk = sub.add_parser(
        "risk",
        help="soil uncertainty: P(takeoff fits the field) vs gross weight per soil, Monte Carlo (CSV + PNG)",
        description="For one aircraft, field length and day: the probability that the takeoff distance "
        "to the screen height fits the field when the soil's Bekker parameters scatter (lognormal, "
        "logit-normal for n) about each named soil, against gross weight, one curve per soil, and the "
        "heaviest weight that fits with the given confidence. Model A (Bekker) soils with --std, or "
        "Model B soils fitted to the site's CBR or cone index readings.",
    )
    _add_condition_options(risk, single_case=False)
    risk.add_argument("--field-ft", type=float, default=3000.0, help="field length [ft] (%(default)s)")
    risk.add_argument(
        "--soils",
        default="paper_sand,lete_sand",
        help="comma-separated Bekker soils (tiresoil soils) (%(default)s)",
    )
    risk.add_argument(
        "--std",
        default="k_phi=25%,n=0.05",
        help="scatter of each soil: field=std in the field's units, or field=P%% of the soil's value "
        "(an assumed coefficient of variation; give your site's) (%(default)s)",
    )
    risk.add_argument(
        "--cbr-readings",
        default=None,
        help="comma-separated CBR readings of the site: one Model B curve, a lognormal fitted to them "
        "(in place of --soils and --std; CBR 2-6, the soils Model B covers)",
    )
    risk.add_argument(
        "--ci-readings",
        default=None,
        help="comma-separated cone index readings [psi], read as CBR = CI / 40 (the Harper Lake "
        "soil's ratio); as --cbr-readings",
    )
    risk.add_argument(
        "--of",
        choices=("readings", "mean"),
        default="readings",
        help="with readings: the scatter of single readings, or the uncertainty of the site's mean "
        "from them (%(default)s)",
    )
    risk.add_argument(
        "--min-weight-lb", type=float, default=None, help="lightest weight (default: the aircraft's)"
    )
    risk.add_argument(
        "--max-weight-lb", type=float, default=None, help="heaviest weight (default: the aircraft's)"
    )
    risk.add_argument("--points", type=int, default=9, help="weights of the curve (%(default)s)")
    risk.add_argument("--samples", type=int, default=1024, help="Monte Carlo soils (%(default)s)")
    risk.add_argument("--sampler", choices=("random", "sobol"), default="random", help="(%(default)s)")
    risk.add_argument("--seed", type=int, default=0, help="random seed (%(default)s)")
    risk.add_argument(
        "--confidence", type=float, default=0.9, help="confidence of the weight that fits (%(default)s)"
    )
    risk.add_argument(
        "--weight-at-confidence",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also find the weight that fits with --confidence: a max-weight search per sample (%(default)s)",
    )
    risk.add_argument("--out", default="out/risk", help="output folder (%(default)s)")
    risk.set_defaults(func=_cmd_risk)

    soils = sub.add_parser(
        "soils",
        help="list the named soils (Model A Bekker and Model B)",
        description="The named soils the --soil options accept: Bekker soils (Model A) and "
        "viscoelastic layers (Model B), with their parameters and units.",
    )
    soils.set_defaults(func=_cmd_soils)
    acs = sub.add_parser(
        "aircraft",
        help="list the bundled aircraft",
        description="The bundled aircraft names the --aircraft options, sweep configs and measurement "
        "files accept, each with its description.",
    )
    acs.set_defaults(func=_cmd_aircraft)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except BrokenPipeError:  # `tiresoil soils | head`: the reader has what it wanted
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (no flush error at exit)
        return 0
    except (ValueError, NotImplementedError) as err:
        # a StatusError's own hint (on_error='status') is for Python callers, not for the CLI
        print(f"tiresoil {args.command}: error: {getattr(err, 'reason', err)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
