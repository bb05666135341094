"""Tests of camcourse._validate, the one validation layer (issue 14).

The helpers' own behaviour: what passes, what is returned, and that every
refusal is a ValueError naming the argument. Integer acceptance is checked
against Python's own notion of "usable as an index" (``operator.index``),
minus bools, which the layer refuses on purpose.
"""

from __future__ import annotations

import ast
import operator
from decimal import Decimal
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from camcourse import _validate
from camcourse._validate import as_bool, as_camera, as_int_at_least, as_positive_scalar, as_vector


# ------------------------------------------------------------ as_positive_scalar
@pytest.mark.parametrize(
    "value, expected",
    [
        (2, 2.0),
        (0.5, 0.5),
        (np.float32(0.25), 0.25),
        (np.int64(7), 7.0),
        (np.array(3.5), 3.5),
        (1e-300, 1e-300),
    ],
)
def test_positive_scalar_accepts(value, expected):
    out = as_positive_scalar(value, "tol")
    assert type(out) is float
    assert out == expected


@pytest.mark.parametrize(
    "value, match",
    [
        (0.0, r"tol must be > 0, got 0"),
        (-1.5, r"tol must be > 0, got -1\.5"),
        (np.nan, r"tol must be finite"),
        (np.inf, r"tol must be finite"),
        (True, r"tol must be a real number, got bool"),
        ("1", r"tol must be a real number, got str"),
        (None, r"tol must be a real number, got NoneType"),
        (1j, r"tol must be a real number, got complex"),
        ([1.0], r"tol must be a real number, got list"),
        (np.array([1.0, 2.0]), r"tol must be a scalar, got shape \(2,\)"),
    ],
)
def test_positive_scalar_refuses(value, match):
    with pytest.raises(ValueError, match=match):
        as_positive_scalar(value, "tol")


def test_positive_scalar_allow_zero():
    assert as_positive_scalar(0, "margin", allow_zero=True) == 0.0
    assert as_positive_scalar(-0.0, "margin", allow_zero=True) == 0.0
    with pytest.raises(ValueError, match=r"margin must be >= 0, got -1"):
        as_positive_scalar(-1, "margin", allow_zero=True)


def test_positive_scalar_equals_the_two_step_spelling():
    # the helper replaces as_positive(as_finite_scalar(x, n), n) everywhere; same results
    for v in (3, 0.1, np.float16(2.0), np.uint8(9)):
        assert as_positive_scalar(v, "x") == _validate.as_positive(_validate.as_finite_scalar(v, "x"), "x")


# -------------------------------------------------------------- as_int_at_least
INT_CANDIDATES = [
    0,
    1,
    5,
    -3,
    2**40,
    np.int8(4),
    np.uint16(7),
    np.int64(-2),
    True,
    False,
    np.bool_(True),
    2.0,
    2.5,
    np.float64(3.0),
    "3",
    None,
    Fraction(4, 1),
    Decimal(3),
    np.array(3),
    [3],
    1 + 0j,
]


def _index_or_none(v):
    try:
        return operator.index(v)
    except TypeError:
        return None


@pytest.mark.parametrize("value", INT_CANDIDATES, ids=repr)
@pytest.mark.parametrize("minimum", [-5, 0, 1, 3])
def test_int_at_least_agrees_with_operator_index(value, minimum):
    # operator.index is Python's own "this is an integer" test; the layer adds two
    # rules: bools are refused, and 0-d arrays are refused (they are not scalars
    # a caller types by hand)
    idx = _index_or_none(value)
    accept = idx is not None and not isinstance(value, (bool, np.bool_, np.ndarray)) and idx >= minimum
    if accept:
        out = as_int_at_least(value, minimum, "n")
        assert type(out) is int and out == idx
    else:
        with pytest.raises(ValueError, match=rf"n must be an integer >= {minimum}, got "):
            as_int_at_least(value, minimum, "n")


def test_int_at_least_message_shows_value():
    with pytest.raises(ValueError, match=r"^max_iterations must be an integer >= 1, got 2\.5$"):
        as_int_at_least(2.5, 1, "max_iterations")
    with pytest.raises(ValueError, match=r"^window must be an integer >= 2, got True$"):
        as_int_at_least(True, 2, "window")


