"""Direct linear transformation (DLT) cameras: projection, fitting, triangulation, decomposition.

A DLT camera is 11 coefficients ``L1..L11`` (docs/conventions.md, "Pixels")::

    u = (L1 x + L2 y + L3 z + L4) / (L9 x + L10 y + L11 z + 1)
    v = (L5 x + L6 y + L7 z + L8) / (L9 x + L10 y + L11 z + 1)

equivalently the 3x4 projection matrix ``P = [[L1..L4], [L5..L8], [L9, L10, L11, 1]]``. Points are
in the calibration's 3D frame (millimetres); pixels are in whatever convention the coefficients
were fitted in (OpenCV's inside hullrec, see :mod:`calibration.conventions`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from .errors import CalibrationError

__all__ = [
    "DltFit",
    "Pinhole",
    "Triangulation",
    "check_rig",
    "decompose",
    "dlt_from_matrix",
    "dlt_from_pinhole",
    "dlt_to_matrix",
    "fit_dlt",
    "project",
    "reprojection_stats",
    "triangulate",
]

#: Ratio of smallest to largest singular value of the centred 3D points under which they are
#: taken as coplanar (a DLT needs a non-coplanar calibration object).
COPLANAR_TOL = 1e-4


def dlt_to_matrix(dlt: np.ndarray) -> np.ndarray:
    """3x4 projection matrix(es) of DLT coefficients.

    Parameters
    ----------
    dlt : array_like, shape (..., 11)

    Returns
    -------
    numpy.ndarray, shape (..., 3, 4)
        ``P`` with ``P[2, 3] == 1``.
    """
    dlt = np.asarray(dlt, dtype=float)
    if dlt.shape[-1] != 11:
        raise CalibrationError(f"a DLT camera has 11 coefficients, got {dlt.shape[-1]}")
    ones = np.ones((*dlt.shape[:-1], 1))
    return np.concatenate([dlt, ones], axis=-1).reshape((*dlt.shape[:-1], 3, 4))


def dlt_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """DLT coefficients of 3x4 projection matrix(es), normalised so that ``P[2, 3] = 1``.

    Parameters
    ----------
    matrix : array_like, shape (..., 3, 4)

    Returns
    -------
    numpy.ndarray, shape (..., 11)
    """
    matrix = np.asarray(matrix, dtype=float)
    p34 = matrix[..., 2, 3]
    scale = np.max(np.abs(matrix), axis=(-2, -1))
    if np.any(np.abs(p34) <= 1e-12 * scale):
        raise CalibrationError(
            "the origin of the 3D frame lies in a camera's focal plane: the 11-coefficient DLT "
            "cannot represent this camera (move the origin)"
        )
    flat = matrix.reshape((*matrix.shape[:-2], 12)) / p34[..., None]
    return flat[..., :11].copy()


def project(dlt: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Project 3D points through one or several DLT cameras.

    Parameters
    ----------
    dlt : array_like, shape (11,) or (n_cameras, 11)
    points : array_like, shape (N, 3)
        Points in the calibration frame (mm).

    Returns
    -------
    numpy.ndarray, shape (N, 2) or (n_cameras, N, 2)
        Image coordinates ``(u, v)`` in the coefficients' pixel convention.
    """
    p = dlt_to_matrix(dlt)
    x = np.asarray(points, dtype=float)
    xh = np.concatenate([x, np.ones((*x.shape[:-1], 1))], axis=-1)
    proj = np.einsum("...ij,nj->...ni", p, xh)
    return proj[..., :2] / proj[..., 2:3]


@dataclass(frozen=True, eq=False)
class DltFit:
    """Result of fitting one DLT camera.

    Attributes
    ----------
    dlt : numpy.ndarray, shape (11,)
    residuals : numpy.ndarray, shape (N, 2)
        Reprojection minus observation (px) for the points used; NaN for points not seen.
    rms_px : float
        RMS per image coordinate, easyWand style: ``sqrt(mean(du² and dv²))``.
    mean_px : float
        Mean Euclidean reprojection distance, Argus style.
    n_points : int
    """

    dlt: np.ndarray
    residuals: np.ndarray
    rms_px: float
    mean_px: float
    n_points: int


