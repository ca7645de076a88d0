"""The ``hullrec`` command line.

A thin layer: parse options, configure logging, call the file-level jobs, print their tables.
Bad input ends with a one-line ``Error: ...`` message and exit status 1, never a traceback.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import replace

import click

from calibration import CalibrationError, PixelConvention, write_calibration

from .calibrate import calibrate_points_file, calibrate_wand_files, convert_calibration_file
from .errors import InputError
from .sim.dynamics import CONTROLLERS
from .sim.render import Optics
from .sim.scenarios import SCENARIOS

log = logging.getLogger("hullrec")

#: Errors that are the user's input, not a bug: shown as one line.
USER_ERRORS = (CalibrationError, InputError, OSError, FileExistsError)


def user_errors(func):
    """Turn a user-input error into a one-line click error (exit status 1)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except USER_ERRORS as exc:
            msg = str(exc)
            if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
                msg = f"{exc.filename}: {msg}"
            raise click.ClickException(msg.splitlines()[0] if msg else type(exc).__name__) from None

    return wrapper


class _Size(click.ParamType):
    name = "WxH"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            w, h = (int(v) for v in str(value).lower().split("x"))
            if w <= 0 or h <= 0:
                raise ValueError
        except ValueError:
            self.fail(f"{value!r} is not an image size like 512x512", param, ctx)
        return (w, h)


class _Vector(click.ParamType):
    name = "X,Y,Z"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            v = tuple(float(x) for x in str(value).split(","))
            if len(v) != 3:
                raise ValueError
        except ValueError:
            self.fail(f"{value!r} is not a vector like 0,0,1", param, ctx)
        return v


def _names(value: str | None) -> tuple[str, ...] | None:
    if not value:
        return None
    names = tuple(n.strip() for n in value.split(",") if n.strip())
    return names or None


