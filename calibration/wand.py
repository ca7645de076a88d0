"""Wand calibration by sparse bundle adjustment (the easyWand workflow).

Input: the two ends of a rigid wand digitized in every camera over many frames, its length,
optionally unpaired background points, and a rough focal length. Steps:

1. the camera pair sharing the most points is initialised from the essential matrix (OpenCV,
   RANSAC), points triangulated and scaled to the wand length;
2. every other camera is added by PnP (RANSAC) on the points triangulated so far;
3. cameras (extrinsics; focal length and principal point optionally) and all 3D points are
   bundle-adjusted together with the wand-length constraint, with a sparse Jacobian
   (``scipy.optimize.least_squares``), first with a robust loss;
4. observations beyond mean + ``outlier_sd`` SD of the reprojection errors are flagged and the
   adjustment is repeated without them, until no new outlier appears.

The 3D frame is that of the first camera of the initial pair, moved so that the origin is the
centroid of the wand points. Align it afterwards (:mod:`calibration.frame`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.optimize
import scipy.sparse
from scipy.spatial.transform import Rotation

from .dlt import dlt_from_matrix, reprojection_stats, triangulate
from .errors import CalibrationError
from .model import Calibration, Camera

__all__ = ["WandCalibration", "calibrate_wand"]

log = logging.getLogger(__name__)

MIN_SHARED = 8  # points shared by the initial camera pair
MIN_PNP = 6  # triangulated points a camera must see to be added


@dataclass(frozen=True, eq=False)
class WandCalibration:
    """Result of :func:`calibrate_wand`.

    Attributes
    ----------
    calibration : Calibration
        DLT cameras (OpenCV pixels) with per-camera statistics in ``Camera.stats``: ``rms_px``
        (RMS per coordinate, easyWand style), ``mean_px`` (mean Euclidean distance, Argus style),
        ``n_points`` (observations used), ``focal_px``.
    wand_points : numpy.ndarray, shape (n_frames, 2, 3)
        Reconstructed wand ends (mm), NaN where not reconstructed.
    unpaired_points : numpy.ndarray, shape (n_unpaired, 3)
    wand_outliers : numpy.ndarray of bool, shape (n_frames, 2, n_cameras)
        Observations rejected as outliers.
    unpaired_outliers : numpy.ndarray of bool, shape (n_unpaired, n_cameras)
    wand_lengths : numpy.ndarray, shape (n_frames,)
        Reconstructed wand length per frame (mm), NaN where an end is missing.
    wand_length : float
        The nominal wand length used (mm).
    """

    calibration: Calibration
    wand_points: np.ndarray
    unpaired_points: np.ndarray
    wand_outliers: np.ndarray
    unpaired_outliers: np.ndarray
    wand_lengths: np.ndarray
    wand_length: float

    @property
    def wand_score(self) -> float:
        """easyWand's wand score: 100 · std(length) / mean(length) (≤ 1 is good)."""
        lengths = self.wand_lengths[np.isfinite(self.wand_lengths)]
        return float(100 * np.std(lengths) / np.mean(lengths))

    @property
    def n_outliers(self) -> int:
        return int(self.wand_outliers.sum() + self.unpaired_outliers.sum())


@dataclass(frozen=True)
class _Layout:
    """Where each camera's parameters sit in the bundle-adjustment vector."""

    n_cams: int
    fixed: int  # camera whose extrinsics define the frame
    fit_focal: bool
    fit_principal: bool

    @property
    def per_cam(self) -> int:
        return 6 + int(self.fit_focal) + 2 * int(self.fit_principal)

    @property
    def n_cam_params(self) -> int:
        return self.n_cams * self.per_cam


def _pinhole_matrix(f, c):
    return np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])


def _project_cams(rvec, tvec, f, c, pts):
    """Project (M, 3) points, one camera per row: ``rvec, tvec, c`` (M, 3|2), ``f`` (M,)."""
    xc = Rotation.from_rotvec(rvec).apply(pts) + tvec
    return f[:, None] * xc[:, :2] / xc[:, 2:3] + c


def _select_pair(seen: np.ndarray) -> tuple[int, int, int]:
    best = (-1, -1, -1)
    n_cams = seen.shape[1]
    for i in range(n_cams):
        for j in range(i + 1, n_cams):
            n = int(np.sum(seen[:, i] & seen[:, j]))
            if n > best[2]:
                best = (i, j, n)
    return best


def _triangulate_pinholes(ks, rs, ts, obs, cams):
    """Triangulate (n_pts, n_cams, 2) observations with the given cameras ``K [R | t]``."""
    mats = np.stack([ks[c] @ np.column_stack([rs[c], ts[c]]) for c in cams])
    return triangulate(mats, obs[:, cams].transpose(1, 0, 2)).points


