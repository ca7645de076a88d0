"""Per-frame reconstruction of a flying insect from three silhouettes, and its tracking.

Knows cameras through :mod:`calibration`, nothing of movie files (see :mod:`pipeline`):

- :mod:`hullrec.angles`: the body and wing angle conventions, forward and inverse;
- :mod:`hullrec.segment`: background, contrast levels, silhouettes;
- :mod:`hullrec.carve`: coarse-to-fine voxel carving;
- :mod:`hullrec.parts`: body, pin and wings of a hull; body axis and pin from 2D silhouettes;
- :mod:`hullrec.wingfit`: a wing's span and its rotation about it fitted to the silhouettes;
- :mod:`hullrec.reconstruct`: one frame set to its parts; per-movie fitting (hinges);
- :mod:`hullrec.track`: parts over time to 12-DOF kinematics.

(The functions :func:`hullrec.carve.carve`, :func:`hullrec.segment.segment` and
:func:`hullrec.track.track` are used from their modules, whose names they share.)
"""

from .angles import body_angles, body_rotation, wing_angles, wing_vectors
from .carve import Hull
from .config import ReconstructionConfig
from .morphology import Morphology
from .parts import FrameParts, WingPart, measure_parts
from .reconstruct import FrameReconstructor, FrameResult, fit_reconstructor
from .segment import Segmenter, Silhouettes, estimate_background, fit_segmenter
from .track import Kinematics
from .wingfit import Planform

__all__ = [
    "FrameParts",
    "FrameReconstructor",
    "FrameResult",
    "Hull",
    "Kinematics",
    "Morphology",
    "Planform",
    "ReconstructionConfig",
    "Segmenter",
    "Silhouettes",
    "WingPart",
    "body_angles",
    "body_rotation",
    "estimate_background",
    "fit_reconstructor",
    "fit_segmenter",
    "measure_parts",
    "wing_angles",
    "wing_vectors",
]