def _convention_options(default_origin: str, default_first: int):
    def decorate(func):
        func = click.option(
            "--first-pixel", type=click.IntRange(0, 1), default=default_first, show_default=True,
            help="Coordinate of the centre of the first pixel.",
        )(func)
        func = click.option(
            "--pixel-origin", type=click.Choice(["top-left", "bottom-left"]),
            default=default_origin, show_default=True,
            help="Pixel convention of the input image coordinates (docs/conventions.md).",
        )(func)
        return func

    return decorate


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@click.version_option(package_name="hullrec")
def cli(verbose: int) -> None:
    """hullrec: 3D kinematics of free-flying insects from three synchronized movies."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


@cli.group()
def calibrate() -> None:
    """Calibrate cameras (DLT) and convert calibration files."""


def _report(job, output) -> None:
    for line in job.lines:
        click.echo(line)
    click.echo(f"wrote {output}")


@calibrate.command("points")
@click.argument("points", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="calibration.toml to write.")
@_convention_options("top-left", 0)
@click.option("--image-size", type=_Size(), default=None,
              help="Image size of every camera, WxH (needed for a bottom-left convention).")
@click.option("--up", type=_Vector(), default=None,
              help="Lab up direction in the calibration frame (default 0,0,1).")
@user_errors
def calibrate_points(points, output, pixel_origin, first_pixel, image_size, up):
    """Fit each camera from a calibration object: POINTS.csv with x, y, z, <cam>_u, <cam>_v."""
    job = calibrate_points_file(
        points, convention=PixelConvention(pixel_origin, first_pixel), image_size=image_size,
        up=up,
    )
    write_calibration(output, job.calibration, comment=f"hullrec calibrate points {points}")
    _report(job, output)


@calibrate.command("wand")
@click.argument("wand", type=click.Path(dir_okay=False))
@click.option("--wand-length", required=True, type=click.FloatRange(min=0, min_open=True),
              help="Distance between the wand ends (mm).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="calibration.toml to write.")
@click.option("--image-size", required=True, type=_Size(), help="Image size, WxH (px).")
@click.option("--focal", type=click.FloatRange(min=0, min_open=True), default=6000.0,
              show_default=True, help="Focal length guess (px).")
@click.option("--cameras", "names", default=None,
              help="Camera names in column order, comma separated (default cam1,cam2,...).")
@click.option("--unpaired", type=click.Path(dir_okay=False), default=None,
              help="Background points seen by several cameras (DLTdv layout).")
@click.option("--axis", type=click.Path(dir_okay=False), default=None,
              help="Axis points (DLTdv layout): origin,+z | origin,+x,+y | origin,+x,+y,+z.")
@click.option("--up", type=_Vector(), default=None,
              help="Lab up direction in the final frame (default +z with --axis).")
@click.option("--fit-focal/--fixed-focal", default=True, show_default=True,
              help="Refine each camera's focal length.")
@click.option("--fit-principal-point", is_flag=True,
              help="Refine each camera's principal point (needs wide views).")
@_convention_options("bottom-left", 1)
@user_errors
def calibrate_wand(wand, wand_length, output, image_size, focal, names, unpaired, axis, up,
                   fit_focal, fit_principal_point, pixel_origin, first_pixel):
    """Wand calibration by bundle adjustment, from a DLTdv/easyWand paired-points file."""
    job, _ = calibrate_wand_files(
        wand, wand_length, image_size=image_size, focal_px=focal, names=_names(names),
        convention=PixelConvention(pixel_origin, first_pixel), unpaired_path=unpaired,
        axis_path=axis, up=up, fit_focal=fit_focal, fit_principal_point=fit_principal_point,
    )
    write_calibration(output, job.calibration,
                      comment=f"hullrec calibrate wand {wand} --wand-length {wand_length:g}")
    _report(job, output)


@calibrate.command("convert")
@click.argument("src", type=click.Path(dir_okay=False))
@click.argument("dst", type=click.Path(dir_okay=False))
@click.option("--cameras", "names", default=None,
              help="Camera names in column order (CSV input) or cameras to keep (TOML input).")
@click.option("--image-size", type=_Size(), default=None,
              help="Image size of every camera, WxH (a CSV does not carry it).")
@_convention_options("bottom-left", 1)
@user_errors
def calibrate_convert(src, dst, names, image_size, pixel_origin, first_pixel):
    """Convert a Hedrick-family DLT CSV to calibration.toml, or back (by file extension)."""
    calib = convert_calibration_file(
        src, dst, names=_names(names), convention=PixelConvention(pixel_origin, first_pixel),
        image_size=image_size,
    )
    click.echo(f"wrote {dst} ({len(calib.cameras)} cameras: {', '.join(calib.names)})")


def _controller_options(func):
    for opt in reversed([
        click.option("--ki", type=float, default=0.3, show_default=True,
                     help="Integral gain K_i (deg of φ_front per deg of pitch)."),
        click.option("--kp-ms", type=float, default=7.0, show_default=True,
                     help="Proportional gain K_p (ms)."),
        click.option("--delay-ms", type=click.FloatRange(min=0), default=6.0,
                     show_default=True, help="Controller delay ΔT (ms)."),
        click.option("--mode", type=click.Choice(["continuous", "wingbeat"]),
                     default="continuous", show_default=True,
                     help="Continuous delay, or one update per wingbeat (the paper's scheme)."),
    ]):
        func = opt(func)
    return func


@cli.command()
@click.option("--controller", type=click.Choice([*CONTROLLERS, "all"]), default="pi",
              show_default=True, help="Controller after the pulse ('all': the four, Fig. 7).")
@_controller_options
@click.option("--limit", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Saturation |Δφ_front| ≤ LIMIT (deg).")
@click.option("--pulse", "pulse_accel", type=float, default=None,
              help="Pulse magnitude as pitch acceleration (rad/s², + nose up).")
@click.option("--deflection", type=float, default=None,
              help="Find the pulse giving this maximum deflection under PI (default 25).")
@click.option("--pulse-ms", type=click.FloatRange(min=0), default=5.0, show_default=True)
@click.option("--sine-deg", type=float, multiple=True,
              help="Tethered fly: impose a sinusoidal body pitch of this amplitude (deg; "
                   "repeat with --sine-period-ms for a sum of sines; the paper's case: 25).")
@click.option("--sine-period-ms", type=click.FloatRange(min=0, min_open=True), multiple=True,
              help="Period of each --sine-deg (ms; the paper's case: 630).")
@click.option("--end-ms", type=click.FloatRange(min=1), default=None,
              help="Last time simulated (ms) [default: 300; with --sine two periods of the "
                   "slowest sine].")
@click.option("--settle-ms", type=click.FloatRange(min=0), default=100.0, show_default=True,
              help="Steady flight under PI before the pulse (time recorded before t = 0).")
@click.option("--fps", type=click.FloatRange(min=1), default=8000.0, show_default=True,
              help="Output samples per second.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="CSV time series to write.")
@click.option("--figure", type=click.Path(dir_okay=False), default=None,
              help="Also draw body pitch (and with --sine φ_front) against time (PNG).")
@user_errors
def simulate(controller, ki, kp_ms, delay_ms, mode, limit, pulse_accel, deflection, pulse_ms,
             sine_deg, sine_period_ms, end_ms, settle_ms, fps, output, figure):
    """Flight dynamics only (no video): pitch perturbation and correction, or (--sine) a
    tethered fly under an imposed pitch oscillation."""
    import pandas as pd

    from calibration.io import atomic_write_text

    from .sim import dynamics as dyn
    from .sim.report import correction_metrics, flight_table, plot_flights
    from .sim.scenarios import pulse_for_deflection

    if pulse_accel is not None and deflection is not None:
        raise click.UsageError("give --pulse or --deflection, not both")
    kinds = list(CONTROLLERS) if controller == "all" else [controller]
    if sine_deg or sine_period_ms:
        if pulse_accel is not None or deflection is not None:
            raise click.UsageError("a tethered fly (--sine-deg) takes no --pulse or "
                                   "--deflection")
        if len(sine_deg) != len(sine_period_ms):
            raise click.UsageError("give one --sine-period-ms for every --sine-deg")
        forcing = dyn.PitchForcing(sine_deg, sine_period_ms)
        base = dyn.FlightConfig(settle_ms=settle_ms, fps=fps, end_ms=end_ms if end_ms
                                is not None else 2 * max(sine_period_ms))
        click.echo("tethered: pitch " + " + ".join(
            f"{a:g}° sin(2π t / {p:g} ms)" for a, p in zip(sine_deg, sine_period_ms,
                                                           strict=True)) + " about 45°")
        click.echo(f"{'controller':<10} {'dphi_min':>8} {'dphi_max':>8}")
        results, tables = {}, []
        for kind in kinds:
            cfg = replace(base, controller=dyn.Controller(kind, ki, kp_ms, delay_ms, mode,
                                                          limit))
            r = dyn.simulate_tethered(cfg, forcing)
            results[kind] = r
            dphi = r.phi_front - r.stroke.phi_front_deg
            click.echo(f"{kind:<10} {dphi.min():>8.2f} {dphi.max():>8.2f}")
            tables.append(flight_table(r).assign(controller=kind))
        atomic_write_text(output, pd.concat(tables).to_csv(index=False, float_format="%.8g"))
        click.echo(f"wrote {output}")
        if figure:
            from .report import write_tethered_figure

            click.echo(f"wrote {write_tethered_figure(results, figure)}")
        return
    end_ms = 300.0 if end_ms is None else end_ms
    base = dyn.FlightConfig(
        settle_controller=dyn.Controller("pi", ki, kp_ms, delay_ms, mode),
        pulse=dyn.Pulse(0.0 if pulse_accel is None else pulse_accel, 0.0, pulse_ms),
        settle_ms=settle_ms, end_ms=end_ms, fps=fps,
    )
    if pulse_accel is None:
        pi = replace(base, controller=dyn.Controller("pi", ki, kp_ms, delay_ms, mode, limit))
        accel, _ = pulse_for_deflection(replace(pi, end_ms=60.0), 25.0 if deflection is None
                                        else deflection)
        base = replace(base, pulse=replace(base.pulse, accel_rad_s2=accel))
    results, tables = {}, []
    click.echo(f"pulse {base.pulse.accel_rad_s2:.0f} rad/s² for {pulse_ms:g} ms")
    click.echo(f"{'controller':<10} {'max_deg':>8} {'t90_ms':>7} {'final_deg':>9} "
               f"{'settled_ms':>10} {'dz_mm':>7}")
    for kind in kinds:
        cfg = replace(base, controller=dyn.Controller(kind, ki, kp_ms, delay_ms, mode, limit))
        r = dyn.simulate(cfg)
        results[kind] = r
        m = correction_metrics(r)
        fmt = lambda v, f: f"{v:{f}}" if v is not None else "-"  # noqa: E731
        click.echo(f"{kind:<10} {m['max_deflection_deg']:>8.1f} "
                   f"{fmt(m['correction_time_ms'], '7.1f'):>7} {m['final_error_deg']:>9.2f} "
                   f"{fmt(m['settled_ms'], '10.1f'):>10} {m['altitude_change_mm']:>7.1f}")
        tables.append(flight_table(r).assign(controller=kind))
    atomic_write_text(output, pd.concat(tables).to_csv(index=False, float_format="%.8g"))
    click.echo(f"wrote {output}")
    if figure:
        plot_flights(results, figure)
        click.echo(f"wrote {figure}")


@cli.command()
@click.argument("out_dir", type=click.Path(file_okay=False))
@click.option("--scenario", type=click.Choice(list(SCENARIOS)), default="pitch-up",
              show_default=True)
@click.option("--frames", type=click.IntRange(min=2), default=None,
              help="Movie length (default: the scenario's).")
@click.option("--fps", type=click.FloatRange(min=1), default=8000.0, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@_controller_options
@click.option("--pulse-ms", type=click.FloatRange(min=0), default=5.0, show_default=True)
@click.option("--pulse", "pulse_accel", type=float, default=None,
              help="Pulse magnitude (rad/s²); default: found to give the scenario's deflection.")
@click.option("--image-size", type=_Size(), default="512x512", show_default=True)
@click.option("--mm-per-px", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Image scale at the centre of the volume (default: the scenario's, 0.04; "
                   "0.05 for large-pitch-down).")
@click.option("--pre-ms", type=click.FloatRange(min=0), default=None,
              help="Movie time before the pulse (default: the scenario's, 5 ms).")
@click.option("--read-noise", type=click.FloatRange(min=0), default=Optics.read_noise,
              show_default=True, help="Sensor read noise (DN).")
@click.option("--shot-noise", type=click.FloatRange(min=0), default=Optics.shot_noise,
              show_default=True, help="Shot-noise variance per DN.")
@click.option("--exposure-us", type=click.FloatRange(min=0), default=Optics.exposure_us,
              show_default=True, help="Exposure for motion blur (µs; 0 = none).")
@click.option("--legs", is_flag=True, help="Give the fly legs.")
@click.option("--no-pin", is_flag=True, help="Leave out the magnetic pin.")
@click.option("--format", "fmt", type=click.Choice(["avi", "png", "cine"]), default="avi",
              show_default=True,
              help="Per camera: FFV1 video, PNG folder, or uncompressed Phantom .cine "
                   "(numbered from the trigger, with its frame rate, exposure and bit depth).")
@click.option("--cine-bits", type=click.Choice(["8", "12", "16"]), default="12",
              show_default=True,
              help="Bit depth of a .cine: 8-bit pixels, or 16-bit words holding 12 (as Phantom "
                   "cameras record) or 16 bits.")
@click.option("--trigger-offset", type=int, default=0, show_default=True, metavar="FRAMES",
              help="With --format cine: the cameras are triggered FRAMES frames after the "
                   "pulse onset (negative: before it); the trigger is image number 0, frames "
                   "before it are negative. 0: the pulse triggers the cameras and movie.toml "
                   "gives no onset_frame (hullrec process takes the onset from the trigger).")
@click.option("--vary", type=int, default=None, metavar="SEED",
              help="Draw the fly (shape, wings, hinges, legs, pin or none), the rig (tilted "
                   "cameras, principal points, focal lengths, image sizes and scales) and the "
                   "footage (levels, transmissions, flicker, noise, blur, heading and roll) "
                   "from the family's ranges with this seed; the image, noise and --legs "
                   "options then come from the draw (--no-pin still removes the pin).")
@click.option("--background", "background_dir", type=click.Path(file_okay=False),
              default=None, metavar="DIR",
              help="Real backgrounds, one image per camera (in name order), composited as "
                   "background × transmission (e.g. sample_data/backgrounds).")
@click.option("--drift-out", "drift_out", type=click.Choice(["xy", "xz", "yz"]), default=None,
              metavar="CAM",
              help="The fly drifts steadily out of camera CAM's image (xy, xz or yz) while it "
                   "stays in the other two: its path moves along CAM's image u axis and CAM "
                   "is aimed off the volume's centre (principal point moved) so that the "
                   "body's centroid crosses CAM's right border in mid-movie (truth.json "
                   "drift). Not with --vary.")
@click.option("--drift-mm-per-s", "drift_mm_per_s", type=click.FloatRange(min=0, min_open=True),
              default=None, metavar="SPEED",
              help="Speed of the --drift-out drift (mm/s; default: 40 % of CAM's field of "
                   "view over the movie).")
@click.option("--overwrite", is_flag=True, help="Replace an existing OUT_DIR.")
@click.pass_context
@user_errors
def generate(ctx, out_dir, scenario, frames, fps, seed, ki, kp_ms, delay_ms, mode, pulse_ms,
             pulse_accel, image_size, mm_per_px, pre_ms, read_noise, shot_noise, exposure_us,
             legs, no_pin, fmt, cine_bits, trigger_offset, vary, background_dir, drift_out,
             drift_mm_per_s, overwrite):
    """Render a synthetic three-camera movie directory with exact ground truth."""
    from .sim.dynamics import Controller
    from .sim.generate import GenerateOptions, generate_movie, read_backgrounds

    if vary is not None:
        drawn = ["image_size", "mm_per_px", "read_noise", "shot_noise", "exposure_us", "legs"]
        given = [n for n in drawn
                 if ctx.get_parameter_source(n) != click.core.ParameterSource.DEFAULT]
        if given:
            raise click.UsageError(f"--{given[0].replace('_', '-')} cannot be combined with "
                                   "--vary (the draw sets it)")
    if drift_out is not None and vary is not None:
        raise click.UsageError("--drift-out cannot be combined with --vary (the drawn rig is "
                               "sized to hold the fly's path)")
    if drift_mm_per_s is not None and drift_out is None:
        raise click.UsageError("--drift-mm-per-s needs --drift-out CAM")
    for name in ("cine_bits", "trigger_offset"):
        if fmt != "cine" and ctx.get_parameter_source(name) != click.core.ParameterSource.DEFAULT:
            raise click.UsageError(f"--{name.replace('_', '-')} needs --format cine")
    backgrounds = read_backgrounds(background_dir) if background_dir else None

    opts = GenerateOptions(
        scenario=scenario, frames=frames, fps=fps, seed=seed,
        controller=Controller("pi", ki, kp_ms, delay_ms, mode), pulse_ms=pulse_ms,
        pulse_accel=pulse_accel,
        optics=replace(Optics(), read_noise=read_noise, shot_noise=shot_noise,
                       exposure_us=exposure_us),
        image_size=image_size, mm_per_px=mm_per_px, pre_ms=pre_ms, legs=legs, pin=not no_pin,
        movie_format=fmt, cine_bits=int(cine_bits), trigger_offset=trigger_offset, vary=vary,
        backgrounds=backgrounds, drift_out=drift_out, drift_mm_per_s=drift_mm_per_s,
    )
    path = generate_movie(out_dir, opts, overwrite=overwrite)
    click.echo(f"wrote {path}")


@cli.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder: one OUT/MOVIE/ per movie.")
@click.option("--calibration", type=click.Path(dir_okay=False), default=None,
              help="calibration.toml (default: the movie's, else its parent folder's).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="TOML file of reconstruction settings ([reconstruction] table).")
@click.option("--overwrite", is_flag=True,
              help="Redo movies whose outputs are complete and current.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Movies processed in parallel (one process each).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the movies on this Dask distributed scheduler (e.g. "
                   "tcp://host:8786); its workers must see the same paths.")
@click.option("--cameras", "names", default=None, metavar="NAMES",
              help="Calibrated cameras to use, e.g. xy,xz (default: all, three or more, "
                   "and every camera file of a movie must be calibrated).")
@click.option("--export-hull", is_flag=True,
              help="Also save the voxel hull of every frame (OUT/MOVIE/hull/*.npz).")
@click.option("--max-frame-mismatch", type=click.IntRange(min=0), default=0,
              show_default=True, metavar="N",
              help="Frames a camera may hold beyond those every camera of its movie holds, "
                   "at either end (its first or last frame number differing by up to N); "
                   "they are left out, with a warning, and listed in summary.json "
                   "(frames_cropped). 0: the cameras must agree exactly.")
@click.option("--overlay", "overlay", is_flag=True,
              help="Also draw OUT/MOVIE/overlay.mp4 and overlay.png (as hullrec overlay).")
@user_errors
def process(paths, out, calibration, config_path, overwrite, workers, scheduler, names,
            export_hull, max_frame_mismatch, overlay):
    """Reconstruct 12-DOF kinematics from movie directories (or folders of them).

    kinematics.csv's frame is each camera's own frame number (from the trigger, negative
    before it, for Phantom .cine files); t_ms is 0 at the onset: movie.toml's onset_frame,
    else the cameras' trigger (.cine), else the first frame. A fly cut by one camera's image
    border, or outside it, is measured from the cameras that hold all of its body (status
    partial; each camera's view in view_<camera>)."""
    from .batch import process_all
    from .config import read_config

    cfg = read_config(config_path)
    outcomes = process_all(paths, out, config=cfg, calibration=calibration,
                           cameras=_names(names), overwrite=overwrite, progress=True,
                           export_hull=export_hull, workers=workers, scheduler=scheduler,
                           max_frame_mismatch=max_frame_mismatch,
                           overlay=overlay)
    width = max(len(o.movie.name) for o in outcomes)
    for o in outcomes:
        click.echo(f"{o.movie.name:{width}s}  {o.status:7s}  {o.message}")
    failed = [o for o in outcomes if o.status == "failed"]
    click.echo(f"{len(outcomes) - len(failed)} of {len(outcomes)} movies ok; outputs in {out}")
    if failed:
        raise SystemExit(1)


@cli.command()
@click.argument("kinematics", type=click.Path(dir_okay=False))
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), required=True,
              help="Frames per second of the movie.")
