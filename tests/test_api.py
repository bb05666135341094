"""Audit of camcourse's public API: the contract of design.md, docstrings, and bad input.

Three groups of tests:

1. **Contract.** Every name of the "Public API (the contract)" section of
   ``design.md`` exists with the call signature written there (parameter names,
   order and the stated defaults, via :func:`inspect.signature`); the result
   types have the stated fields; ``Camera`` is immutable.
2. **Imports and documentation.** Every module of the package, found by walking
   it, imports (a new module that does not import fails here). Every module has
   a docstring; the public ones have ``__all__`` and name the part of the notes
   they cover. numpydoc's own validator (``numpydoc.validate``) checks every
   public function and class with the codes chosen below; those of the library
   modules must also have Parameters, Returns and Examples and point to a
   section, equation, figure, appendix or reference of the notes.
3. **Bad input at the public boundary.** A table of (callable, arguments,
   argument name): each case must raise ``ValueError`` (or a subclass) whose
   message names the argument; never a numpy traceback (TypeError,
   IndexError, LinAlgError) or a silent NaN. Empty batches where broadcasting
   makes sense return empty results of the right shape, and degenerate
   calibrations say why (coplanar points, too few points).

Known gaps in modules owned by others are strict xfails with a reason, so that
fixing them turns the marker into a failure to be removed.
"""

from __future__ import annotations

import ast
import dataclasses
import fnmatch
import functools
import importlib
import importlib.util
import inspect
import pkgutil
import re
from pathlib import Path

import numpy as np
import pytest
from numpydoc.validate import validate as numpydoc_validate

import camcourse
from camcourse import calibration, camera, color, distortion, features, imaging, optics, rotation, sensor, targets
from camcourse.calibration import CalibrationResult, MultiViewResult
from camcourse.camera import Camera
from camcourse.sensor import Sensor
from camcourse.targets import Target

NAN, INF = float("nan"), float("inf")

LIBRARY_MODULES = [
    "optics",
    "rotation",
    "distortion",
    "camera",
    "calibration",
    "targets",
    "imaging",
    "features",
    "sensor",
    "color",
]
# Course machinery rather than a part of the notes; still documented to the same standard.
OTHER_MODULES = ["figures", "widgets", "grading", "cli", "lab", "calibio"]


def mod(name):
    return importlib.import_module(f"camcourse.{name}")


# =====================================================================================
# 1. The contract of design.md
# =====================================================================================

_REQ = inspect.Parameter.empty
# name -> list of (parameter, default) pairs as design.md writes them; _REQ: no default.
# Parameters after these are allowed only if they have defaults (the contract's calls
# must keep working).
CONTRACT = {
    "optics.f_number": [("focal_length", _REQ), ("aperture_diameter", _REQ)],
    "optics.aperture_diameter": [("focal_length", _REQ), ("f_number", _REQ)],
    "optics.exposure_ratio": [("n_from", _REQ), ("n_to", _REQ)],
    "optics.image_distance": [("focal_length", _REQ), ("object_distance", _REQ)],
    "optics.circle_of_confusion": [
        ("focal_length", _REQ),
        ("f_number", _REQ),
        ("focus_distance", _REQ),
        ("object_distance", _REQ),
    ],
    "optics.hyperfocal_distance": [("focal_length", _REQ), ("f_number", _REQ), ("coc", _REQ)],
    "optics.depth_of_field": [("focal_length", _REQ), ("f_number", _REQ), ("focus_distance", _REQ), ("coc", _REQ)],
    "optics.field_of_view": [("sensor_size", _REQ), ("focal_length", _REQ)],
    "optics.pillbox_kernel": [("diameter", _REQ)],
    "optics.defocus": [("image", _REQ), ("diameter", _REQ)],
    "rotation.skew": [("v", _REQ)],
    "rotation.rotvec_to_matrix": [("r", _REQ)],
    "rotation.matrix_to_rotvec": [("R", _REQ)],
    "rotation.canonical_rotvec": [("r", _REQ)],
    "rotation.nearest_rotation": [("M", _REQ)],
    "distortion.distort": [("x", _REQ), ("k", _REQ)],
    "distortion.undistort": [("y", _REQ), ("k", _REQ), ("method", "newton")],
    "distortion.radial_factor": [("r", _REQ), ("k", _REQ)],
    "camera.perspective": [("X", _REQ)],
    "camera.Camera": [("rotvec", _REQ), ("t", _REQ), ("pi", _REQ), ("s", _REQ), ("k", (0, 0))],
    "camera.Camera.project": [("self", _REQ), ("W", _REQ)],
    "camera.Camera.world_to_camera": [("self", _REQ), ("W", _REQ)],
    "camera.Camera.to_canonical": [("self", _REQ), ("xi", _REQ)],
    "camera.Camera.to_pixels": [("self", _REQ), ("x", _REQ)],
    "camera.Camera.to_vector": [("self", _REQ)],
    "camera.Camera.to_opencv": [("self", _REQ)],
    "calibration.linear_calibration": [("W", _REQ), ("xi", _REQ)],
    "calibration.calibrate": [("W", _REQ), ("xi", _REQ), ("initial", None), ("distortion", True)],
    "calibration.calibrate_views": [("W_views", _REQ), ("xi_views", _REQ), ("initial", None), ("distortion", True)],
    "calibration.reprojection_error": [("camera", _REQ), ("W", _REQ), ("xi", _REQ)],
    "targets.checkerboard": [("inner_corners", (9, 6)), ("square", 1.0)],
    "features.find_checkerboard_corners": [("image", _REQ), ("inner_corners", _REQ)],
    "features.ellipse_centre_bias": [("camera", _REQ), ("centre", _REQ), ("normal", _REQ), ("radius", _REQ)],
    "sensor.gamma_correct": [("v", _REQ), ("gamma", _REQ), ("v_max", 1.0)],
    "sensor.Sensor.capture": [("self", _REQ), ("photon_flux", _REQ), ("exposure_time", _REQ), ("rng", None)],
    "color.bayer_masks": [("shape", _REQ), ("pattern", "RGGB")],
    # design.md writes `pattern` without a default; a default is an allowed addition.
    "color.bayer_mosaic": [("rgb", _REQ), ("pattern", None)],
    "color.demosaic_bilinear": [("raw", _REQ), ("pattern", None)],
    "color.demosaic_malvar": [("raw", _REQ), ("pattern", None)],
    "color.psnr": [("a", _REQ), ("b", _REQ), ("data_range", _REQ)],
    "grading.check": [("question_id", _REQ), ("func", _REQ)],
}
# design.md gives these as `name(...)`: only existence and callability are contract.
CONTRACT_ANY_SIGNATURE = [
    "targets.two_plane_target",
    "targets.circle_grid",
    "sensor.Sensor",
    "sensor.Sensor.expected",
    "sensor.Sensor.variance",
    "sensor.photon_transfer_curve",
    "sensor.integrate_pixels",
    "color.three_sensor_capture",
    "color.bayer_capture",
]
# Entries whose stated default is "some default" (None above means: any, or none).
_ANY_DEFAULT = {
    ("color.bayer_mosaic", "pattern"),
    ("color.demosaic_bilinear", "pattern"),
    ("color.demosaic_malvar", "pattern"),
}


def resolve(dotted):
    modname, *attrs = dotted.split(".")
    obj = mod(modname)
    for a in attrs:
        obj = getattr(obj, a)
    return obj


