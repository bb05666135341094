"""Exercise 02, rotations (App. B, Table 1): the cross-product matrix, Rodrigues' formula, its inverse.

The edge cases are the ones Table 1 singles out: angle 0 (``s = 0, c = 1``),
angle exactly pi (``s = 0, c = -1``, axes with zero components so that a
column of ``R + I`` vanishes), and angles just below pi, where the sign of the
axis still matters. Rotation vectors are compared as rotations (through their
matrices), so ``r`` and ``-r`` of norm pi both pass.
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, _rodrigues, compare_close, compare_rotvec
from ..registry import ROTATION_FORBIDDEN, Question, library_reference, register_exercise

EXERCISE = "02-rotations"
SHEET = register_exercise(EXERCISE, "Rotations: skew matrices and Rodrigues' formula")


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _random_rotvecs(rng, n):
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(0.05, np.pi - 0.05, size=(n, 1))


def _skew_cases(rng, hidden):
    cases = [Case((np.array([1.0, 2.0, 3.0]),), "v = (1, 2, 3)"), Case((np.zeros(3),), "v = 0")]
    n = 6 if hidden else 1
    for v in rng.normal(size=(n, 3)):
        cases.append(Case((v,), f"v = {np.round(v, 3).tolist()}"))
    return cases


SHEET.add(
    Question(
        id="skew",
        exercise=EXERCISE,
        points=1,
        signature="skew(v) -> (3, 3) array with skew(v) @ w == cross(v, w)",
        reference=library_reference("rotation", "skew"),
        generate=_skew_cases,
        compare=compare_close(rtol=1e-12, atol=1e-12, names=("skew(v)",)),
        forbidden=ROTATION_FORBIDDEN,
        lecture="04",
    )
)

_OFF_AXIS = _unit([1.0, 2.0, 3.0])


def _rodrigues_cases(rng, hidden):
    cases = [
        Case((np.zeros(3),), "r = 0 (no rotation)"),
        Case((np.array([0.0, 0.0, np.pi / 2]),), "a quarter turn about z"),
        Case((np.array([np.pi, 0.0, 0.0]),), "angle pi about x"),
    ]
    if hidden:
        cases += [
            Case((np.array([1e-9, -2e-9, 5e-10]),), "a tiny angle (2e-9 rad)"),
            Case((np.pi * _OFF_AXIS,), "angle pi about (1, 2, 3)/sqrt(14)"),
            Case(((np.pi - 1e-6) * _unit([1, -2, 2]),), "angle pi - 1e-6 about (1, -2, 2)/3"),
            Case((np.array([0.0, -np.pi, 0.0]),), "angle pi about -y"),
        ]
    for r in _random_rotvecs(rng, 8 if hidden else 2):
        cases.append(Case((r,), f"r = {np.round(r, 3).tolist()}"))
    return cases


SHEET.add(
    Question(
        id="rodrigues",
        exercise=EXERCISE,
        points=2,
        signature="rodrigues(r) -> R, r (3,) rotation vector in radians, R (3, 3)",
        reference=library_reference("rotation", "rotvec_to_matrix"),
        generate=_rodrigues_cases,
        compare=compare_close(rtol=1e-9, atol=1e-9, names=("R",)),
        forbidden=ROTATION_FORBIDDEN,
        lecture="04",
    )
)


def _inverse_cases(rng, hidden):
    rotvecs = [
        (np.zeros(3), "R = I (angle 0)"),
        (np.array([0.3, -0.2, 0.9]), "a generic rotation"),
        (np.array([np.pi, 0.0, 0.0]), "angle exactly pi about x"),
        ((np.pi - 1e-6) * _unit([1, -2, 2]), "angle pi - 1e-6 about (1, -2, 2)/3"),
    ]
    if hidden:
        rotvecs += [
            (np.array([2e-9, 1e-9, -1e-9]), "a tiny angle (2.4e-9 rad)"),
            (np.pi * _OFF_AXIS, "angle exactly pi about (1, 2, 3)/sqrt(14)"),
            (
                np.pi * _unit([0.0, 1.0, -1.0]),
                "angle exactly pi about (0, 1, -1)/sqrt(2) (first column of R + I is zero)",
            ),
            (np.array([0.0, 0.0, np.pi]), "angle exactly pi about z"),
            ((np.pi - 1e-9) * _unit([-2, 1, 0.5]), "angle pi - 1e-9 about (-2, 1, 0.5)"),
            ((np.pi - 1e-3) * _unit([0.2, 0.3, -1]), "angle pi - 1e-3"),
        ]
    for r in _random_rotvecs(rng, 8 if hidden else 1):
        rotvecs.append((r, f"R of r = {np.round(r, 3).tolist()}"))
    return [Case((_rodrigues(r),), label) for r, label in rotvecs]


SHEET.add(
    Question(
        id="rotvec_from_matrix",
        exercise=EXERCISE,
        points=3,
        signature="rotvec_from_matrix(R) -> r, R (3, 3) rotation matrix, r (3,) with |r| <= pi",
        reference=library_reference("rotation", "matrix_to_rotvec"),
        generate=_inverse_cases,
        compare=compare_rotvec(atol=1e-6),
        forbidden=ROTATION_FORBIDDEN,
        lecture="04",
    )
)