@click.option("--onset-frame", type=int, required=True,
              help="Frame number (the table's frame column) of the perturbation onset (t = 0).")
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Folder for wingbeats.csv and summary.json.")
@user_errors
def analyze(kinematics, fps, onset_frame, out):
    """Wingbeats, torque, latency, correction time and controller fit of a kinematics table."""
    from .analysis import analyze_file

    s = analyze_file(kinematics, out, fps=fps, onset_frame=onset_frame)

    def fmt(v, unit=""):
        return "-" if v is None else f"{v:.1f}{unit}"

    click.echo(f"max pitch deflection {fmt(s['max_pitch_deflection_deg'], '°')}, latency "
               f"{fmt(s['latency_ms'], ' ms')}, correction time "
               f"{fmt(s['correction_time_ms'], ' ms')}")
    c = s["controller"]
    if c is None:
        click.echo(f"controller: none ({s['controller_reason']})")
    else:
        click.echo(f"PI fit over {c['n_beats']} wingbeats: K_i {c['K_i']:.2f} "
                   f"[{c['K_i_ci'][0]:.2f}, {c['K_i_ci'][1]:.2f}], K_p {c['K_p_ms']:.1f} ms "
                   f"[{c['K_p_ms_ci'][0]:.1f}, {c['K_p_ms_ci'][1]:.1f}], ΔT "
                   f"{c['delta_T_ms']:.1f} ms [{c['delta_T_ms_ci'][0]:.1f}, "
                   f"{c['delta_T_ms_ci'][1]:.1f}], RMS {c['rms_deg']:.1f}°")
    models = s.get("controller_models")
    if models:
        click.echo(f"controller models: best by AIC {models['best_aic'].upper()}, by BIC "
                   f"{models['best_bic'].upper()}; delay read {models['preferred_reading']} "
                   f"(ΔAIC wingbeat − continuous {models['reading_delta_aic']:+.1f})")
    attr = s.get("attribution")
    if attr:
        shares = {c["label"]: c["share_pct"] for c in attr["combinations"]}
        click.echo(f"stroke alone gives {_pct(shares['stroke'])} of the correction, deviation "
                   f"alone {_pct(shares['deviation'])}, wing pitch alone "
                   f"{_pct(shares['pitch'])} (hullrec attribute for all 8)")
    if s.get("extras_reason") and s.get("controller") is not None:
        click.echo(f"not computed: {s['extras_reason']}")
    click.echo(f"wrote {out}/wingbeats.csv and {out}/summary.json")