@pytest.mark.parametrize("dotted", sorted(CONTRACT))
def test_contract_signature(dotted):
    obj = resolve(dotted)
    assert callable(obj)
    params = list(inspect.signature(obj).parameters.values())
    expected = CONTRACT[dotted]
    got = [p.name for p in params[: len(expected)]]
    assert got == [name for name, _ in expected], f"{dotted}: parameters {got}"
    for p, (name, default) in zip(params, expected):
        assert p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD), f"{dotted}: {name} is {p.kind}"
        if (dotted, name) in _ANY_DEFAULT:
            continue
        if default is _REQ:
            assert p.default is _REQ, f"{dotted}: {name} should be required"
        else:
            assert p.default is not _REQ, f"{dotted}: {name} should default to {default!r}"
            assert np.array_equal(np.asarray(p.default, dtype=object), np.asarray(default, dtype=object)), (
                f"{dotted}: {name} defaults to {p.default!r}, contract says {default!r}"
            )
    for p in params[len(expected) :]:
        assert p.default is not _REQ or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD), (
            f"{dotted}: extra parameter {p.name} has no default, so the contract's call breaks"
        )


@pytest.mark.parametrize("dotted", CONTRACT_ANY_SIGNATURE)
def test_contract_name_exists(dotted):
    assert callable(resolve(dotted))


def test_contract_in_all():
    names = set(CONTRACT) | set(CONTRACT_ANY_SIGNATURE)
    for dotted in names | {
        "calibration.DegenerateConfigurationError",
        "calibration.CalibrationResult",
        "calibration.MultiViewResult",
    }:
        modname, top = dotted.split(".")[:2]
        assert top in mod(modname).__all__, f"{top} is contract but not in camcourse.{modname}.__all__"


def test_contract_classmethods():
    assert isinstance(inspect.getattr_static(Camera, "from_vector"), classmethod)
    assert isinstance(inspect.getattr_static(Camera, "from_opencv"), classmethod)
    assert list(inspect.signature(Camera.from_vector).parameters) == ["p"]
    assert list(inspect.signature(Camera.from_opencv).parameters) == ["K", "dist", "rvec", "tvec"]


def test_contract_degenerate_error_is_value_error():
    assert calibration.DegenerateConfigurationError is camcourse.DegenerateConfigurationError
    assert issubclass(camcourse.DegenerateConfigurationError, ValueError)


def test_contract_result_fields():
    cal = {f.name for f in dataclasses.fields(CalibrationResult)}
    assert {"camera", "rms", "residuals", "covariance", "std", "iterations", "cost_history"} <= cal
    multi = {f.name for f in dataclasses.fields(MultiViewResult)}
    assert {"pi", "s", "k", "cameras", "rms", "per_view_rms", "covariance", "std"} <= multi


CAM = Camera(rotvec=[0.1, -0.2, 0.3], t=[0.5, -0.3, -8.0], pi=[320.0, 240.0], s=[800.0, 790.0], k=(-0.1, 0.01))


def test_contract_camera_immutable_array_fields():
    for name in ("rotvec", "t", "pi", "s", "k"):
        value = getattr(CAM, name)
        assert isinstance(value, np.ndarray) and value.dtype == float
        assert not value.flags.writeable
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(CAM, name, value)
    assert isinstance(inspect.getattr_static(Camera, "R"), (property, functools.cached_property))
    assert CAM.R.shape == (3, 3)
    np.testing.assert_array_equal(Camera(rotvec=[0, 0, 0], t=[0, 0, 0], pi=[0, 0], s=[1, 1]).k, [0, 0])


def test_contract_stated_numbers():
    # design.md's own figures: f/4.2 -> f/29 is about 47.7 times the exposure; far is inf
    # at the hyperfocal distance.
    assert round(optics.exposure_ratio(4.2, 29), 1) == 47.7
    H = optics.hyperfocal_distance(50.0, 4.0, 0.025)
    assert optics.depth_of_field(50.0, 4.0, H, 0.025)[1] == INF
    assert optics.depth_of_field(50.0, 4.0, 2 * H, 0.025)[1] == INF
    assert np.isfinite(optics.depth_of_field(50.0, 4.0, 0.5 * H, 0.025)[1])


def test_contract_rotation_broadcasts_over_leading_axes():
    r = np.random.default_rng(0).normal(size=(2, 4, 3))
    R = rotation.rotvec_to_matrix(r)
    assert R.shape == (2, 4, 3, 3)
    assert rotation.matrix_to_rotvec(R).shape == (2, 4, 3)
    assert rotation.skew(r).shape == (2, 4, 3, 3)
    assert rotation.canonical_rotvec(r).shape == (2, 4, 3)
    assert rotation.nearest_rotation(R).shape == (2, 4, 3, 3)


def test_contract_cli_subcommands():
    from camcourse.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"release", "grade"} <= set(sub.choices)


# =====================================================================================
# 2. Documentation
# =====================================================================================

NOTES_REF = re.compile(r"§|eq\.|App\.|Appendix|Table|Figure|References")

# Every module of the package, found by walking it: a module added tomorrow is covered too.
# Left out of the import, each for a reason: __main__ runs the command line when imported
# (`python -m camcourse`); the grading kernel's files run only inside a graded kernel, whose
# import path holds the student-side stub (`camcourse._harvest` exists only there), so
# they are compiled instead.
NOT_IMPORTED = ("camcourse.__main__", "camcourse.grading._kernel.")
WALKED = sorted(["camcourse"] + [m.name for m in pkgutil.walk_packages(camcourse.__path__, "camcourse.")])
ALL_MODULES = [m for m in WALKED if not m.startswith(NOT_IMPORTED)]
PUBLIC_MODULES = [m for m in ALL_MODULES if not any(part.startswith("_") for part in m.split("."))]


def test_the_walk_finds_the_package():
    # The walk itself could silently find nothing (a namespace mix-up): it must see the
    # modules the rest of this file names.
    assert {f"camcourse.{m}" for m in LIBRARY_MODULES + OTHER_MODULES} <= set(ALL_MODULES)
    assert "camcourse._validate" in ALL_MODULES


@pytest.mark.parametrize("name", sorted(set(WALKED) - set(ALL_MODULES)))
def test_modules_not_imported_compile_and_have_a_docstring(name):
    spec = importlib.util.find_spec(name.rpartition(".")[0] or name)
    folder = Path(spec.origin).parent
    path = folder / f"{name.rpartition('.')[2]}.py"
    if not path.exists():
        path = folder / name.rpartition(".")[2] / "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))  # a syntax error fails here
    compile(tree, str(path), "exec")
    assert (ast.get_docstring(tree) or "").strip(), f"{name} has no module docstring"


@pytest.mark.parametrize("name", ALL_MODULES)
def test_every_module_imports_and_has_a_docstring(name):
    # A plain import, no try/except: a module that fails to import is a failure with its traceback.
    m = importlib.import_module(name)
    assert (m.__doc__ or "").strip(), f"{name} has no module docstring"


# Known documentation gaps: "module:<name>" or "<import path>" (fnmatch patterns) -> reason,
# each a strict xfail, so that fixing a gap turns its entry into a failure to be removed.
DOC_GAPS: dict[str, str] = {}
# numpydoc codes waived for some objects: "<import path>:<code>" (fnmatch) -> reason and owner.
# The test checks that each waived code still fails there: a fixed gap must drop its entry.
NUMPYDOC_WAIVED: dict[str, str] = {
    # The explorers' class docstrings describe what is shown and `values` in prose under
    # Parameters, which numpydoc reads as parameter lines, and `**params` is undocumented.
    # Owner: sliders (widgets/ becomes a package this session).
    "camcourse.widgets*.?*Explorer:PR01": "explorer **params not documented",
    "camcourse.widgets*.?*Explorer:PR02": "explorer prose parsed as parameters",
    "camcourse.widgets*.?*Explorer:PR10": "explorer prose parsed as parameters",
    # See Also descriptions start with a lower-case word. Owner: valid.
    "camcourse.figures*.save_all:SA03": "See Also description in lower case",
    "camcourse.sensor.gamma_correct:SA03": "See Also description in lower case",
    # A parameter description starts with a lower-case word. Owner: calib.
    "camcourse.calibio.photos_from_upload:PR08": "parameter description in lower case",
}


