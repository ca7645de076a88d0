"""Camera models and calibration: DLT cameras, pixel conventions, lab frame, wand calibration.

Knows nothing of flies. Everything inside works in OpenCV pixels (origin at the centre of the
top-left pixel, ``v`` down) and millimetres; readers convert other conventions on loading.
"""

from .conventions import OPENCV, PixelConvention, convert_dlt, convert_points
from .dlt import (
    DltFit,
    Pinhole,
    Triangulation,
    check_rig,
    decompose,
    dlt_from_matrix,
    dlt_from_pinhole,
    dlt_to_matrix,
    fit_dlt,
    project,
    reprojection_stats,
    triangulate,
)
from .errors import CalibrationError
from .frame import (
    Similarity,
    align_from_axis_points,
    fit_similarity,
    rotation_to_up,
    to_z_up,
    transform_calibration,
)
from .io import (
    HEDRICK,
    DigitizedPoints,
    read_calibration,
    read_dltdv_points,
    read_hedrick_csv,
    read_points_csv,
    write_calibration,
    write_hedrick_csv,
)
from .model import Calibration, Camera
from .points import fit_cameras
from .wand import WandCalibration, calibrate_wand

__all__ = [
    "HEDRICK",
    "OPENCV",
    "Calibration",
    "CalibrationError",
    "Camera",
    "DigitizedPoints",
    "DltFit",
    "Pinhole",
    "PixelConvention",
    "Similarity",
    "Triangulation",
    "WandCalibration",
    "align_from_axis_points",
    "calibrate_wand",
    "check_rig",
    "convert_dlt",
    "convert_points",
    "decompose",
    "dlt_from_matrix",
    "dlt_from_pinhole",
    "dlt_to_matrix",
    "fit_cameras",
    "fit_dlt",
    "fit_similarity",
    "project",
    "read_calibration",
    "read_dltdv_points",
    "read_hedrick_csv",
    "read_points_csv",
    "reprojection_stats",
    "rotation_to_up",
    "to_z_up",
    "transform_calibration",
    "triangulate",
    "write_calibration",
    "write_hedrick_csv",
]