def _finite(x):
    """``x`` with NaN and infinite floats as None (for JSON)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def _pct(v) -> str:
    return "-" if v is None else f"{v:.0f} %"


@cli.command()
@click.argument("path", type=click.Path(exists=True))
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Frames per second (default: from OUT/MOVIE/summary.json).")
@click.option("--onset-frame", type=int, default=None,
              help="Frame number of the perturbation onset (default: from summary.json).")
@click.option("--baseline-beat", type=click.IntRange(min=0), default=None,
              help="Non-manoeuvring wingbeat to use (index in wingbeats.csv).")
@click.option("--corrective-beat", type=click.IntRange(min=0), default=None,
              help="Corrective wingbeat to use (index in wingbeats.csv).")
@click.option("--figure", type=click.Path(dir_okay=False), default=None,
              help="Draw the combinations' shares (the paper's Fig. 4) to this PNG.")
@user_errors
def attribute(path, fps, onset_frame, baseline_beat, corrective_beat, figure):
    """Which wing angle corrects pitch: the 8 combinations of stroke, deviation and wing pitch
    from a non-manoeuvring and a corrective wingbeat (PATH: OUT/MOVIE, or a kinematics CSV
    with --fps and --onset-frame)."""
    from .analysis.files import attribute_path

    a, name = attribute_path(path, fps=fps, onset_frame=onset_frame,
                             baseline_beat=baseline_beat, corrective_beat=corrective_beat)
    click.echo(f"non-manoeuvring beat {a.baseline_beat} (t {a.baseline_t_ms:.1f} ms), "
               f"corrective beat {a.corrective_beat} (t {a.corrective_t_ms:.1f} ms), "
               f"{a.period_ms:.2f} ms; all corrective: {a.correction_deg:+.3f}° per beat "
               f"(nose {'up' if a.direction > 0 else 'down'})")
    click.echo(f"{'corrective angles':<24} {'dpitch_deg':>10} {'torque_nNm':>10} "
               f"{'share':>7}")
    for c in a.combinations:
        share = "-" if not math.isfinite(c.share_pct) else f"{c.share_pct:.1f} %"
        click.echo(f"{c.label:<24} {c.delta_pitch_deg:>10.3f} {c.mean_torque_nNm:>10.3f} "
                   f"{share:>7}")
    if figure:
        from .report import write_attribution_figure

        click.echo(f"wrote {write_attribution_figure(a.to_dict(), figure, title=name)}")


@cli.command("fit-sinusoid")
@click.argument("table", type=click.Path(dir_okay=False))
@click.option("--time-column", default="t_ms", show_default=True, help="Time (ms).")
@click.option("--pitch-column", default="body_pitch_deg", show_default=True,
              help="Body pitch (deg).")
@click.option("--wing-column", default=None,
              help="Wing quantity Φ (deg) [default: phi_front_deg, stroke_amplitude_deg or "
                   "left_amplitude_deg, the first present].")
@click.option("--controller", default=None,
              help="Rows of this flight only (the 'controller' column of hullrec simulate).")
@click.option("--delay-ms", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Controller delay ΔT to assume (the paper: 0).")
@click.option("--window-ms", type=click.FloatRange(min=0), default=20.0, show_default=True,
              help="Savitzky–Golay window for θ̇ and θ̈ (0: plain differences).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Also write the fit as JSON.")
@click.option("--figure", type=click.Path(dir_okay=False), default=None,
              help="Draw Φ against Δθ, θ̇ and θ̈ with the PI prediction (PNG).")
@user_errors
def fit_sinusoid_command(table, time_column, pitch_column, wing_column, controller, delay_ms,
                         window_ms, output, figure):
    """Tethered fly under an imposed pitch oscillation: fit Φ = K_p θ̇ + K_i Δθ + Φ_mean,
    and test an added acceleration term (PID)."""
    import json

    from calibration.io import atomic_write_text

    from .analysis.files import sinusoid_file

    fit, data = sinusoid_file(table, time_column=time_column, pitch_column=pitch_column,
                              wing_column=wing_column, controller=controller,
                              delay_ms=delay_ms, window_ms=window_ms)
    r = fit.r2_single
    click.echo(f"{fit.n} rows of {data['wing_column']}, ΔT {fit.delay_ms:g} ms: PI K_i "
               f"{fit.K_i:.3f}, K_p {fit.K_p_ms:.2f} ms, Φ_mean {fit.phi_mean_deg:.2f}°, "
               f"R² {fit.r2:.3f}, RMS {fit.rms_deg:.2f}°")
    click.echo(f"straight line alone: R² {r['deflection']:.3f} against Δθ, {r['rate']:.3f} "
               f"against θ̇, {r['acceleration']:.3f} against θ̈")
    if fit.pid_identifiable:
        click.echo(f"PID: K_i {fit.K_i_pid:.3f}, K_p {fit.K_p_ms_pid:.2f} ms, K_d "
                   f"{fit.K_d_ms2:.3g} ms²")
    click.echo(fit.verdict)
    if output:
        record = {"table": str(table), "wing_column": data["wing_column"], **fit.to_dict()}
        atomic_write_text(output, json.dumps(_finite(record), indent=2) + "\n")
        click.echo(f"wrote {output}")
    if figure:
        from pathlib import Path

        from .report import write_sinusoid_figure

        click.echo(f"wrote {write_sinusoid_figure(data, fit.to_dict(), figure, Path(table).name)}")


@cli.command()
@click.argument("path", type=click.Path(exists=True, file_okay=False))
@user_errors
def report(path):
    """Figures of results: OUT/MOVIE/report.png, or for an output folder of many movies every
    movie's report and OUT/experiment_summary.csv and .png."""
    from pathlib import Path

    from .process import recover_outputs
    from .report import movie_output_dirs, write_experiment_report, write_movie_report

    path = Path(path)
    if path.name.startswith(".") and path.name.endswith((".partial", ".old")):
        raise InputError(f"{path}: a movie's outputs still being written (or left by a killed "
                         "run), not a complete set")
    if (path / "kinematics.csv").exists():
        click.echo(f"wrote {write_movie_report(path)}")
        return
    for d in path.iterdir():  # put back the old outputs of a run killed mid-swap
        if d.is_dir() and d.name.startswith(".") and d.name.endswith(".old"):
            recover_outputs(path / d.name[1:-len(".old")])
    movies = movie_output_dirs(path)
    if not movies:
        raise InputError(f"{path}: neither a movie's output folder (kinematics.csv, "
                         "summary.json) nor a folder of them")
    for m in movies:
        click.echo(f"wrote {write_movie_report(m)}")
    csv, png = write_experiment_report(path)
    click.echo(f"wrote {csv} and {png}")