def _mark(key):
    if key in DOC_GAPS:
        return [pytest.mark.xfail(strict=True, reason=DOC_GAPS[key])]
    return []


@pytest.mark.parametrize("name", [pytest.param(m, marks=_mark(f"module:{m}")) for m in LIBRARY_MODULES + OTHER_MODULES])
def test_module_has_all_and_notes_docstring(name):
    m = mod(name)
    assert isinstance(getattr(m, "__all__", None), (list, tuple)), f"camcourse.{name} has no __all__"
    for public in m.__all__:
        assert hasattr(m, public), f"camcourse.{name}.__all__ lists missing {public}"
    doc = m.__doc__ or ""
    assert doc.strip(), f"camcourse.{name} has no module docstring"
    assert NOTES_REF.search(doc), f"camcourse.{name}'s docstring names no part of the notes"


@pytest.mark.parametrize("name", PUBLIC_MODULES)
def test_public_module_all_lists_what_exists(name):
    m = importlib.import_module(name)
    for public in getattr(m, "__all__", ()):
        assert hasattr(m, public), f"{name}.__all__ lists missing {public}"


def _public_objects(modules):
    """(import path where defined, object, module it was found in) for the public functions
    and classes of ``modules``' ``__all__``; a re-export is listed once, where it is defined."""
    out, seen = [], set()
    for name in modules:
        m = importlib.import_module(name)
        for public in getattr(m, "__all__", []):
            obj = getattr(m, public)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue  # constants such as color.PATTERNS
            path = f"{obj.__module__}.{obj.__qualname__}"
            if not path.startswith("camcourse.") or path in seen:
                continue  # re-exports of other projects' names; duplicates
            seen.add(path)
            out.append((path, obj, name))
    return out


# numpydoc's check codes (numpydoc.validate.ERROR_MSGS) enforced on every public function
# and class of every public module: the ones the code base passes, so any new docstring
# keeps to them.
ENFORCED = {
    "GL01",
    "GL02",
    "GL03",
    "GL05",
    "GL06",
    "GL07",
    "GL08",
    "GL09",
    "GL10",  # layout, known sections
    "SS01",
    "SS02",
    "SS03",
    "SS04",
    "SS06",  # a one-line summary, capitalised, ending in a period
    "PR02",
    "PR03",
    "PR05",
    "PR06",
    "PR08",
    "PR09",
    "PR10",  # documented parameters exist, in order
    "RT04",
    "RT05",
    "YD01",  # return descriptions; generators document Yields
    "SA02",
    "SA03",
    "SA04",  # See Also entries described
}
# Enforced on the library modules (the mathematics, figures, widgets, grading's API), as
# the hand-written check they replace did: every parameter documented, a Returns section
# for functions, runnable Examples. (A class documenting its fields under Attributes, as
# the result dataclasses do, satisfies PR01.)
ENFORCED_LIBRARY = {"PR01", "RT01", "EX01"}
# Not enforced, and why:
#   ES01  extended summary: a one-line summary is enough for many helpers.
#   SA01  See Also: useful where there are neighbours, noise elsewhere (210 objects lack one).
#   SS05  infinitive verb: summaries such as "Radius of the image circle ..." name what a
#         function returns, which the style guide allows (14 objects).
#   PR04  parameter types: explorer sliders and keyword options describe their type in prose.
#   PR07  parameter descriptions: a self-explaining `name : type` line is accepted.
#   RT02  the style names returned arrays with their shapes (`xi : (N, 2) array`), which
#         RT02 flags for a single return value (37 objects).
#   RT03  return descriptions: a named, shaped return line often says it all.
#   PR01/RT01/EX01 outside the library modules: course machinery (grading internals, the
#         command line, the edition builder) is documented in prose; 71/43/58 objects.
# Methods are not checked one by one: their classes' docstrings document them (numpydoc's
# GL08 would flag 10 properties and helpers without a docstring of their own).

LIBRARY_SCOPE = [f"camcourse.{m}" for m in LIBRARY_MODULES + ["figures", "widgets", "grading"]]
LIBRARY_PATHS = {path for path, _, _ in _public_objects(LIBRARY_SCOPE)}
DOC_OBJECTS = _public_objects(LIBRARY_SCOPE + PUBLIC_MODULES)


def _is_exception(obj):
    return inspect.isclass(obj) and issubclass(obj, BaseException)


def _codes_for(path, obj):
    codes = set(ENFORCED)
    if path in LIBRARY_PATHS and not _is_exception(obj):  # exceptions: a one-line docstring is the norm
        codes |= ENFORCED_LIBRARY
    return codes


@functools.cache
def _numpydoc_errors(path):
    return dict(numpydoc_validate(path)["errors"])


def _waived(path):
    return {key.rpartition(":")[2] for key in NUMPYDOC_WAIVED if fnmatch.fnmatchcase(path, key.rpartition(":")[0])}


def test_doc_objects_cover_the_package():
    paths = {path for path, _, _ in DOC_OBJECTS}
    assert "camcourse.rotation.rotvec_to_matrix" in paths and len(LIBRARY_PATHS) > 100
    assert all(path.startswith("camcourse.") for path in paths)
    for key in NUMPYDOC_WAIVED:  # a waiver that matches nothing is stale
        assert any(fnmatch.fnmatchcase(p, key.rpartition(":")[0]) for p in paths), key


@pytest.mark.parametrize("path, obj", [pytest.param(p, o, id=p, marks=_mark(p)) for p, o, _ in DOC_OBJECTS])
def test_public_docstring_numpydoc(path, obj):
    errors = _numpydoc_errors(path)
    codes = _codes_for(path, obj)
    if "PR01" in codes and inspect.isclass(obj) and re.search(r"^Attributes\n-{3,}$", inspect.getdoc(obj) or "", re.M):
        codes.discard("PR01")
    waived = _waived(path)
    found = {code: errors[code] for code in sorted(codes - waived) if code in errors}
    assert not found, f"{path}: numpydoc " + "; ".join(f"{c}: {m}" for c, m in found.items())
    fixed = sorted(code for code in waived & codes if code not in errors)
    assert not fixed, f"{path} now passes {fixed}: remove the entry from NUMPYDOC_WAIVED"


@pytest.mark.parametrize(
    "path, obj",
    [
        pytest.param(p, o, id=p, marks=_mark(p))
        for p, o, _ in DOC_OBJECTS
        if p in LIBRARY_PATHS and not _is_exception(o)
    ],
)
def test_library_docstring_names_the_notes(path, obj):
    doc = inspect.getdoc(obj) or ""
    assert NOTES_REF.search(doc), f"{path}'s docstring names no notes section, equation, appendix, figure or References"


# =====================================================================================
# 3. Bad input at the public boundary
# =====================================================================================


def _two_walls(n=5):
    g = np.arange(float(n))
    a, b = [m.ravel() for m in np.meshgrid(g, g)]
    return np.concatenate([np.c_[a, b, 0 * a], np.c_[0 * a, b, a + 1]])


