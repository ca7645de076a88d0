"""``hullrec generate``: a complete synthetic movie directory with exact ground truth.

Writes, atomically (a temporary folder renamed at the end)::

    OUT_DIR/
      xy.avi  xz.avi  yz.avi      # or xy/ xz/ yz/ folders of PNG frames, or xy.cine ...
      movie.toml                  # fps, onset_frame, pulse_ms, notes
      calibration.toml            # the rig
      truth.csv                   # kinematics.csv columns, exact values (+ extras)
      truth.json                  # every parameter that produced the movie

Phantom ``.cine`` files (``movie_format="cine"``) are numbered from the camera's trigger as a
lab's are: the trigger comes ``trigger_offset`` frames after the pulse onset (0: the pulse
triggers the cameras), so the frames before it are negative; ``truth.csv`` carries the same
numbers. ``movie.toml`` then gives no ``fps`` (the files record it) and, when the trigger is
the onset, no ``onset_frame`` (the onset is taken from the trigger).

With ``drift_out`` (``hullrec generate --drift-out CAM``) the fly drifts steadily out of one
camera's image while it stays in the others' (:class:`Drift`): its path gets a constant
velocity along that camera's image ``u`` axis, and that camera is aimed off the volume's
centre (its principal point moved along ``u``) so that the body's centroid crosses the image
border at the middle of the movie. ``truth.csv`` holds the drifted path, exactly.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from calibration import write_calibration
from calibration.io import atomic_write_text
from calibration.synthetic import lab_rig
from hullrec.angles import body_angles, body_rotation

from ..cinefile import CineInfo, CineWriter
from ..errors import InputError
from ..movies import FrameWriter
from ..tables import kinematics_table
from .dynamics import Controller, simulate
from .family import draw_variation, fit_background
from .flymodel import FlyModel
from .render import Optics, Renderer
from .scenarios import (
    SCENARIOS,
    flight_config,
    flight_states,
    max_deflection,
    pulse_for_deflection,
)

__all__ = ["FORMATS", "Drift", "GenerateOptions", "drift_rig", "drift_states", "generate_movie",
           "plan_drift", "read_backgrounds"]

log = logging.getLogger(__name__)

#: Camera file formats: FFV1 video, PNG folders, Phantom .cine.
FORMATS = ("avi", "png", "cine")
#: Bit depths of a generated .cine: 8-bit pixels, or 16-bit words holding 12 or 16 bits.
CINE_BITS = (8, 12, 16)


@dataclass(frozen=True)
class GenerateOptions:
    """What to generate.

    Attributes
    ----------
    scenario : str
        A key of :data:`pipeline.sim.scenarios.SCENARIOS`.
    frames : int or None
        Movie length (default: the scenario's).
    fps : float
    seed : int
        Seeds the rig, the wingbeat phase at onset, the backgrounds and the noise.
    controller : Controller
        The simulated fly's controller (default PI, K_i 0.3, K_p 7 ms, ΔT 6 ms).
    pulse_ms : float
        Pulse duration.
    pulse_accel : float or None
        Pulse magnitude (rad/s²); default: found to give the scenario's deflection.
    optics : Optics
        Image formation, noise and motion blur.
    image_size : (int, int)
    mm_per_px : float or None
        Image scale of the rig at the centre of the volume (default: the scenario's).
    pre_ms : float or None
        Movie time before the pulse onset (default: the scenario's).
    legs, pin : bool
    movie_format : str
        ``"avi"`` (FFV1 video per camera, the default), ``"png"`` (a folder of PNG frames per
        camera) or ``"cine"`` (an uncompressed Phantom ``.cine`` per camera).
    cine_bits : int
        Bit depth of a ``.cine``: 8 (8-bit pixels) or 12 or 16 (16-bit words; 12 is what
        Phantom cameras record). The picture is the same, scaled to the full range.
    trigger_offset : int
        ``.cine`` only: the cameras are triggered this many frames after the pulse onset
        (negative: before it); the trigger is their image number 0.
    vary : int or None
        Draw the fly, rig and footage from the family of :mod:`pipeline.sim.family` with
        this seed (then ``optics``, ``image_size``, ``mm_per_px``, ``legs`` and ``pin`` come
        from the draw, except that ``pin=False`` still leaves the pin out).
    backgrounds : tuple of numpy.ndarray or None
        Real backgrounds, one per camera in calibration order (DN, any size: turned and
        cropped, or enlarged, to each image), composited as background × transmission.
    drift_out : str or None
        Name of a camera the fly drifts out of during the movie (:class:`Drift`); not with
        ``vary``.
    drift_mm_per_s : float or None
        Speed of that drift (mm/s); default :data:`DRIFT_FIELD_SHARE` of the camera's field of
        view over the movie.
    """

    scenario: str = "pitch-up"
    frames: int | None = None
    fps: float = 8000.0
    seed: int = 0
    controller: Controller = field(default_factory=Controller)
    pulse_ms: float = 5.0
    pulse_accel: float | None = None
    optics: Optics = field(default_factory=Optics)
    image_size: tuple[int, int] = (512, 512)
    mm_per_px: float | None = None
    pre_ms: float | None = None
    legs: bool = False
    pin: bool = True
    movie_format: str = "avi"
    cine_bits: int = 12
    trigger_offset: int = 0
    vary: int | None = None
    backgrounds: tuple | None = None
    drift_out: str | None = None
    drift_mm_per_s: float | None = None


#: Default drift of ``--drift-out``: this share of the camera's field of view (its image width
#: in mm at the fly) over the whole movie.
DRIFT_FIELD_SHARE = 0.4


@dataclass(frozen=True)
class Drift:
    """A steady drift of the fly out of one camera's image.

    Attributes
    ----------
    camera : str
        The camera the fly leaves.
    direction : tuple of float, shape (3,)
        Unit vector (lab frame) of the drift: the direction in which that camera's image
        coordinate ``u`` grows fastest at the fly (normal to its line of sight).
    mm_per_s : float
        Speed of the drift.
    t_mid_s : float
        Time (s from the pulse onset) of the movie's middle, where the drift is zero (the
        drifted path is still centred in the view).
    shift_px : float
        Added to that camera's ``u`` (its principal point moved along ``u``): the fly's
        centroid lies on the image's right border (``u = width - 0.5``) at ``t_mid_s``.
    """

    camera: str
    direction: tuple[float, float, float]
    mm_per_s: float
    t_mid_s: float
    shift_px: float

    def offset(self, t: np.ndarray) -> np.ndarray:
        """Displacement (mm, lab frame) of the fly at times ``t`` (s), shape (n, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.outer(self.mm_per_s * (t - self.t_mid_s), self.direction)

    def to_dict(self) -> dict:
        return {"camera": self.camera, "direction_lab": list(self.direction),
                "mm_per_s": self.mm_per_s, "t_mid_ms": 1e3 * self.t_mid_s,
                "shift_px": self.shift_px}


def _u_gradient(dlt: np.ndarray, x: np.ndarray) -> tuple[float, np.ndarray]:
    """Image coordinate ``u`` of point ``x`` (mm) and its gradient (px/mm), for one DLT."""
    L = np.asarray(dlt, dtype=float)
    den = L[8:11] @ x + 1.0
    u = (L[0:3] @ x + L[3]) / den
    return float(u), (L[0:3] - u * L[8:11]) / den


def plan_drift(rig, camera: str, centre: np.ndarray, times_s: np.ndarray,
               mm_per_s: float | None = None) -> Drift:
    """The drift that takes the fly out of ``camera``'s image in mid-movie.

    Parameters
    ----------
    rig : calibration.Calibration
        The cameras (OpenCV pixels, mm).
    camera : str
        The camera to leave.
    centre : numpy.ndarray, shape (3,)
        The fly's centroid (mm) at the middle of the movie, before the drift.
    times_s : numpy.ndarray, shape (n,)
        The frames' times (s).
    mm_per_s : float, optional
        Speed; default :data:`DRIFT_FIELD_SHARE` of the camera's image width (in mm at
        ``centre``) over the movie's duration.

    Raises
    ------
    InputError
        An unknown camera, or a speed that is not positive.
    """
    names = [c.name for c in rig.cameras]
    if camera not in names:
        raise InputError(f"--drift-out {camera}: no such camera (the rig has "
                         f"{', '.join(names)})")
    cam = rig.cameras[names.index(camera)]
    u, grad = _u_gradient(cam.dlt, np.asarray(centre, dtype=float))
    px_per_mm = float(np.linalg.norm(grad))
    times_s = np.asarray(times_s, dtype=float)
    duration = float(times_s[-1] - times_s[0])
    if mm_per_s is None:
        mm_per_s = DRIFT_FIELD_SHARE * cam.width / px_per_mm / max(duration, 1e-9)
    if not (np.isfinite(mm_per_s) and mm_per_s > 0):
        raise InputError(f"--drift-mm-per-s {mm_per_s:g}: the drift speed must be positive")
    return Drift(camera=camera, direction=tuple(float(v) for v in grad / px_per_mm),
                 mm_per_s=float(mm_per_s), t_mid_s=0.5 * float(times_s[0] + times_s[-1]),
                 shift_px=float(cam.width - 0.5 - u))


def drift_rig(rig, drift: Drift):
    """The rig with the drift's camera aimed off: ``u`` of that camera plus ``shift_px``
    (an exact change of its DLT: ``L1..L4 += shift · (L9, L10, L11, 1)``)."""
    from calibration import Calibration

    cams = []
    for c in rig.cameras:
        if c.name == drift.camera:
            L = np.array(c.dlt, dtype=float)
            L[0:3] += drift.shift_px * L[8:11]
            L[3] += drift.shift_px
            c = replace(c, dlt=L)
        cams.append(c)
    return Calibration(tuple(cams), up=rig.up, units=rig.units)


def drift_states(states, drift: Drift | None):
    """``states`` (:class:`pipeline.sim.scenarios.FlightStates`) moved by the drift."""
    if drift is None:
        return states
    return replace(states, position=states.position + drift.offset(states.t))


_IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")


def read_backgrounds(folder: str | os.PathLike, n: int = 3) -> tuple[np.ndarray, ...]:
    """The background images of a folder, one per camera in name order, as 8-bit DN.

    Raises
    ------
    InputError
        Not a folder, not ``n`` images, or an image that cannot be read (the message names it).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder of background images")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
    if len(files) != n:
        raise InputError(f"{folder}: {len(files)} background images, need one per camera ({n})")
    out = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None or img.size == 0:
            raise InputError(f"{f}: not a readable image")
        if img.ndim == 3:
            img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
        img = img.astype(np.float32)
        if img.max() > 255:
            img /= 257.0  # 16-bit to the renderer's 8-bit range
        out.append(img)
    return tuple(out)


def _finite_or_none(x: float):
    return float(x) if np.isfinite(x) else None


def _movie_toml(fps, onset, pulse_ms, notes):
    """``movie.toml``; ``fps`` or ``onset`` None leaves the key out (the camera files say)."""
    lines = ([f"fps = {fps!r}"] if fps is not None else []) + \
        ([f"onset_frame = {onset}"] if onset is not None else []) + \
        [f"pulse_ms = {pulse_ms!r}", f"notes = {json.dumps(notes)}"]
    return "\n".join(lines) + "\n"


def _cine_info(path: Path, options: GenerateOptions, *, size: tuple[int, int],
               first_no: int, frames: int, exposure_us: float, description: str = ""
               ) -> CineInfo:
    """The header of one camera's ``.cine``, checked (:meth:`CineInfo.check`).

    Parameters
    ----------
    path : Path
        The file, or the movie directory (named in errors).
    options : GenerateOptions
        Its ``cine_bits`` and ``fps``.
    size : (int, int)
        Width and height (px).
    first_no : int
        The first image's number (from the trigger).
    frames : int
    exposure_us : float
    description : str

    Raises
    ------
    InputError
        A header the format cannot hold (image numbers beyond 32 bits, from
        ``--trigger-offset``; an exposure of 2³² ns, 4.29 s, or more; an image side beyond
        65535 px; image times before 1970 or after 2106), naming the file and the problem.
    """
    if not (math.isfinite(exposure_us) and exposure_us >= 0):
        raise InputError(f"{path}: exposure {exposure_us!r} µs (a .cine needs a finite one)")
    bits = options.cine_bits
    info = CineInfo(width=int(size[0]), height=int(size[1]), bit_count=8 if bits == 8 else 16,
                    real_bpp=bits, fps=float(options.fps),
                    exposure_ns=round(exposure_us * 1000), first_image_no=int(first_no),
                    image_count=int(frames), description=description)
    try:
        info.check()
    except ValueError as exc:
        raise InputError(f"{path}: a .cine header cannot hold this movie: {exc} (see "
                         "--trigger-offset, --exposure-us, --image-size, --frames)") from None
    return info


def _check_format(options: GenerateOptions, out: Path, *, sizes, first_no: int, frames: int,
                  exposure_us: float) -> None:
    """The movie format and, for a ``.cine``, its headers (:func:`_cine_info`) before any
    work; ``sizes``: each camera's (width, height) as far as known.

    Raises
    ------
    InputError
        An unknown format, a trigger offset without ``.cine``, a bit depth or frame rate a
        ``.cine`` cannot record, or a header it cannot hold.
    """
    if options.movie_format not in FORMATS:
        raise InputError(f"unknown movie format {options.movie_format!r} (choose from "
                         f"{', '.join(FORMATS)})")
    cine = options.movie_format == "cine"
    if options.trigger_offset and not cine:
        raise InputError("a trigger offset needs the .cine format (only a .cine records its "
                         "trigger): use --format cine")
    if options.drift_out is not None and options.vary is not None:
        raise InputError("--drift-out cannot be combined with --vary (the drawn rig is sized "
                         "to hold the fly's path)")
    if options.drift_mm_per_s is not None and options.drift_out is None:
        raise InputError("--drift-mm-per-s needs --drift-out CAM")
    if not cine:
        return
    if options.cine_bits not in CINE_BITS:
        raise InputError(f"a .cine of {options.cine_bits} bits: choose 8, 12 or 16")
    if not float(options.fps).is_integer():
        raise InputError(f"--fps {options.fps:g}: a .cine records a whole frame rate (Hz)")
    for size in sizes:
        _cine_info(out, options, size=size, first_no=first_no, frames=frames,
                   exposure_us=exposure_us)


def generate_movie(out_dir: str | os.PathLike, options: GenerateOptions, *,
                   overwrite: bool = False, progress: bool = True) -> Path:
    """Simulate, render and write one movie directory; returns its path."""
    if options.scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {options.scenario!r} (choose from "
                         f"{', '.join(SCENARIOS)})")
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"{out}: exists and is not empty (use --overwrite)")
    video = options.movie_format == "avi"
    cine = options.movie_format == "cine"
    sc = SCENARIOS[options.scenario]
    if options.pre_ms is not None:
        sc = replace(sc, pre_ms=options.pre_ms)
    frames = options.frames or sc.frames
    fps = options.fps
    variation = None if options.vary is None else draw_variation(options.vary)
    if variation is not None:
        sc = variation.scenario(sc)
    onset = round(sc.pre_ms * 1e-3 * fps)
    # the cameras' frame numbers: from the trigger for a .cine (trigger_offset frames after
    # the onset), from 0 otherwise
    first_no = -(onset + options.trigger_offset) if cine else 0
    onset_no = first_no + onset
    # (a family draw's images may grow to hold the fly's path: checked again when written)
    _check_format(options, out, first_no=first_no, frames=frames,
                  sizes=[options.image_size] if variation is None else
                  [c.size for c in variation.cameras],
                  exposure_us=(options.optics if variation is None else
                               variation.optics).exposure_us)
    w, h = options.image_size
    if video and options.vary is None and (w % 2 or h % 2):
        raise InputError(f"--image-size {w}x{h}: a video needs an even width and height "
                         "(or use --format png)")
    rng = np.random.default_rng(options.seed)
    if variation is None:
        rig = lab_rig(seed=options.seed, size=options.image_size,
                      mm_per_px=options.mm_per_px or sc.mm_per_px)
    phase = float(rng.uniform(0, 360))
    cfg = flight_config(sc, fps=fps, frames=frames, controller=options.controller,
                        pulse_ms=options.pulse_ms)
    cfg = replace(cfg, stroke=replace(cfg.stroke, phase_deg=phase))
    t0 = time.perf_counter()
    if sc.deflection_deg is None and options.pulse_accel is None:
        result = simulate(cfg)
        accel = 0.0
    elif options.pulse_accel is not None:
        accel = options.pulse_accel
        result = simulate(replace(cfg, pulse=replace(cfg.pulse, accel_rad_s2=accel)))
    else:
        accel, result = pulse_for_deflection(cfg, sc.deflection_deg)
    log.info("simulated the flight in %.1f s", time.perf_counter() - t0)

    frame_idx = np.arange(frames)
    t_frames = (frame_idx - onset) / fps
    # centre the fly's path in the cameras' common view
    provisional = flight_states(result, t_frames, sc, np.zeros(3))
    origin = -provisional.position.mean(axis=0)
    states = flight_states(result, t_frames, sc, origin)

    if variation is None:
        model = FlyModel(morphology=cfg.morphology, legs=options.legs, pin=options.pin)
        optics = options.optics
    else:
        model = variation.model(pin=options.pin)
        optics = variation.optics
        rig = variation.rig(float(np.ptp(states.position, axis=0).max()))
    drift = None
    if options.drift_out is not None:
        mid = flight_states(result, [0.5 * (t_frames[0] + t_frames[-1])], sc, origin)
        drift = plan_drift(rig, options.drift_out, mid.position[0], t_frames,
                           options.drift_mm_per_s)
        rig = drift_rig(rig, drift)
        states = drift_states(states, drift)
    backgrounds = None
    if options.backgrounds is not None:
        if len(options.backgrounds) != len(rig.cameras):
            raise ValueError(f"{len(options.backgrounds)} backgrounds for "
                             f"{len(rig.cameras)} cameras")
        crops = ([c.background_crop for c in variation.cameras] if variation is not None
                 else [(0.5, 0.5, 0)] * len(rig.cameras))
        backgrounds = [fit_background(b, (c.width, c.height), crop) for b, c, crop
                       in zip(options.backgrounds, rig.cameras, crops, strict=True)]
    renderer = Renderer(rig, optics, seed=int(rng.integers(2**31)), backgrounds=backgrounds)
    lamp = np.random.default_rng([options.seed, 0x1a])
    offsets = optics.sample_offsets()

    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    kind = (f"lab-like rig, seed {options.seed}" if variation is None
            else f"rig of the family draw --vary {options.vary}")
    vary = "" if variation is None else f" --vary {options.vary}"
    if drift is not None:
        vary += f" --drift-out {drift.camera} --drift-mm-per-s {drift.mm_per_s:.4g}"
        kind += f", {drift.camera} aimed {drift.shift_px:.1f} px off (--drift-out)"
    notes = (f"hullrec generate --scenario {sc.name} --seed {options.seed}{vary}: "
             f"{sc.description}")
    bits = options.cine_bits if cine else 8
    writers: list = []
    try:
        for c in rig.cameras:
            if cine:
                path = tmp / f"{c.name}.cine"
                writers.append(CineWriter(path, _cine_info(
                    out / path.name, options, size=(c.width, c.height), first_no=first_no,
                    frames=frames, exposure_us=optics.exposure_us, description=notes)))
            else:
                writers.append(FrameWriter(tmp / (f"{c.name}.avi" if video else c.name)))
        t0 = time.perf_counter()
        for i in tqdm(range(frames), desc=f"render {out.name}", unit="frame",
                      disable=None if progress else True):
            sub = drift_states(flight_states(result, t_frames[i] + offsets, sc, origin), drift)
            images = renderer.render([model.pose(sub.state(k)) for k in range(len(offsets))],
                                     light=optics.light(t_frames[i], lamp), bits=bits)
            for w, img in zip(writers, images, strict=True):
                w.write(img)
        for w in writers:
            w.close()
        render_s = time.perf_counter() - t0
        write_calibration(tmp / "calibration.toml", rig, comment=f"hullrec generate: {kind}")
        # a .cine records its rate, and its trigger gives the onset unless they differ
        toml_fps = None if cine else fps
        toml_onset = None if cine and onset_no == 0 else onset_no
        atomic_write_text(tmp / "movie.toml", _movie_toml(toml_fps, toml_onset,
                                                          options.pulse_ms, notes))
        t_sim = result.t
        extra = {
            "phi_front_deg": np.interp(t_frames, t_sim, result.phi_front),
            "pitch_torque_nNm": np.interp(t_frames, t_sim, result.torque[:, 1]) * 1e9,
            "com_x_mm": np.interp(t_frames, t_sim, result.x) * 1e3,
            "com_z_mm": np.interp(t_frames, t_sim, result.z) * 1e3,
            # the simulator's planar pitch, continuous past ±90° (body_pitch_deg follows
            # docs/conventions.md: asin(x_b·z), with yaw and roll turning by 180° beyond 90°)
            "body_pitch_continuous_deg": np.degrees(states.body[:, 1]),
        }
        body = np.column_stack(body_angles(body_rotation(*states.body.T)))
        table = kinematics_table(first_no + frame_idx, fps, onset_no, states.position, body,
                                 states.left, states.right, extra)
        atomic_write_text(tmp / "truth.csv", table.to_csv(index=False, float_format="%.10g"))
        truth = {
            "generator": "hullrec generate",
            "scenario": asdict(sc),
            "seed": options.seed,
            "fps": fps,
            "frames": frames,
            "onset_frame": onset_no,
            "first_frame": first_no,
            "pulse": {"accel_rad_s2": accel, "start_ms": 0.0, "duration_ms": options.pulse_ms,
                      "torque_nNm": accel * cfg.morphology.pitch_inertia_kg_m2 * 1e9},
            "max_pitch_deflection_deg": _finite_or_none(max_deflection(result)),
            "controller": asdict(cfg.controller),
            "settle_controller": asdict(cfg.settle_controller),
            "pitch_ref_deg": cfg.pitch_ref_deg,
            "stroke": asdict(result.stroke),
            "morphology": cfg.morphology.to_dict(),
            "fly_model": {"legs": model.legs, "pin": model.pin,
                          "morphology": model.morphology.to_dict(),
                          "shape": model.shape.to_dict(),
                          "hinges_body_mm": {side: model.hinge_body(side).tolist()
                                             for side in ("left", "right")},
                          "wing_area_mm2": model.wing_area_mm2},
            "variation": None if variation is None else variation.to_dict(),
            "real_backgrounds": backgrounds is not None,
            "origin_mm": origin.tolist(),
            "drift": None if drift is None else drift.to_dict(),
            "optics": optics.to_dict(),
            "cameras": [{"name": c.name, "width": c.width, "height": c.height,
                         "dlt": c.dlt.tolist()} for c in rig.cameras],
            "video": video,
            "format": options.movie_format,
            "cine": {"bit_count": 8 if bits == 8 else 16, "real_bpp": bits,
                     "first_image_no": first_no, "trigger_offset_frames":
                     options.trigger_offset, "trigger_time": writers[0].info.trigger_time,
                     "exposure_ns": writers[0].info.exposure_ns} if cine else None,
            "render_seconds": render_s,
        }
        atomic_write_text(tmp / "truth.json", json.dumps(truth, indent=2) + "\n")
    except BaseException:
        for w in writers:  # (those closed already: nothing to do)
            with contextlib.suppress(OSError):
                w.close(ok=False)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return out