class _FrameRange(click.ParamType):
    name = "A:B"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            a, b = str(value).split(":")
            out = (int(a) if a.strip() else None, int(b) if b.strip() else None)
        except ValueError:
            self.fail(f"{value!r} is not a frame range like 100:300 (either end may be left "
                      "out)", param, ctx)
        if None not in out and out[1] <= out[0]:
            self.fail(f"{value!r}: the end must come after the start", param, ctx)
        return out


@cli.command()
@click.argument("out_dir", type=click.Path(file_okay=False))
@click.option("--movie", "movie_dir", type=click.Path(file_okay=False), default=None,
              help="The movie directory (default: the one reconstruction.json names).")
@click.option("--calibration", type=click.Path(dir_okay=False), default=None,
              help="calibration.toml (default: the one reconstruction.json names, else the "
                   "movie's).")
@click.option("--frames", "frame_range", type=_FrameRange(), default=None,
              help="Only the frames A to B-1 (kinematics.csv frame numbers; A: or :B for an "
                   "open end) in the video.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Every N-th frame in the video.")
@click.option("--scale", type=click.FloatRange(min=0.25, max=8), default=1.0,
              show_default=True, help="Enlargement of the camera images in the video.")
@click.option("--format", "fmt", type=click.Choice(["mp4", "avi"]), default="mp4",
              show_default=True,
              help="mp4: MPEG-4 Part 2 (overlay.mp4); avi: Motion JPEG (overlay.avi).")