W3D = _two_walls()  # 50 non-coplanar points
TRUTH = Camera(rotvec=[2.0, 0.6, -0.5], t=[9.0, 3.0, 7.0], pi=[320, 240], s=[800, 790])
XI3D = TRUTH.project(W3D)
W_PLANE = W3D[:25]
XI_PLANE = TRUTH.project(W_PLANE)
IMG = np.random.default_rng(1).random((16, 16))
SENSOR = Sensor()
RGB = np.full((6, 6, 3), 1000.0)

# Valid arguments for every callable; each bad case overrides one of them.
DEFAULTS = {
    optics.f_number: dict(focal_length=50.0, aperture_diameter=12.5),
    optics.aperture_diameter: dict(focal_length=50.0, f_number=4.0),
    optics.exposure_ratio: dict(n_from=4.0, n_to=8.0),
    optics.image_distance: dict(focal_length=50.0, object_distance=1000.0),
    optics.circle_of_confusion: dict(focal_length=50.0, f_number=2.0, focus_distance=1000.0, object_distance=2000.0),
    optics.hyperfocal_distance: dict(focal_length=50.0, f_number=4.0, coc=0.025),
    optics.depth_of_field: dict(focal_length=50.0, f_number=4.0, focus_distance=3000.0, coc=0.025),
    optics.field_of_view: dict(sensor_size=23.6, focal_length=18.0),
    optics.pillbox_kernel: dict(diameter=3.0),
    optics.defocus: dict(image=IMG, diameter=3.0),
    optics.blur_by_depth: dict(
        image=IMG,
        depth=np.full((16, 16), 1000.0),
        focal_length=50.0,
        f_number=2.0,
        focus_distance=1000.0,
        pixel_pitch=0.01,
    ),
    rotation.skew: dict(v=[1.0, 2.0, 3.0]),
    rotation.rotvec_to_matrix: dict(r=[0.1, 0.2, 0.3]),
    rotation.matrix_to_rotvec: dict(R=np.eye(3)),
    rotation.canonical_rotvec: dict(r=[0.1, 0.2, 0.3]),
    rotation.nearest_rotation: dict(M=np.eye(3)),
    distortion.radial_factor: dict(r=0.5, k=(0.1, 0.0)),
    distortion.distort: dict(x=[[0.1, 0.2]], k=(0.1, 0.0)),
    distortion.undistort: dict(y=[[0.1, 0.2]], k=(-0.1, 0.01)),
    distortion.max_radius: dict(k=(-0.3, 0.0)),
    camera.perspective: dict(X=[[1.0, 2.0, 4.0]]),
    Camera: dict(rotvec=[0.1, -0.2, 0.3], t=[0.5, -0.3, -8.0], pi=[320.0, 240.0], s=[800.0, 790.0], k=(-0.1, 0.01)),
    CAM.project: dict(W=[[0.0, 0.0, 0.0]]),
    CAM.world_to_camera: dict(W=[[0.0, 0.0, 0.0]]),
    CAM.in_front: dict(W=[[0.0, 0.0, 0.0]]),
    CAM.to_canonical: dict(xi=[[320.0, 240.0]]),
    CAM.to_pixels: dict(x=[[0.0, 0.0]]),
    Camera.from_vector: dict(p=CAM.to_vector()),
    Camera.from_opencv: dict(K=CAM.K, dist=[-0.1, 0.01, 0, 0, 0], rvec=[0.1, 0.2, 0.3], tvec=[0, 0, 5.0]),
    calibration.linear_calibration: dict(W=W3D, xi=XI3D),
    calibration.calibrate: dict(W=W3D, xi=XI3D),
    calibration.calibrate_views: dict(W_views=[W3D], xi_views=[XI3D]),
    calibration.reprojection_error: dict(camera=TRUTH, W=W3D, xi=XI3D),
    calibration.dlt_matrix: dict(W=W3D, xi=XI3D),
    calibration.hartley_normalization: dict(points=XI3D),
    calibration.unpack_q: dict(q=np.c_[TRUTH.K @ TRUTH.R, -TRUTH.K @ TRUTH.R @ TRUTH.t].ravel()),
    calibration.projection_jacobian: dict(camera=TRUTH, W=W3D),
    sensor.gamma_correct: dict(v=[0.0, 0.5, 1.0], gamma=2.2),
    sensor.gamma_expand: dict(v=[0.0, 0.5, 1.0], gamma=2.2),
    Sensor: dict(),
    SENSOR.capture: dict(photon_flux=np.full((4, 4), 1000.0), exposure_time=0.01, rng=0),
    SENSOR.expected: dict(photon_flux=1000.0, exposure_time=0.5),
    SENSOR.variance: dict(photon_flux=1000.0, exposure_time=0.5),
    SENSOR.snr: dict(photon_flux=1000.0, exposure_time=0.5),
    SENSOR.flux_from_irradiance: dict(irradiance=100.0),
    sensor.photon_transfer_curve: dict(
        sensor=SENSOR, flux_levels=np.linspace(0, 60000, 8), exposure_time=1.0, rng=0, shape=(16, 16)
    ),
    sensor.integrate_pixels: dict(irradiance=np.ones((8, 8)), fill_factor=0.5, oversample=4),
    color.bayer_masks: dict(shape=(4, 6), pattern="RGGB"),
    color.bayer_mosaic: dict(rgb=RGB, pattern="RGGB"),
    color.demosaic_bilinear: dict(raw=RGB[..., 0], pattern="RGGB"),
    color.demosaic_malvar: dict(raw=RGB[..., 0], pattern="RGGB"),
    color.three_sensor_capture: dict(rgb_flux=RGB, sensor=SENSOR, exposure_time=0.5, rng=0),
    color.bayer_capture: dict(rgb_flux=RGB, sensor=SENSOR, exposure_time=0.5, rng=0),
    color.psnr: dict(a=np.zeros((4, 4)), b=np.ones((4, 4)), data_range=1.0),
}

# Targets, rendered photographs and the detector.
_BOARD = Target.checkerboard((4, 3), 1.0)
_VIEW = Camera(rotvec=[0.05, -0.05, 0.0], t=[2.5, 2.0, -9.0], pi=[80.0, 60.0], s=[150.0, 150.0])
_PHOTO = imaging.render_checkerboard(_VIEW, (4, 3), 1.0, (160, 120), supersample=2)
DEFAULTS.update(
    {
        targets.checkerboard: dict(inner_corners=(4, 3), square=1.0),
        targets.two_plane_target: dict(inner_corners=(4, 3), square=1.0),
        targets.circle_grid: dict(grid=(4, 3), spacing=1.0, radius=0.3),
        imaging.render_target: dict(camera=_VIEW, target=_BOARD, image_size=(32, 24), supersample=2),
        imaging.render_checkerboard: dict(
            camera=_VIEW, inner_corners=(4, 3), square=1.0, image_size=(32, 24), supersample=2
        ),
        imaging.render_circle_grid: dict(
            camera=_VIEW, grid=(4, 3), spacing=1.0, radius=0.3, image_size=(32, 24), supersample=2
        ),
        imaging.pixel_rays: dict(camera=_VIEW, image_size=(8, 6)),
        imaging.visible_face: dict(camera=_VIEW, target=_BOARD, image_size=(8, 6)),
        imaging.look_at: dict(t=[0, 0, -10.0], aim=[0, 0, 0.0]),
        imaging.sensor_noise: dict(sensor=SENSOR, peak_flux=20000.0, exposure_time=0.5),
        features.find_checkerboard_corners: dict(image=_PHOTO, inner_corners=(4, 3)),
        features.ellipse_centre_bias: dict(
            camera=Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800]),
            centre=[1.0, 0.5, 0.0],
            normal=[0.3, 0.0, 1.0],
            radius=0.5,
        ),
    }
)