def test_int_rules_agree_across_helpers():
    # as_int_at_least, as_int_in_range and as_int_pair accept and refuse the same kinds
    for v in INT_CANDIDATES:

        def ok(f, *a):
            try:
                f(*a)
                return True
            except ValueError:
                return False

        big = 2**41
        at_least = ok(as_int_at_least, v, -big, "n")
        in_range = ok(_validate.as_int_in_range, v, "n", -big, big)
        pair = ok(_validate.as_int_pair, (v, v), "n", "(a, b)", -big)
        assert at_least == in_range == pair, v


# ------------------------------------------------------------------- as_vector
def test_vector_accepts_and_converts():
    out = as_vector([1, 2, 3], 3, "rotvec")
    assert out.dtype == np.float64 and out.shape == (3,)
    np.testing.assert_array_equal(out, [1.0, 2.0, 3.0])
    f32 = as_vector(np.array([0.5, -0.5], np.float32), 2, "k")
    assert f32.shape == (2,) and np.issubdtype(f32.dtype, np.floating)


@pytest.mark.parametrize(
    "value, match",
    [
        ([1.0, 2.0], r"rotvec must have shape \(3,\), got \(2,\)"),
        ([[1.0, 2.0, 3.0]], r"rotvec must have shape \(3,\), got \(1, 3\)"),
        (1.0, r"rotvec must have shape \(3,\), got \(\)"),
        ([1.0, np.nan, 0.0], r"rotvec must be finite, got 1 NaN or inf"),
        ([1.0, np.inf, -np.inf], r"rotvec must be finite, got 2 NaN or inf"),
        (["a", "b", "c"], r"rotvec must be a numeric array"),
        ([1j, 0, 0], r"rotvec must be real"),
        (None, r"rotvec must be a numeric array"),
    ],
)
def test_vector_refuses(value, match):
    with pytest.raises(ValueError, match=match):
        as_vector(value, 3, "rotvec")


# --------------------------------------------------------------------- as_bool
@pytest.mark.parametrize("value", [True, False, np.bool_(True), np.bool_(False)])
def test_bool_accepts(value):
    out = as_bool(value, "exact")
    assert type(out) is bool and out == bool(value)


@pytest.mark.parametrize("value", [0, 1, 0.0, "True", None, np.array([True]), [True]])
def test_bool_refuses(value):
    with pytest.raises(ValueError, match=r"^flag must be True or False, got "):
        as_bool(value, "flag")


# ------------------------------------------------------------------ as_camera
def test_camera_check_accepts_cameras_and_subclasses_only():
    from camcourse.camera import Camera

    params = dict(rotvec=[0, 0, 0], t=[0, 0, -10], pi=[320, 240], s=[800, 800])
    cam = Camera(**params)
    assert as_camera(cam) is cam

    class Sub(Camera):
        pass

    sub = Sub(**params)
    assert as_camera(sub, "initial") is sub

    class Camera2:  # same name, other module: refused, as isinstance would
        pass

    Camera2.__qualname__ = "Camera"
    for bad in (Camera2(), None, "camera", {"s": [1, 1]}):
        with pytest.raises(ValueError, match=r"^initial must be a camcourse\.camera\.Camera, got "):
            as_camera(bad, "initial")


# ------------------------------------------------------------------- structure
def test_validate_is_a_leaf():
    # _validate sits under every module; importing camcourse from it, even inside a
    # function, would close a cycle (camera -> _validate -> camera)
    tree = ast.parse(Path(_validate.__file__).read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            names.append("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
    assert names, "no import found: the parse went wrong"
    inside = [n for n in names if n.startswith(".") or n.split(".")[0] == "camcourse"]
    assert not inside, inside


# ------------------------------------------------------------------- exports
def test_every_helper_is_exported_and_documented():
    for name in ("as_positive_scalar", "as_int_at_least", "as_vector", "as_bool"):
        assert name in _validate.__all__
        doc = getattr(_validate, name).__doc__
        for section in ("Parameters", "Returns", "Raises", "Examples"):
            assert section in doc, (name, section)