@click.option("--fps", "play_fps", type=click.FloatRange(min=1, max=240), default=30.0,
              show_default=True, help="Playback rate of the video (frames per second).")
@click.option("--worst", type=click.IntRange(min=0, max=48), default=12, show_default=True,
              help="Frames on the contact sheet overlay.png.")
@user_errors
def overlay(out_dir, movie_dir, calibration, frame_range, every, scale, fmt, play_fps, worst):
    """Draw the fitted fly over the footage: OUT/MOVIE/overlay.mp4 and overlay.png.

    OUT_DIR is a movie's output folder (hullrec process). The video shows the cameras side by
    side with the body axis (yellow, tail to head), the head (red), the dorsal direction
    (green), the wing hinges (white) and the wing models (left blue, right orange), and above
    them the frame number, time, quality flags, status and fit_score. overlay.png shows the
    frames with the lowest fit_score: per camera, silhouette and model together (green),
    silhouette only (red), model only (blue).
    """
    from .overlay import write_overlay

    res = write_overlay(out_dir, movie=movie_dir, calibration=calibration, frames=frame_range,
                        every=every, scale=scale, fmt=fmt, fps=play_fps, worst=worst,
                        progress=True)
    click.echo(f"wrote {res.video} ({res.frames} frames)")
    how = "lowest fit_score" if res.ranking == "fit_score" else \
        "no fit_score: worst status and quality flags"
    shown = ", ".join(map(str, res.sheet_frames)) or "none"
    click.echo(f"wrote {res.sheet} (frames {shown}; {how})")