def _fname(f):
    return getattr(f, "__qualname__", getattr(f, "__name__", repr(f)))


@pytest.mark.parametrize("func", list(DEFAULTS), ids=_fname)
def test_valid_defaults_work(func):
    """The base arguments of the table are valid, so each bad case tests one argument."""
    func(**DEFAULTS[func])


# Generic bad values.
SCALAR_BAD = [("nan", NAN), ("inf", INF), ("str", "abc"), ("none", None), ("complex", 1j)]
POSITIVE_BAD = SCALAR_BAD + [("zero", 0.0), ("negative", -1.0)]


def _arrays_bad(good_shape):
    """NaN, inf, a string, None, complex and a wrong last axis for an array argument."""
    good = np.ones(good_shape)
    wrong = np.ones(good_shape[:-1] + (good_shape[-1] + 1,)) if good_shape else np.ones(2)
    out = [
        ("nan", np.where(good > 0, NAN, 0.0)),
        ("inf", good * INF),
        ("str", "abc"),
        ("none", None),
        ("complex", good * 1j),
        ("shape", wrong),
    ]
    return out


CASES = []  # (id, func, kwargs, argument name)
# Case ids whose failure is known: reason, each a strict xfail. Empty: both known gaps
# (the ellipse_centre_bias messages for a circle behind the camera and for arguments that
# do not broadcast) have been fixed.
KNOWN: dict[str, str] = {}


def bad(func, arg, values, name=None):
    """Register one case per (label, value): ``func(**DEFAULTS[func] | {arg: value})``."""
    for label, value in values:
        kwargs = {**DEFAULTS[func], arg: value}
        CASES.append((f"{_fname(func)}-{arg}-{label}", func, kwargs, name or arg))


def bad_kwargs(label, func, name, **over):
    CASES.append((f"{_fname(func)}-{name}-{label}", func, {**DEFAULTS[func], **over}, name))


# --- optics ----------------------------------------------------------------------------------
# Arguments that do not broadcast: the message must name every argument involved.
for f, a1, a2 in (
    (optics.f_number, "focal_length", "aperture_diameter"),
    (optics.aperture_diameter, "focal_length", "f_number"),
    (optics.exposure_ratio, "n_from", "n_to"),
    (optics.image_distance, "focal_length", "object_distance"),
    (optics.circle_of_confusion, "f_number", "object_distance"),
    (optics.hyperfocal_distance, "focal_length", "coc"),
    (optics.depth_of_field, "focal_length", "focus_distance"),
    (optics.field_of_view, "sensor_size", "focal_length"),
):
    base = DEFAULTS[f]
    CASES.append((f"{_fname(f)}-broadcast", f, {**base, a1: np.full(2, base[a1]), a2: np.full(3, base[a2])}, (a1, a2)))
for f in (
    optics.f_number,
    optics.aperture_diameter,
    optics.exposure_ratio,
    optics.hyperfocal_distance,
    optics.field_of_view,
):
    for arg in DEFAULTS[f]:
        bad(f, arg, POSITIVE_BAD)
for f in (optics.image_distance, optics.circle_of_confusion, optics.depth_of_field):
    for arg in ("focal_length", "f_number", "coc"):
        if arg in DEFAULTS[f]:
            bad(f, arg, POSITIVE_BAD)
bad(optics.image_distance, "object_distance", SCALAR_BAD[:1] + SCALAR_BAD[2:] + [("negative", -1.0), ("at-f", 50.0)])
bad(optics.circle_of_confusion, "focus_distance", [("nan", NAN), ("str", "x"), ("inside-f", 10.0)])
bad(optics.circle_of_confusion, "object_distance", [("nan", NAN), ("negative", -5.0), ("none", None)])
bad(optics.depth_of_field, "focus_distance", [("nan", NAN), ("none", None), ("at-f", 50.0)])
bad(optics.pillbox_kernel, "diameter", SCALAR_BAD + [("negative", -1.0), ("array", [3.0, 4.0])])
bad(
    optics.defocus,
    "image",
    [
        ("nan", np.full((4, 4), NAN)),
        ("1d", np.ones(5)),
        ("4d", np.ones((2, 2, 2, 2))),
        ("empty", np.ones((0, 5))),
        ("str", "abc"),
        ("none", None),
        ("complex", np.ones((4, 4)) * 1j),
        ("no-channels", np.ones((4, 4, 0))),
    ],
)
bad(optics.defocus, "diameter", [("nan", NAN), ("negative", -2.0), ("str", "3")])
bad(optics.defocus, "method", [("unknown", "spline")])
bad(
    optics.blur_by_depth,
    "depth",
    [("shape", np.ones((4, 4))), ("negative", -np.ones((16, 16))), ("nan", np.full((16, 16), NAN))],
)
bad(optics.blur_by_depth, "image", [("nan", np.full((16, 16), NAN)), ("1d", np.ones(16))])
bad(optics.blur_by_depth, "pixel_pitch", [("zero", 0.0), ("nan", NAN), ("str", "x")])
bad(optics.blur_by_depth, "focal_length", [("negative", -50.0), ("str", "x")])
bad(optics.blur_by_depth, "f_number", [("zero", 0.0), ("none", None)])
bad(optics.blur_by_depth, "focus_distance", [("inside-f", 10.0), ("nan", NAN)])

# --- rotation --------------------------------------------------------------------------------
bad(rotation.skew, "v", _arrays_bad((3,)) + [("scalar", 1.0), ("empty-1d", [])])
bad(rotation.rotvec_to_matrix, "r", _arrays_bad((3,)) + [("scalar", 1.0)])
bad(rotation.canonical_rotvec, "r", _arrays_bad((2, 3)))
bad(
    rotation.matrix_to_rotvec,
    "R",
    _arrays_bad((3, 3)) + [("vector", np.ones(3)), ("not-orthogonal", 2 * np.eye(3)), ("reflection", -np.eye(3))],
)
bad(rotation.nearest_rotation, "M", _arrays_bad((3, 3)) + [("vector", np.ones(3))])

# --- distortion ------------------------------------------------------------------------------
K_BAD = [
    ("nan", [NAN, 0.0]),
    ("inf", [0.1, INF]),
    ("str", "ab"),
    ("none", None),
    ("complex", [1j, 0]),
    ("shape", [0.1, 0.0, 0.0]),
    ("scalar", 0.1),
]
for f in (distortion.radial_factor, distortion.distort, distortion.undistort, distortion.max_radius):
    bad(f, "k", K_BAD)
bad(distortion.radial_factor, "r", [("nan", NAN), ("str", "x"), ("none", None), ("complex", 1j)])
bad(distortion.distort, "x", _arrays_bad((1, 2)))
bad(distortion.undistort, "y", _arrays_bad((1, 2)))
# k1 = -0.3: r (1 + k1 r^2) peaks at r = 1/sqrt(0.9), radius 0.703; |y| = 3 has no inverse.
bad_kwargs("beyond-fold", distortion.undistort, "y", y=[[3.0, 0.0]], k=(-0.3, 0.0))
bad(distortion.undistort, "method", [("unknown", "secant"), ("none", None)])
bad(distortion.undistort, "tol", [("zero", 0.0), ("nan", NAN), ("str", "x")])
bad(distortion.undistort, "max_iterations", [("zero", 0), ("float", 5.5), ("str", "x")])