def reprojection_stats(residuals: np.ndarray) -> tuple[float, float, int]:
    """RMS per coordinate, mean Euclidean distance and count of finite 2D residuals.

    Parameters
    ----------
    residuals : array_like, shape (..., 2)
        Reprojection minus observation in pixels, NaN where there is no observation.

    Returns
    -------
    rms_px, mean_px : float
    n : int
    """
    r = np.asarray(residuals, dtype=float).reshape(-1, 2)
    r = r[np.all(np.isfinite(r), axis=1)]
    if len(r) == 0:
        return float("nan"), float("nan"), 0
    return (
        float(np.sqrt(np.mean(r**2))),
        float(np.mean(np.hypot(r[:, 0], r[:, 1]))),
        len(r),
    )


def _normalizer(x: np.ndarray) -> np.ndarray:
    """Hartley normalisation: translate to the centroid, scale to mean distance sqrt(dim)."""
    dim = x.shape[1]
    centre = x.mean(axis=0)
    dist = np.mean(np.linalg.norm(x - centre, axis=1))
    s = np.sqrt(dim) / dist
    t = np.eye(dim + 1)
    t[:dim, :dim] *= s
    t[:dim, dim] = -s * centre
    return t


def _check_fit_input(points, uv, name):
    points = np.asarray(points, dtype=float)
    uv = np.asarray(uv, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise CalibrationError(f"{name}: 3D points must have shape (N, 3), got {points.shape}")
    if uv.shape != (len(points), 2):
        raise CalibrationError(
            f"{name}: image points must have shape ({len(points)}, 2), got {uv.shape}"
        )
    if not np.all(np.isfinite(points)):
        bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
        raise CalibrationError(f"{name}: 3D point(s) {bad.tolist()[:5]} are NaN or infinite")
    seen = np.all(np.isfinite(uv), axis=1)
    n = int(seen.sum())
    if n < 6:
        raise CalibrationError(
            f"{name}: a DLT fit needs at least 6 points seen by the camera, got {n}"
        )
    x = points[seen]
    sv = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
    if sv[0] == 0 or sv[2] / sv[0] < COPLANAR_TOL:
        raise CalibrationError(
            f"{name}: the {n} calibration points are coplanar (or collinear); "
            "a DLT fit needs a three-dimensional calibration object"
        )
    return points, uv, seen


def _dlt_jacobian(dlt: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Jacobian of ``project`` wrt the 11 coefficients, shape (2N, 11), rows (u0, v0, u1, ...)."""
    n = len(x)
    xh = np.column_stack([x, np.ones(n)])
    num_u = xh @ np.r_[dlt[0:4]]
    num_v = xh @ np.r_[dlt[4:8]]
    den = xh @ np.r_[dlt[8:11], 1.0]
    u, v = num_u / den, num_v / den
    jac = np.zeros((n, 2, 11))
    jac[:, 0, 0:4] = xh / den[:, None]
    jac[:, 1, 4:8] = xh / den[:, None]
    jac[:, 0, 8:11] = -(u / den)[:, None] * x
    jac[:, 1, 8:11] = -(v / den)[:, None] * x
    return jac.reshape(2 * n, 11)


def fit_dlt(
    points: np.ndarray,
    uv: np.ndarray,
    *,
    refine: bool = True,
    name: str = "camera",
) -> DltFit:
    """Fit one DLT camera to 3D-2D correspondences.

    A Hartley-normalised homogeneous linear solution (SVD) gives the starting point; with
    ``refine`` a Levenberg-Marquardt fit then minimises the reprojection error in pixels, which
    is the error that matters and is never larger than that of a plain least-squares DLT.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Calibration points (mm), all finite, not coplanar.
    uv : array_like, shape (N, 2)
        Their images (px); a row of NaN marks a point the camera does not see.
    refine : bool
        Minimise the reprojection error after the linear solution.
    name : str
        Camera name used in error messages.

    Returns
    -------
    DltFit

    Raises
    ------
    CalibrationError
        Fewer than 6 points seen, coplanar points, NaN 3D points or mismatched shapes.
    """
    points, uv, seen = _check_fit_input(points, uv, name)
    x, obs = points[seen], uv[seen]
    t3 = _normalizer(x)
    t2 = _normalizer(obs)
    xn = (t3[:3, :3] @ x.T).T + t3[:3, 3]
    un = (t2[:2, :2] @ obs.T).T + t2[:2, 2]
    n = len(x)
    xh = np.column_stack([xn, np.ones(n)])
    a = np.zeros((2 * n, 12))
    a[0::2, 0:4] = xh
    a[0::2, 8:12] = -un[:, :1] * xh
    a[1::2, 4:8] = xh
    a[1::2, 8:12] = -un[:, 1:2] * xh
    _, _, vt = np.linalg.svd(a, full_matrices=False)
    p = np.linalg.solve(t2, vt[-1].reshape(3, 4) @ t3)
    dlt = dlt_from_matrix(p)

    if refine:
        target = obs.reshape(-1)

        def fun(c):
            return project(c, x).reshape(-1) - target

        res = scipy.optimize.least_squares(
            fun, dlt, jac=lambda c: _dlt_jacobian(c, x), method="lm", xtol=1e-15, ftol=1e-15
        )
        if np.all(np.isfinite(res.x)) and np.sum(res.fun**2) <= np.sum(fun(dlt) ** 2):
            dlt = res.x

    residuals = np.full(uv.shape, np.nan)
    residuals[seen] = project(dlt, x) - obs
    rms, mean, count = reprojection_stats(residuals)
    return DltFit(dlt=dlt, residuals=residuals, rms_px=rms, mean_px=mean, n_points=count)


@dataclass(frozen=True, eq=False)
class Triangulation:
    """Triangulated points and their reprojection residuals.

    Attributes
    ----------
    points : numpy.ndarray, shape (N, 3)
        3D points (calibration frame, mm); NaN where fewer than two cameras saw the point.
    residuals : numpy.ndarray, shape (n_cameras, N)
        Euclidean reprojection distance (px) per camera; NaN where the camera did not see it.
    n_cameras : numpy.ndarray of int, shape (N,)
        How many cameras saw each point.
    """

    points: np.ndarray
    residuals: np.ndarray
    n_cameras: np.ndarray

    @property
    def rms_px(self) -> np.ndarray:
        """Per-point RMS reprojection distance over the cameras that saw it, shape (N,)."""
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.nanmean(self.residuals**2, axis=0))


def _project_matrices(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Project (N, 3) points through (n_cameras, 3, 4) matrices: (n_cameras, N, 2)."""
    proj = np.einsum("cij,nj->cni", p[:, :, :3], x) + p[:, None, :, 3]
    with np.errstate(divide="ignore", invalid="ignore"):  # a point on a camera's focal plane
        return proj[..., :2] / proj[..., 2:3]


def _ray_rows(p: np.ndarray, uv: np.ndarray):
    """Linear triangulation rows: ``a · X = b`` per camera, point and image coordinate.

    Returns ``a`` of shape (n_cameras, N, 2, 3) and ``b`` of shape (n_cameras, N, 2). Divided by
    the projective depth, ``a`` evaluated at the projection of ``X`` is the Jacobian of the
    projection wrt ``X``.
    """
    row_u, row_v, row_d = p[:, None, 0], p[:, None, 1], p[:, None, 2]
    u, v = uv[..., 0:1], uv[..., 1:2]
    a = np.stack([row_u[..., :3] - u * row_d[..., :3], row_v[..., :3] - v * row_d[..., :3]], axis=2)
    b = np.stack([u * row_d[..., 3:] - row_u[..., 3:], v * row_d[..., 3:] - row_v[..., 3:]],
                 axis=2)[..., 0]
    return a, b


def _solve3(ata: np.ndarray, atb: np.ndarray) -> np.ndarray:
    """Batched least-squares solve of 3x3 normal equations, NaN where singular."""
    out = np.full(atb.shape, np.nan)
    det = np.linalg.det(ata)
    scale = np.einsum("nii->n", ata) ** 3
    ok = np.isfinite(det) & (np.abs(det) > 1e-12 * np.maximum(scale, 1e-300))
    if np.any(ok):
        out[ok] = np.linalg.solve(ata[ok], atb[ok][..., None])[..., 0]
    return out


def triangulate(
    dlt: np.ndarray,
    uv: np.ndarray,
    *,
    refine: bool = True,
    iterations: int = 5,
) -> Triangulation:
    """Triangulate points seen by two or more DLT cameras.

    The linear least-squares solution (the classic DLT reconstruction) is refined, with
    ``refine``, by Gauss-Newton iterations on the reprojection error in pixels, vectorised over
    points.

    Parameters
    ----------
    dlt : array_like, shape (n_cameras, 11) or (n_cameras, 3, 4)
        DLT coefficients, or general 3x4 projection matrices.
    uv : array_like, shape (n_cameras, N, 2)
        Image coordinates (px), NaN where a camera did not see a point.
    refine : bool
        Minimise the pixel reprojection error after the linear solution.
    iterations : int
        Gauss-Newton iterations of the refinement.

    Returns
    -------
    Triangulation
    """
    dlt = np.asarray(dlt, dtype=float)
    if dlt.ndim == 2 and dlt.shape[1] == 11:
        p = dlt_to_matrix(dlt)
    elif dlt.ndim == 3 and dlt.shape[1:] == (3, 4):
        p = dlt
    else:
        raise CalibrationError(
            f"expected DLT coefficients (n, 11) or matrices (n, 3, 4), got {dlt.shape}"
        )
    uv = np.asarray(uv, dtype=float)
    if uv.ndim != 3 or uv.shape[0] != len(p) or uv.shape[2] != 2:
        raise CalibrationError(
            f"expected image points of shape ({len(p)}, N, 2) for {len(p)} cameras, "
            f"got {uv.shape}"
        )
    seen = np.all(np.isfinite(uv), axis=2)  # (n_cams, N)
    n_cams = seen.sum(axis=0)
    uv0 = np.where(seen[..., None], uv, 0.0)
    w = seen[..., None, None].astype(float)
    a, b = _ray_rows(p, uv0)
    ata = np.einsum("cnki,cnkj->nij", a * w, a)
    atb = np.einsum("cnki,cnk->ni", a * w, b)
    x = _solve3(ata, atb)
    x[n_cams < 2] = np.nan

    if refine:
        for _ in range(iterations):
            xs = np.where(np.isfinite(x), x, np.nanmean(x, axis=0) if np.isfinite(x).any() else 0)
            den = np.einsum("ci,ni->cn", p[:, 2, :3], xs) + p[:, None, 2, 3]
            pred = _project_matrices(p, xs)
            jac = _ray_rows(p, pred)[0] / den[..., None, None]  # d(projection)/dX
            jac = np.where(seen[..., None, None], jac, 0.0)
            r = np.where(seen[..., None], pred - uv0, 0.0)
            jtj = np.einsum("cnki,cnkj->nij", jac, jac)
            jtr = np.einsum("cnki,cnk->ni", jac, r)
            step = _solve3(jtj, -jtr)
            x = x + np.where(np.isfinite(step), step, 0.0)
            if np.nanmax(np.abs(step), initial=0.0) < 1e-10:
                break

    xs = np.where(np.isfinite(x), x, 0.0)
    r = _project_matrices(p, xs) - uv
    residuals = np.where(seen & np.isfinite(x)[None, :, 0], np.hypot(r[..., 0], r[..., 1]), np.nan)
    return Triangulation(points=x, residuals=residuals, n_cameras=n_cams)


@dataclass(frozen=True, eq=False)
class Pinhole:
    """A camera as intrinsics, rotation and centre: ``P ~ K [R | -R C]``.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
        Upper-triangular intrinsics with ``K[2, 2] = 1`` and positive focal lengths (px).
    R : numpy.ndarray, shape (3, 3)
        Rotation from the calibration frame to the camera frame (x right, y down, z forward).
    C : numpy.ndarray, shape (3,)
        Camera centre in the calibration frame (mm).
    """

    K: np.ndarray
    R: np.ndarray
    C: np.ndarray

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def skew(self) -> float:
        return float(self.K[0, 1])

    @property
    def axis(self) -> np.ndarray:
        """Viewing direction (optical axis) in the calibration frame, unit vector, shape (3,)."""
        return self.R[2].copy()


#: Ratio of the smallest to the largest singular value of a DLT's 3x4 matrix below which the
#: camera is degenerate (it maps space onto a line or a point).
RANK_TOL = 1e-9


def check_rig(dlts, names) -> list[str]:
    """Check DLT cameras: reject degenerate ones, and report cameras that have the volume the
    rig looks at behind them.

    Parameters
    ----------
    dlts : sequence of array_like, each shape (11,)
    names : sequence of str
        For messages.

    Returns
    -------
    list of str
        Warnings, one line each: with two or more perspective cameras, a camera that sees the
        volume (the point nearest to every camera's optical axis) behind it while the others
        see it in front. That is a wrong or mislabelled DLT, or a view through a mirror (a
        mirrored camera's DLT is an improper one); the projections, which are all that the
        reconstruction uses, are the same either way, so it is not an error.

    Raises
    ------
    CalibrationError
        A camera whose coefficients are all zero or whose projection matrix is rank-deficient
        (it maps space onto a line or a point). The message names the camera.

    Notes
    -----
    The depth of a point ``X`` in camera ``P = [M | p4]`` has the sign of
    ``det(M) · (m3 · X + p34)`` (Hartley & Zisserman, "Multiple View Geometry", 6.2.3). A
    left-handed calibration frame flips that sign for every camera alike, so only a camera whose
    sign differs from the others' is reported (with two cameras in disagreement, the one that
    sees the volume behind it in a right-handed frame). The rank test is made on the matrix
    with its columns scaled to unit norm, so that it does not depend on the length unit.
    """
    mats = []
    for name, dlt in zip(names, dlts, strict=True):
        d = np.asarray(dlt, dtype=float)
        if not np.any(d):
            raise CalibrationError(f"camera {name!r}: the DLT coefficients are all zero")
        p = dlt_to_matrix(d)
        norms = np.linalg.norm(p, axis=0)
        sv = np.linalg.svd(p / np.where(norms > 0, norms, 1.0), compute_uv=False)
        if not sv[0] > 0 or sv[2] / sv[0] < RANK_TOL:
            raise CalibrationError(f"camera {name!r}: degenerate DLT (its projection matrix "
                                   "has rank < 3: it maps space onto a line or a point)")
        mats.append(p)
    persp = [(n, p) for n, p in zip(names, mats, strict=True)
             if abs(np.linalg.det(p[:, :3])) > RANK_TOL * np.linalg.norm(p[:, :3]) ** 3]
    if len(persp) < 2:
        return []
    # the volume: least-squares point nearest to every optical axis (centre C, direction m3)
    a, b = np.zeros((3, 3)), np.zeros(3)
    for _, p in persp:
        c = -np.linalg.solve(p[:, :3], p[:, 3])
        axis = p[2, :3] / np.linalg.norm(p[2, :3])
        q = np.eye(3) - np.outer(axis, axis)
        a += q
        b += q @ c
    if np.linalg.cond(a) > 1e12:  # parallel optical axes: no common volume to test
        return []
    x0 = np.linalg.solve(a, b)
    front = np.array([np.sign(np.linalg.det(p[:, :3])) * (p[2, :3] @ x0 + p[2, 3]) > 0
                      for _, p in persp])
    minority = ~front if front.sum() >= len(front) / 2 else front
    where = ", ".join(f"{v:.4g}" for v in x0)
    return [f"camera {n!r}: the volume the other cameras look at ({where}) lies behind it "
            "(a wrong or mislabelled DLT, or a view through a mirror?)"
            for (n, _), m in zip(persp, minority, strict=True) if m and not minority.all()]


def decompose(dlt: np.ndarray) -> Pinhole:
    """Decompose DLT coefficients into intrinsics, rotation and camera centre.

    Parameters
    ----------
    dlt : array_like, shape (11,)

    Returns
    -------
    Pinhole
        With ``det(R) = +1`` and positive focal lengths; points in front of the camera have
        positive depth ``R[2] · (X - C)``.
    """
    p = dlt_to_matrix(dlt)
    m = p[:, :3]
    if abs(np.linalg.det(m)) < 1e-300:
        raise CalibrationError("degenerate DLT camera: its 3x3 part is singular")
    centre = -np.linalg.solve(m, p[:, 3])
    k, r = scipy.linalg.rq(m)
    signs = np.diag(np.sign(np.diag(k)))
    k, r = k @ signs, signs @ r
    if np.linalg.det(r) < 0:  # the overall sign of P is free: choose the proper rotation
        r = -r
    k = k / k[2, 2]
    return Pinhole(K=k, R=r, C=centre)


def dlt_from_pinhole(K: np.ndarray, R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """DLT coefficients of a pinhole camera ``P ~ K [R | -R C]``.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Intrinsics (px).
    R : array_like, shape (3, 3)
        Rotation from the calibration frame to the camera frame (x right, y down, z forward).
    C : array_like, shape (3,)
        Camera centre (mm).

    Returns
    -------
    numpy.ndarray, shape (11,)
    """
    K, R, C = (np.asarray(a, dtype=float) for a in (K, R, C))
    p = K @ np.column_stack([R, -R @ C])
    return dlt_from_matrix(p)