@cli.command("export-mesh")
@click.argument("out_dir", type=click.Path(file_okay=False))
@click.option("--frame", type=int, required=True, help="A frame number of kinematics.csv.")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="The .glb or .ply file (default: OUT/MOVIE/frame_NNNNNN.glb, "
                   "frame_mNNNNNN.glb for a negative frame; files in OUT/MOVIE are deleted "
                   "when hullrec process redoes the movie, e.g. with --overwrite).")
@click.option("--hull", is_flag=True,
              help="Add the frame's voxels (cubes) from OUT/MOVIE/hull/ (hullrec process "
                   "--export-hull).")
@click.option("--units", type=click.Choice(["mm", "m"]), default="mm", show_default=True,
              help="Unit of the coordinates (glTF viewers take metres).")
@click.option("--schematic-body", "schematic_body", is_flag=True,
              help="Draw an assumed body (the default morphology's three ellipsoids) instead "
                   "of the movie's measured one.")
@click.option("--body-length", "body_length", type=click.FloatRange(min=0, min_open=True),
              default=None,
              help="Length of the schematic body (mm; default 2.4; only with "
                   "--schematic-body).")
@click.option("--movie", "movie_dir", type=click.Path(file_okay=False), default=None,
              help="The movie directory, to measure the body again for outputs made without "
                   "body_template.npz (default: the one reconstruction.json names).")
