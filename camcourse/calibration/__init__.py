"""Camera calibration: linear initialization, nonlinear refinement, uncertainty (§2.2, App. C).

The notes calibrate a camera in two stages, and this package has one module
for each part of the work:

==================  ===========================================================
:mod:`.linear`      Appendix C: the DLT system ``Q q = 0`` (:func:`dlt_matrix`),
                    Hartley's normalization, :func:`unpack_q` and
                    :func:`linear_calibration`, the starting point ``p0``.
:mod:`.model`       eq. (3) and (4): the analytic Jacobian
                    :func:`projection_jacobian` and :func:`reprojection_error`.
:mod:`.nonlinear`   §2.2: :func:`calibrate` minimizes ``e(p)`` of eq. (4) for one
                    view of a non-coplanar target.
:mod:`.zhang`       beyond the notes: Zhang's closed-form start from several
                    views of a plane (the notes' reference [3]).
:mod:`.multiview`   :func:`calibrate_views`: one camera, several views sharing its
                    intrinsics, refined jointly.
:mod:`._lm`         the sparse Levenberg-Marquardt solver both fits use.
:mod:`.uncertainty` §2.2: the covariance ``sigma^2 (J^T J)^-1`` and
                    :func:`cramer_rao_bound`.
:mod:`.results`     :class:`CalibrationResult`, :class:`MultiViewResult`,
                    :class:`ConvergenceError`.
==================  ===========================================================

Every public name is importable from ``camcourse.calibration`` itself (the
contract of ``design.md``); the submodules are the place to read the code.
Notation and shapes follow ``docs/conventions.md``: ``W`` (N, 3) world points,
``xi`` (N, 2) pixels, ``X = R (W - t)`` with ``t`` the camera centre.
"""

from __future__ import annotations

from .._validate import DegenerateConfigurationError
from ._lm import _ArrowNormal, _DenseNormal, _levenberg_marquardt  # noqa: F401  (used by the exercise checks)
from .linear import (  # noqa: F401
    _unpack,
    dlt_matrix,
    hartley_normalization,
    linear_calibration,
    unpack_q,
)
from .model import _project_jac, projection_jacobian, reprojection_error  # noqa: F401
from .multiview import calibrate_views
from .nonlinear import calibrate
from .results import CalibrationResult, ConvergenceError, MultiViewResult
from .uncertainty import cramer_rao_bound

__all__ = [
    "CalibrationResult",
    "ConvergenceError",
    "DegenerateConfigurationError",
    "MultiViewResult",
    "calibrate",
    "calibrate_views",
    "cramer_rao_bound",
    "dlt_matrix",
    "hartley_normalization",
    "linear_calibration",
    "projection_jacobian",
    "reprojection_error",
    "unpack_q",
]

# The public objects say they live here, where users import them from (as
# numpy's do): help(), error messages, pickles and the API audit of
# tests/test_api.py then name camcourse.calibration, not a submodule.
for _name in __all__:
    _obj = globals()[_name]
    if _name != "DegenerateConfigurationError":
        _obj.__module__ = __name__
del _name, _obj