def _initialise(obs, wand_pairs, length, ks, names):
    """Initial poses of all cameras (rotations, translations) and 3D points."""
    _n_pts, n_cams, _ = obs.shape
    seen = np.all(np.isfinite(obs), axis=2)
    i, j, n_shared = _select_pair(seen)
    if n_shared < MIN_SHARED:
        raise CalibrationError(
            f"no two cameras see at least {MIN_SHARED} common wand points "
            f"(best pair: {n_shared}); the wand must be seen by two or more cameras"
        )
    both = seen[:, i] & seen[:, j]
    pn = [cv2.undistortPoints(obs[both, c][:, None, :], ks[c], None)[:, 0] for c in (i, j)]
    thr = 3.0 / np.mean([ks[i][0, 0], ks[j][0, 0]])
    e, mask = cv2.findEssentialMat(pn[0], pn[1], np.eye(3), method=cv2.RANSAC, prob=0.9999,
                                   threshold=thr)
    if e is None or e.shape != (3, 3):
        e = e[:3] if e is not None and e.shape[0] > 3 else None
    if e is None:
        raise CalibrationError(
            f"cameras {names[i]} and {names[j]}: could not estimate their relative pose"
        )
    _, r, t, _ = cv2.recoverPose(e, pn[0], pn[1], np.eye(3), mask=mask)
    rs = [np.eye(3) for _ in range(n_cams)]
    ts = [np.zeros(3) for _ in range(n_cams)]
    rs[j], ts[j] = r, t[:, 0]
    placed = [i, j]
    pts = _triangulate_pinholes(ks, rs, ts, obs, placed)
    lengths = np.linalg.norm(pts[wand_pairs[:, 0]] - pts[wand_pairs[:, 1]], axis=1)
    lengths = lengths[np.isfinite(lengths)]
    if len(lengths) == 0:
        raise CalibrationError(
            f"cameras {names[i]} and {names[j]}: no frame with both wand ends seen by both; "
            "cannot fix the scale"
        )
    s = length / np.median(lengths)
    ts[j] = ts[j] * s
    pts = pts * s
    while len(placed) < n_cams:
        have = np.all(np.isfinite(pts), axis=1)
        rest = [c for c in range(n_cams) if c not in placed]
        counts = [int(np.sum(have & seen[:, c])) for c in rest]
        c = rest[int(np.argmax(counts))]
        use = have & seen[:, c]
        if use.sum() < MIN_PNP:
            raise CalibrationError(
                f"camera {names[c]}: sees only {int(use.sum())} wand points that other cameras "
                f"also see (need {MIN_PNP})"
            )
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            pts[use], obs[use, c], ks[c], None, reprojectionError=8.0, iterationsCount=500,
            flags=cv2.SOLVEPNP_EPNP,
        )
        if not ok:
            raise CalibrationError(f"camera {names[c]}: could not find its pose (PnP failed)")
        ok, rvec, tvec = cv2.solvePnP(pts[use], obs[use, c], ks[c], None, rvec, tvec,
                                      useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        rs[c], ts[c] = cv2.Rodrigues(rvec)[0], tvec[:, 0]
        placed.append(c)
        pts = _triangulate_pinholes(ks, rs, ts, obs, placed)
    return i, rs, ts, pts


def _sparsity(layout, cam_idx, pt_idx, n_pts, pairs):
    n_obs = len(cam_idx)
    n_par = layout.n_cam_params + 3 * n_pts
    rows, cols = [], []
    base = 2 * np.arange(n_obs)
    free = cam_idx != layout.fixed  # the fixed camera's extrinsics are constants
    for k in range(layout.per_cam):
        on = free if k < 6 else np.ones(n_obs, dtype=bool)
        for d in range(2):
            rows.append(base[on] + d)
            cols.append(cam_idx[on] * layout.per_cam + k)
    for k in range(3):
        for d in range(2):
            rows.append(base + d)
            cols.append(layout.n_cam_params + 3 * pt_idx + k)
    wrow = 2 * n_obs + np.arange(len(pairs))
    for end in range(2):
        for k in range(3):
            rows.append(wrow)
            cols.append(layout.n_cam_params + 3 * pairs[:, end] + k)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    return scipy.sparse.coo_matrix(
        (np.ones(len(rows)), (rows, cols)), shape=(2 * n_obs + len(pairs), n_par)
    ).tocsr()


def _unpack(x, layout, f0, c0):
    cams = x[: layout.n_cam_params].reshape(layout.n_cams, layout.per_cam)
    rvec, tvec = cams[:, 0:3].copy(), cams[:, 3:6].copy()
    k = 6
    f = cams[:, k] if layout.fit_focal else f0
    k += int(layout.fit_focal)
    c = cams[:, k : k + 2] if layout.fit_principal else c0
    rvec[layout.fixed] = 0.0
    tvec[layout.fixed] = 0.0
    return rvec, tvec, f, c, x[layout.n_cam_params :].reshape(-1, 3)


def _bundle_adjust(x0, layout, f0, c0, obs, cam_idx, pt_idx, pairs, length, w_len, loss):
    target = obs.reshape(-1)

    def fun(x):
        rvec, tvec, f, c, pts = _unpack(x, layout, f0, c0)
        uv = _project_cams(rvec[cam_idx], tvec[cam_idx], f[cam_idx], c[cam_idx], pts[pt_idx])
        lens = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
        return np.concatenate([uv.reshape(-1) - target, w_len * (lens - length)])

    sparsity = _sparsity(layout, cam_idx, pt_idx, len(x0[layout.n_cam_params:]) // 3, pairs)
    res = scipy.optimize.least_squares(
        fun, x0, jac_sparsity=sparsity, method="trf", x_scale="jac", loss=loss, f_scale=1.0,
        tr_solver="lsmr", max_nfev=200, xtol=1e-12, ftol=1e-12,
    )
    return res.x


def calibrate_wand(
    wand_uv: np.ndarray,
    wand_length: float,
    *,
    image_sizes,
    focal_px: float | np.ndarray = 6000.0,
    names: tuple[str, ...] | None = None,
    unpaired_uv: np.ndarray | None = None,
    fit_focal: bool = True,
    fit_principal_point: bool = False,
    outlier_sd: float = 3.0,
) -> WandCalibration:
    """Calibrate cameras from a digitized wand, easyWand style.

    Parameters
    ----------
    wand_uv : array_like, shape (n_frames, 2, n_cameras, 2)
        Both wand ends per frame and camera, OpenCV pixels, NaN where not digitized.
    wand_length : float
        Distance between the wand ends (mm).
    image_sizes : sequence of (width, height)
        Per camera; the principal point starts at the image centre.
    focal_px : float or array_like of shape (n_cameras,)
        Focal length guess (px); refined when ``fit_focal``.
    names : tuple of str, optional
        Camera names; default ``cam1..camN``.
    unpaired_uv : array_like, shape (n_unpaired, n_cameras, 2), optional
        Other points seen by several cameras (background points), OpenCV pixels.
    fit_focal : bool
        Refine each camera's focal length (square pixels, no skew).
    fit_principal_point : bool
        Refine each camera's principal point (poorly determined with narrow lenses).
    outlier_sd : float
        Observations with reprojection error above mean + ``outlier_sd`` SD are rejected.

    Returns
    -------
    WandCalibration

    Raises
    ------
    CalibrationError
        Too few shared points, a camera that cannot be placed, bad shapes.
    """
    wand_uv = np.asarray(wand_uv, dtype=float)
    if wand_uv.ndim != 4 or wand_uv.shape[1] != 2 or wand_uv.shape[3] != 2:
        raise CalibrationError(
            f"wand points must have shape (n_frames, 2, n_cameras, 2), got {wand_uv.shape}"
        )
    if not (np.isfinite(wand_length) and wand_length > 0):
        raise CalibrationError(f"the wand length must be positive, got {wand_length}")
    n_frames, _, n_cams, _ = wand_uv.shape
    if n_cams < 2:
        raise CalibrationError(f"a wand calibration needs at least 2 cameras, got {n_cams}")
    names = tuple(names) if names is not None else tuple(f"cam{i + 1}" for i in range(n_cams))
    if len(names) != n_cams:
        raise CalibrationError(f"{len(names)} camera names for {n_cams} cameras")
    sizes = [tuple(int(v) for v in s) for s in image_sizes]
    if len(sizes) != n_cams:
        raise CalibrationError(f"{len(sizes)} image sizes for {n_cams} cameras")
    if unpaired_uv is None:
        unpaired_uv = np.full((0, n_cams, 2), np.nan)
    unpaired_uv = np.asarray(unpaired_uv, dtype=float)
    if unpaired_uv.ndim != 3 or unpaired_uv.shape[1:] != (n_cams, 2):
        raise CalibrationError(
            f"unpaired points must have shape (n, {n_cams}, 2), got {unpaired_uv.shape}"
        )
    n_unp = len(unpaired_uv)
    obs_all = np.concatenate([wand_uv.reshape(2 * n_frames, n_cams, 2), unpaired_uv])
    obs_all[~np.all(np.isfinite(obs_all), axis=2)] = np.nan
    len(obs_all)
    all_pairs = np.column_stack([np.arange(0, 2 * n_frames, 2), np.arange(1, 2 * n_frames, 2)])

    f0 = np.broadcast_to(np.asarray(focal_px, dtype=float), (n_cams,)).copy()
    c0 = np.array([[(w - 1) / 2, (h - 1) / 2] for w, h in sizes])
    ks = [_pinhole_matrix(f0[c], c0[c]) for c in range(n_cams)]
    fixed, rs, ts, pts0 = _initialise(obs_all, all_pairs, wand_length, ks, names)
    layout = _Layout(n_cams, fixed, fit_focal, fit_principal_point)

    cam_par = []
    for c in range(n_cams):
        p = [Rotation.from_matrix(rs[c]).as_rotvec(), ts[c]]
        if fit_focal:
            p.append([f0[c]])
        if fit_principal_point:
            p.append(c0[c])
        cam_par.append(np.concatenate(p))
    depth = np.median(pts0[np.all(np.isfinite(pts0), axis=1)] @ rs[fixed].T + ts[fixed], axis=0)[2]
    w_len = float(np.median(f0) / abs(depth) / np.sqrt(2))  # length error in pixel units

    missing = ~np.all(np.isfinite(obs_all), axis=2)
    good = np.all(np.isfinite(pts0), axis=1)
    pts = np.where(good[:, None], pts0, np.mean(pts0[good], axis=0))
    x = np.concatenate([np.concatenate(cam_par), pts.reshape(-1)])
    # a robust fit, then two rounds of rejection (mean + k SD of the current inliers) and refit
    outlier = missing.copy()
    for round_, loss in enumerate(("soft_l1", "linear", "linear")):
        use = ~outlier
        use &= (use.sum(axis=1) >= 2)[:, None]  # a point needs two observations
        pt_idx, cam_idx = np.nonzero(use)
        pairs = all_pairs[use[all_pairs[:, 0]].any(axis=1) & use[all_pairs[:, 1]].any(axis=1)]
        x = _bundle_adjust(x, layout, f0, c0, obs_all[pt_idx, cam_idx], cam_idx, pt_idx,
                           pairs, wand_length, w_len, loss)
        if round_ == 2:
            break
        rvec, tvec, f, c, pts = _unpack(x, layout, f0, c0)
        err = np.full(outlier.shape, np.nan)
        err[pt_idx, cam_idx] = np.linalg.norm(
            _project_cams(rvec[cam_idx], tvec[cam_idx], f[cam_idx], c[cam_idx], pts[pt_idx])
            - obs_all[pt_idx, cam_idx], axis=1)
        e = err[use]
        thr = e.mean() + outlier_sd * e.std()
        new = use & (err > thr)
        log.info("wand bundle adjustment, round %d (%s loss): %d new outliers above %.2f px",
                 round_ + 1, loss, int(new.sum()), thr)
        if not new.any():
            break
        outlier |= new

    rvec, tvec, f, c, pts = _unpack(x, layout, f0, c0)
    use = ~outlier
    use &= (use.sum(axis=1) >= 2)[:, None]
    pts = np.where(use.any(axis=1)[:, None], pts, np.nan)

    # origin at the centroid of the wand points (a neutral place; align the frame afterwards)
    centre = np.nanmean(pts[: 2 * n_frames], axis=0)
    shift = np.eye(4)
    shift[:3, 3] = centre  # X_ba = X_new + centre
    cams = []
    for k in range(n_cams):
        rot = Rotation.from_rotvec(rvec[k]).as_matrix()
        p = _pinhole_matrix(f[k], c[k]) @ np.column_stack([rot, tvec[k]]) @ shift
        rms, mean, n = _per_coordinate_stats(obs_all, use, k, rvec, tvec, f, c, pts)
        cams.append(Camera(names[k], dlt_from_matrix(p), sizes[k][0], sizes[k][1],
                           {"rms_px": rms, "mean_px": mean, "n_points": n,
                            "focal_px": float(f[k])}))
    calib = Calibration(tuple(cams))
    pts = pts - centre
    wand_pts = pts[: 2 * n_frames].reshape(n_frames, 2, 3)
    lengths = np.linalg.norm(wand_pts[:, 0] - wand_pts[:, 1], axis=1)
    flagged = outlier & ~missing
    return WandCalibration(
        calibration=calib,
        wand_points=wand_pts,
        unpaired_points=pts[2 * n_frames :],
        wand_outliers=flagged[: 2 * n_frames].reshape(n_frames, 2, n_cams),
        unpaired_outliers=flagged[2 * n_frames :].reshape(n_unp, n_cams),
        wand_lengths=lengths,
        wand_length=float(wand_length),
    )


def _per_coordinate_stats(obs, use, k, rvec, tvec, f, c, pts):
    """RMS per coordinate, mean distance and count of camera ``k``'s inlier observations."""
    p = np.flatnonzero(use[:, k])
    if len(p) == 0:
        return float("nan"), float("nan"), 0
    ones = np.ones(len(p), dtype=int) * k
    uv = _project_cams(rvec[ones], tvec[ones], f[ones], c[ones], pts[p])
    return reprojection_stats(uv - obs[p, k])