@click.option("--calibration", type=click.Path(dir_okay=False), default=None,
              help="calibration.toml for that (default: the recorded one, else the movie's).")
@user_errors
def export_mesh(out_dir, frame, output, hull, units, schematic_body, body_length, movie_dir,
                calibration):
    """Write one frame's fitted fly as a 3D file (.glb or .ply) for any 3D viewer.

    In the lab frame (z up): the movie's own body as measured (the surface of its body
    template, OUT/MOVIE/body_template.npz, lightly smoothed; for outputs made before that file
    existed it is measured again from the movie) at the frame's position and attitude, the
    wings as the fitted wing models at the frame's angles, and with --hull the frame's voxels.

    The default file lies in OUT/MOVIE, which the next hullrec process of the movie
    (--overwrite, or changed inputs) replaces as a whole: copy exports elsewhere, or give -o.
    """
    from .mesh import write_mesh

    res = write_mesh(out_dir, frame, output, hull=hull, units=units,
                     schematic_body=schematic_body, body_length_mm=body_length,
                     movie=movie_dir, calibration=calibration)
    click.echo(f"wrote {res.path} (frame {res.frame}: {', '.join(res.parts)}; {res.units}; "
               f"{res.body} body)")


def main() -> None:
    """Entry point of the ``hullrec`` console script."""
    cli()
