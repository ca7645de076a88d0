"""The ``hullrec`` command line.

A thin layer: parse options, configure logging, call the file-level jobs, print their tables.
Bad input ends with a one-line ``Error: ...`` message and exit status 1, never a traceback.
"""

from __future__ import annotations

import functools
import logging

import click

from calibration import CalibrationError, PixelConvention, write_calibration

from .calibrate import calibrate_points_file, calibrate_wand_files, convert_calibration_file
from .errors import InputError

log = logging.getLogger("hullrec")

#: Errors that are the user's input, not a bug: shown as one line.
USER_ERRORS = (CalibrationError, InputError, OSError)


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
            help="Pixel convention of the input image coordinates (CONVENTIONS.md).",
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


def main() -> None:
    """Entry point of the ``hullrec`` console script."""
    cli()