# --- camera ----------------------------------------------------------------------------------
bad(camera.perspective, "X", _arrays_bad((1, 3)) + [("behind", [[0.0, 0.0, -1.0]])])
for arg, n in (("rotvec", 3), ("t", 3), ("pi", 2), ("s", 2), ("k", 2)):
    bad(Camera, arg, _arrays_bad((n,)) + [("scalar", 1.0)])
bad(Camera, "s", [("negative", [-800.0, 800.0]), ("zero", [800.0, 0.0])])
for meth in (CAM.project, CAM.world_to_camera, CAM.in_front):
    bad(meth, "W", _arrays_bad((1, 3)))
bad(CAM.project, "W", [("behind", [[0.0, 0.0, -20.0]])])
bad(CAM.to_canonical, "xi", _arrays_bad((1, 2)))
bad(CAM.to_canonical, "method", [("unknown", "secant")])
CAM_BARREL = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800], k=(-0.3, 0.0))
CAM_IDEAL = Camera(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
DEFAULTS[CAM_BARREL.to_canonical] = dict(xi=[[320.0, 240.0]])
DEFAULTS[CAM_IDEAL.to_canonical] = dict(xi=[[320.0, 240.0]])
bad(CAM_BARREL.to_canonical, "xi", [("beyond-image-circle", [[5000.0, 240.0]])])
bad(CAM_IDEAL.to_canonical, "method", [("unknown-without-distortion", "secant")])
bad(CAM.to_pixels, "x", _arrays_bad((1, 2)))
bad(Camera.from_vector, "p", _arrays_bad((12,)) + [("short", np.ones(11))])
bad_kwargs("negative-s", Camera.from_vector, "s", p=np.r_[CAM.to_vector()[:8], -1.0, 1.0, 0, 0])
bad(
    Camera.from_opencv,
    "K",
    _arrays_bad((3, 3))
    + [
        ("skew", [[800, 5, 320], [0, 800, 240], [0, 0, 1]]),
        ("negative-f", [[-800, 0, 320], [0, 800, 240], [0, 0, 1]]),
        ("last-row", np.diag([800.0, 800.0, 2.0])),
    ],
)
bad(
    Camera.from_opencv,
    "dist",
    [
        ("length-3", [0.1, 0.0, 0.01]),
        ("short", [0.1]),
        ("nan", [NAN, 0, 0, 0]),
        ("str", "ab"),
        ("matrix", np.zeros((3, 3))),
    ],
)
bad(Camera.from_opencv, "rvec", [("shape", [0.1, 0.2]), ("nan", [NAN, 0, 0]), ("none", None)])
bad(Camera.from_opencv, "tvec", [("shape", [0.1, 0.2, 0.3, 0.4]), ("inf", [INF, 0, 0]), ("str", "abc")])

# --- calibration -----------------------------------------------------------------------------
for f in (
    calibration.linear_calibration,
    calibration.calibrate,
    calibration.dlt_matrix,
    calibration.projection_jacobian,
    calibration.reprojection_error,
):
    W_bad = _arrays_bad(W3D.shape) + [("batch", W3D[None])]
    bad(f, "W", W_bad)
for f in (
    calibration.linear_calibration,
    calibration.calibrate,
    calibration.dlt_matrix,
    calibration.reprojection_error,
):
    bad(f, "xi", _arrays_bad(XI3D.shape) + [("length", XI3D[:-1])])
for f in (calibration.linear_calibration, calibration.calibrate):
    bad(f, "xi", [("coincident", np.ones_like(XI3D))])
bad(calibration.calibrate_views, "xi_views", [("coincident", [np.ones_like(XI_PLANE)] * 2)])
bad_kwargs(
    "coincident", calibration.calibrate_views, "W_views", W_views=[np.ones_like(W_PLANE)] * 2, xi_views=[XI_PLANE] * 2
)
bad(calibration.calibrate, "initial", [("str", "camera"), ("vector", CAM.to_vector())])
bad_kwargs(
    "behind",
    calibration.calibrate,
    "initial",
    initial=Camera(rotvec=[0, 0, 0], t=[0, 0, 100.0], pi=[320, 240], s=[800, 800]),
)
bad(calibration.calibrate, "max_iterations", [("zero", 0), ("float", 10.0), ("str", "x"), ("none", None)])
for tol in ("ftol", "xtol", "gtol"):
    bad(calibration.calibrate, tol, [("zero", 0.0), ("nan", NAN), ("str", "x"), ("none", None)])
bad(calibration.calibrate, "distortion", [("str", "yes"), ("none", None)])
bad(
    calibration.calibrate_views,
    "W_views",
    [("str", "abc"), ("none", None), ("nan", [W3D * NAN]), ("shape", [W3D[:, :2]]), ("count", [W3D, W3D])],
)
bad(
    calibration.calibrate_views,
    "xi_views",
    [("str", "abc"), ("none", None), ("empty", []), ("inf", [XI3D * INF]), ("shape", [W3D])],
)
bad(calibration.calibrate_views, "initial", [("str", "camera"), ("wrong-count", [CAM, CAM])])
bad(calibration.calibrate_views, "distortion", [("str", "yes"), ("none", None)])
bad(calibration.calibrate_views, "max_iterations", [("zero", 0)])
bad(calibration.reprojection_error, "camera", [("str", "cam"), ("none", None), ("vector", CAM.to_vector())])
bad(calibration.projection_jacobian, "camera", [("none", None)])
bad(
    calibration.hartley_normalization,
    "points",
    [("nan", XI3D * NAN), ("1d", np.ones(3)), ("one", XI3D[:1]), ("str", "abc"), ("none", None)],
)
bad(calibration.unpack_q, "q", _arrays_bad((12,)))

# --- sensor ----------------------------------------------------------------------------------
for f in (sensor.gamma_correct, sensor.gamma_expand):
    bad(
        f,
        "v",
        [
            ("nan", [NAN]),
            ("inf", [INF]),
            ("str", "abc"),
            ("none", None),
            ("complex", [0.5j]),
            ("negative", [-0.1]),
            ("above-max", [1.5]),
        ],
    )
    bad(f, "gamma", POSITIVE_BAD + [("array", [1.0, 2.0])])
    bad(f, "v_max", POSITIVE_BAD)
for arg in ("quantum_efficiency", "fill_factor"):
    bad(Sensor, arg, SCALAR_BAD + [("zero", 0.0), ("above-one", 1.5)])
for arg in ("pixel_area", "full_well", "gain", "iso", "base_iso", "gamma"):
    bad(Sensor, arg, POSITIVE_BAD)
for arg in ("dark_current", "read_noise"):
    bad(Sensor, arg, SCALAR_BAD + [("negative", -1.0)])
bad(Sensor, "bits", [("zero", 0), ("big", 20), ("float", 12.0), ("str", "12"), ("none", None), ("bool", True)])
bad(Sensor, "black_level", SCALAR_BAD + [("negative", -1.0), ("top", 4095.0)])
for meth in (SENSOR.capture, SENSOR.expected, SENSOR.variance, SENSOR.snr):
    bad(
        meth,
        "photon_flux",
        [("nan", NAN), ("inf", INF), ("negative", -1.0), ("str", "x"), ("none", None), ("complex", 1j)],
    )
    bad(meth, "exposure_time", [("nan", NAN), ("negative", -1.0), ("str", "x"), ("none", None), ("array", [1.0, 2.0])])
bad(SENSOR.capture, "rng", [("str", "seed"), ("float", 1.5)])
bad(SENSOR.capture, "shape", [("str", "ab"), ("negative", (-1, 4)), ("mismatch", (3, 5)), ("int", 5.5)])
bad(SENSOR.flux_from_irradiance, "irradiance", [("nan", NAN), ("negative", -1.0), ("str", "x")])
bad(sensor.photon_transfer_curve, "sensor", [("str", "sensor"), ("none", None)])
bad(
    sensor.photon_transfer_curve,
    "flux_levels",
    [
        ("nan", [NAN, 1.0]),
        ("2d", np.ones((2, 2))),
        ("negative", [-1.0, 1.0]),
        ("empty", []),
        ("str", "abc"),
        ("none", None),
        ("all-dark", [0.0, 0.0]),
    ],
)
bad(sensor.photon_transfer_curve, "exposure_time", [("zero", 0.0), ("nan", NAN), ("str", "x")])
bad(sensor.photon_transfer_curve, "shape", [("none", None), ("str", "ab"), ("negative", (-4, 4)), ("int", 16)])
bad(sensor.photon_transfer_curve, "rng", [("str", "seed")])
bad(
    sensor.integrate_pixels,
    "irradiance",
    [
        ("nan", np.full((8, 8), NAN)),
        ("1d", np.ones(8)),
        ("indivisible", np.ones((9, 8))),
        ("empty", np.ones((0, 8))),
        ("str", "abc"),
        ("none", None),
    ],
)
bad(sensor.integrate_pixels, "fill_factor", SCALAR_BAD + [("zero", 0.0), ("above-one", 1.5)])
bad(sensor.integrate_pixels, "oversample", [("zero", 0), ("float", 4.0), ("str", "4"), ("none", None)])

# --- color -----------------------------------------------------------------------------------
PATTERN_BAD = [("unknown", "RGBG"), ("none", None), ("int", 5), ("short", "RG")]
bad(
    color.bayer_masks,
    "shape",
    [("1d", (4,)), ("3d", (4, 4, 3)), ("negative", (4, -2)), ("float", (4.5, 4)), ("str", "ab"), ("none", None)],
)
for f in (color.bayer_masks, color.bayer_mosaic, color.demosaic_bilinear, color.demosaic_malvar, color.bayer_capture):
    bad(f, "pattern", PATTERN_BAD)
bad(
    color.bayer_mosaic,
    "rgb",
    [
        ("nan", RGB * NAN),
        ("2d", RGB[..., 0]),
        ("4-channels", np.ones((4, 4, 4))),
        ("str", "abc"),
        ("none", None),
        ("complex", RGB * 1j),
    ],
)
for f in (color.demosaic_bilinear, color.demosaic_malvar):
    bad(
        f,
        "raw",
        [
            ("nan", np.full((4, 4), NAN)),
            ("3d", RGB),
            ("tiny", np.ones((1, 4))),
            ("str", "abc"),
            ("none", None),
            ("complex", np.ones((4, 4)) * 1j),
        ],
    )
for f in (color.three_sensor_capture, color.bayer_capture):
    bad(f, "rgb_flux", [("nan", RGB * NAN), ("negative", -RGB), ("2d", RGB[..., 0]), ("str", "abc"), ("none", None)])
    bad(f, "sensor", [("str", "sensor"), ("none", None)])
    bad(f, "exposure_time", [("negative", -1.0), ("nan", NAN), ("str", "x")])
    bad(f, "rng", [("str", "seed")])
bad(color.bayer_capture, "rgb_flux", [("tiny", np.ones((1, 1, 3)))])
bad(color.bayer_capture, "method", [("unknown", "nearest"), ("none", None)])
bad(
    color.psnr,
    "a",
    [
        ("nan", np.full((4, 4), NAN)),
        ("str", "abc"),
        ("none", None),
        ("shape", np.zeros((3, 4))),
        ("empty", np.zeros((0, 4))),
    ],
)
bad_kwargs("both-empty", color.psnr, "a", a=np.zeros((0, 4)), b=np.zeros((0, 4)))
bad(color.psnr, "b", [("inf", np.full((4, 4), INF)), ("complex", np.ones((4, 4)) * 1j)])
bad(color.psnr, "data_range", POSITIVE_BAD)

# --- targets, imaging, features ---------------------------------------------------------------
GRID_BAD = [("zero", (0, 3)), ("float", (4.5, 3)), ("str", "ab"), ("none", None), ("one", (4,)), ("negative", (-4, 3))]
for f in (targets.checkerboard, targets.two_plane_target):
    bad(f, "inner_corners", GRID_BAD)
    bad(f, "square", POSITIVE_BAD)
bad(targets.circle_grid, "grid", GRID_BAD)
bad(targets.circle_grid, "spacing", POSITIVE_BAD)
bad(targets.circle_grid, "radius", POSITIVE_BAD + [("touching", 0.5)])

CAMERA_BAD = [("str", "camera"), ("none", None), ("vector", CAM.to_vector())]
SIZE_BAD = [("zero", (0, 24)), ("float", (32.0, 24)), ("str", "32x24"), ("none", None), ("one", (32,))]
for f in (
    imaging.render_target,
    imaging.render_checkerboard,
    imaging.render_circle_grid,
    imaging.pixel_rays,
    imaging.visible_face,
):
    bad(f, "camera", CAMERA_BAD)
    bad(f, "image_size", SIZE_BAD)
for f in (imaging.render_target, imaging.visible_face):
    bad(f, "target", [("points", targets.checkerboard((4, 3))), ("none", None)])
bad(imaging.render_target, "supersample", [("zero", 0), ("big", 17), ("float", 2.0), ("none", None)])
for arg in ("dark", "light", "background"):
    bad(imaging.render_target, arg, [("nan", NAN), ("above-one", 1.5), ("str", "x")])
bad(imaging.render_target, "defocus", [("negative", -1.0), ("nan", NAN), ("str", "x")])
bad(imaging.render_target, "noise", [("not-callable", 5)])
bad_kwargs("str", imaging.render_target, "rng", rng="seed", noise=imaging.sensor_noise(SENSOR, 2e4, 0.5))
bad(imaging.render_checkerboard, "inner_corners", GRID_BAD[:3])
bad(imaging.render_checkerboard, "square", [("negative", -1.0), ("nan", NAN)])
bad(imaging.render_circle_grid, "radius", [("touching", 0.5), ("negative", -0.3)])
bad(imaging.look_at, "t", _arrays_bad((3,)))
bad(imaging.look_at, "aim", _arrays_bad((3,)) + [("at-t", [0, 0, -10.0])])
bad(imaging.look_at, "up", [("parallel", [0, 0, 1.0]), ("nan", [NAN, 0, 0])])
bad(imaging.sensor_noise, "sensor", [("str", "sensor"), ("none", None)])
bad(imaging.sensor_noise, "peak_flux", POSITIVE_BAD)
bad(imaging.sensor_noise, "exposure_time", POSITIVE_BAD)

bad(
    features.find_checkerboard_corners,
    "image",
    [
        ("nan", np.full((40, 40), NAN)),
        ("1d", np.ones(40)),
        ("small", np.ones((5, 5))),
        ("str", "abc"),
        ("none", None),
        ("complex", np.ones((40, 40)) * 1j),
        ("empty", np.ones((0, 40))),
    ],
)
bad(
    features.find_checkerboard_corners,
    "inner_corners",
    [("one", (1, 3)), ("float", (4.0, 3)), ("str", "4x3"), ("none", None)],
)
bad(features.find_checkerboard_corners, "mask", [("shape", np.ones((4, 4), bool))])
bad(features.find_checkerboard_corners, "sigma", [("negative", -1.0), ("nan", NAN), ("str", "x")])
bad(features.ellipse_centre_bias, "camera", CAMERA_BAD)
bad(features.ellipse_centre_bias, "centre", _arrays_bad((3,)) + [("behind", [0.0, 0.0, -20.0])])
bad(features.ellipse_centre_bias, "normal", _arrays_bad((3,)) + [("zero", [0.0, 0.0, 0.0])])
bad_kwargs("broadcast", features.ellipse_centre_bias, "radius", centre=np.zeros((2, 3)), radius=[0.1, 0.2, 0.3])
CASES.append(
    (
        "ellipse_centre_bias-broadcast-names-all",
        features.ellipse_centre_bias,
        {
            **DEFAULTS[features.ellipse_centre_bias],
            "centre": np.zeros((2, 3)),
            "normal": np.tile([0.0, 0.0, 1.0], (4, 1)),
            "radius": [0.1, 0.2, 0.3],
        },
        ("centre", "normal", "radius"),
    )
)
# Centre 0.5 in front of the camera, plane almost edge-on: the rim of radius 3 reaches
# X3 = 0.5 - 3 cos(atan(0.1)) < 0, so the radius is at fault, not the centre.
bad_kwargs(
    "rim-behind", features.ellipse_centre_bias, "radius", centre=[0.0, 0.0, -9.5], normal=[1.0, 0.0, 0.1], radius=3.0
)
bad(
    features.ellipse_centre_bias,
    "radius",
    [("nan", NAN), ("inf", INF), ("negative", -0.5), ("zero", 0.0), ("str", "x"), ("none", None), ("complex", 1j)],
)


def _case_marks(case_id, func):
    if case_id in KNOWN:
        return [pytest.mark.xfail(strict=True, reason=KNOWN[case_id])]
    return []


@pytest.mark.parametrize(
    "func, kwargs, name", [pytest.param(f, kw, n, id=i, marks=_case_marks(i, f)) for i, f, kw, n in CASES]
)
def test_bad_input_raises_value_error_naming_argument(func, kwargs, name):
    with pytest.raises(ValueError) as info:
        func(**kwargs)
    # The argument's name as a word of its own: "s" in "points" does not count. A tuple
    # of names (arguments that do not fit together) must all be named.
    for n in (name,) if isinstance(name, str) else name:
        assert re.search(rf"(?<![A-Za-z0-9_]){re.escape(n)}(?![A-Za-z0-9_])", str(info.value)), (
            f"message does not name {n!r}: {info.value}"
        )


# --- empty batches -----------------------------------------------------------------------------
EMPTY3 = np.zeros((0, 3))
EMPTY2 = np.zeros((0, 2))
EMPTY_CASES = [
    ("skew", lambda: rotation.skew(EMPTY3), (0, 3, 3)),
    ("rotvec_to_matrix", lambda: rotation.rotvec_to_matrix(EMPTY3), (0, 3, 3)),
    ("matrix_to_rotvec", lambda: rotation.matrix_to_rotvec(np.zeros((0, 3, 3))), (0, 3)),
    ("canonical_rotvec", lambda: rotation.canonical_rotvec(EMPTY3), (0, 3)),
    ("nearest_rotation", lambda: rotation.nearest_rotation(np.zeros((0, 3, 3))), (0, 3, 3)),
    ("distort", lambda: distortion.distort(EMPTY2, (0.1, 0.0)), (0, 2)),
    ("undistort-newton", lambda: distortion.undistort(EMPTY2, (-0.1, 0.01)), (0, 2)),
    ("undistort-brent", lambda: distortion.undistort(EMPTY2, (-0.1, 0.01), method="brent"), (0, 2)),
    ("radial_factor", lambda: distortion.radial_factor(np.zeros(0), (0.1, 0.0)), (0,)),
    ("perspective", lambda: camera.perspective(EMPTY3), (0, 2)),
    ("project", lambda: CAM.project(EMPTY3), (0, 2)),
    ("world_to_camera", lambda: CAM.world_to_camera(EMPTY3), (0, 3)),
    ("in_front", lambda: CAM.in_front(EMPTY3), (0,)),
    ("to_canonical", lambda: CAM.to_canonical(EMPTY2), (0, 2)),
    ("to_pixels", lambda: CAM.to_pixels(EMPTY2), (0, 2)),
    ("f_number", lambda: optics.f_number(np.zeros(0) + 50, 12.5), (0,)),
    ("depth_of_field", lambda: optics.depth_of_field(50.0, 4.0, np.zeros(0), 0.025)[1], (0,)),
    ("circle_of_confusion", lambda: optics.circle_of_confusion(50.0, 2.0, 1000.0, np.zeros(0)), (0,)),
    ("gamma_correct", lambda: sensor.gamma_correct(np.zeros((0, 3)), 2.2), (0, 3)),
    ("capture", lambda: SENSOR.capture(np.zeros((0, 3)), 0.5, rng=0), (0, 3)),
    ("expected", lambda: SENSOR.expected(np.zeros((0, 3)), 0.5), (0, 3)),
    ("variance", lambda: SENSOR.variance(np.zeros((0, 3)), 0.5), (0, 3)),
    ("bayer_masks", lambda: color.bayer_masks((0, 4)), (0, 4, 3)),
    (
        "ellipse_centre_bias",
        lambda: features.ellipse_centre_bias(
            DEFAULTS[features.ellipse_centre_bias]["camera"], EMPTY3, [0, 0, 1.0], 0.5
        ),
        (0, 2),
    ),
]


@pytest.mark.parametrize("call, shape", [pytest.param(c, s, id=i) for i, c, s in EMPTY_CASES])
def test_empty_batch_gives_empty_result(call, shape):
    assert np.shape(call()) == shape


# --- results are never silently NaN ------------------------------------------------------------
def test_no_silent_nan_on_valid_edges():
    # Edges of the valid domain: on the focal plane, at infinity, tiny and huge rotations.
    assert optics.circle_of_confusion(50.0, 2.0, INF, INF) == 0.0
    assert np.all(np.isfinite(optics.depth_of_field(50.0, 4.0, INF, 0.025)[0]))
    r = np.array([[0, 0, 0], [1e-300, 0, 0], [np.pi, 0, 0], [0, 0, 50.0]])
    assert np.all(np.isfinite(rotation.rotvec_to_matrix(r)))
    assert np.all(np.isfinite(rotation.matrix_to_rotvec(rotation.rotvec_to_matrix(r))))
    assert np.all(np.isfinite(distortion.undistort([[0.0, 0.0]], (-0.1, 0.01))))


# --- degenerate calibrations say why ---------------------------------------------------------
@pytest.mark.parametrize("func", [calibration.linear_calibration, calibration.calibrate])
def test_coplanar_points_are_degenerate(func):
    with pytest.raises(camcourse.DegenerateConfigurationError, match="coplanar"):
        func(W_PLANE, XI_PLANE)


@pytest.mark.parametrize("func", [calibration.linear_calibration, calibration.calibrate])
@pytest.mark.parametrize("n", [0, 1, 5])
def test_too_few_points_are_degenerate(func, n):
    with pytest.raises(camcourse.DegenerateConfigurationError, match=rf"\b6\b.*\b{n}\b"):
        func(W3D[:n], XI3D[:n])


def test_calibrate_views_too_few_points_is_degenerate():
    with pytest.raises(camcourse.DegenerateConfigurationError, match=r"\b3\b"):
        calibration.calibrate_views([W3D[:3]], [XI3D[:3]])


def test_single_planar_view_is_degenerate():
    with pytest.raises(camcourse.DegenerateConfigurationError, match="planar"):
        calibration.calibrate_views([W_PLANE], [XI_PLANE])
