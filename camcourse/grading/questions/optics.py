"""Exercise 01, optics (§1.1, footnotes 2 and 4): f-number, exposure, blur, depth of field, diffraction.

Inputs are scalars in millimetres (f-numbers dimensionless), the student's
functions receive and return Python floats. The references are the
:mod:`camcourse.optics` functions, whose signatures match the exercise.
"""

from __future__ import annotations

import numpy as np

from ..compare import Case, close_message, compare_close
from ..registry import Question, WrittenQuestion, choice_question, library_reference, register_exercise

EXERCISE = "01-optics"
SHEET = register_exercise(EXERCISE, "Optics: apertures, exposure and focus")

_STOPS = (1.4, 2.0, 2.8, 4.0, 4.2, 5.6, 8.0, 11.0, 16.0, 22.0, 29.0)


def _f_number_cases(rng, hidden):
    cases = [Case((50.0, 25.0), "f = 50 mm, a = 25 mm"), Case((18.0, 18.0 / 4.2), "the notes' f/4.2 with f = 18 mm")]
    n = 8 if hidden else 2
    for f, a in zip(rng.uniform(10, 300, n), rng.uniform(1, 60, n)):
        cases.append(Case((float(f), float(a)), f"f = {f:.3g} mm, a = {a:.3g} mm"))
    return cases


SHEET.add(
    Question(
        id="f_number",
        exercise=EXERCISE,
        points=1,
        signature="f_number(focal_length, aperture_diameter) -> n",
        reference=library_reference("optics", "f_number"),
        generate=_f_number_cases,
        compare=compare_close(rtol=1e-9, atol=0.0, names=("n",)),
        lecture="01",
        hint="n = f / a: focal length over aperture DIAMETER",
    )
)


def _exposure_cases(rng, hidden):
    cases = [
        Case((4.2, 29.0), "the notes' f/4.2 -> f/29"),
        Case((8.0, 8.0), "the same f-number (ratio 1)"),
        Case((8.0, 4.0), "opening up two stops, f/8 -> f/4"),
    ]
    n = 8 if hidden else 1
    for a, b in zip(rng.choice(_STOPS, n), rng.uniform(1.0, 32.0, n)):
        cases.append(Case((float(a), float(b)), f"f/{a:g} -> f/{b:.3g}"))
    return cases


SHEET.add(
    Question(
        id="exposure_ratio",
        exercise=EXERCISE,
        points=1,
        signature="exposure_ratio(n_from, n_to) -> ratio",
        reference=library_reference("optics", "exposure_ratio"),
        generate=_exposure_cases,
        compare=compare_close(rtol=1e-9, atol=0.0, names=("ratio",)),
        hint="light gathered is proportional to the aperture AREA",
        lecture="01",
    )
)


def _coc_cases(rng, hidden):
    cases = [
        Case((50.0, 2.0, 1000.0, 1000.0), "object exactly on the focused plane (blur 0)"),
        Case((50.0, 2.0, 1000.0, 500.0), "object nearer than the focused plane"),
        Case((50.0, 2.0, 1000.0, 2000.0), "object farther than the focused plane"),
    ]
    if hidden:
        cases.append(Case((35.0, 8.0, 3000.0, 1e9), "object very far away"))
        cases.append(Case((100.0, 4.0, 150.0, 120.0), "close-up, focus at 1.5 f"))
    n = 8 if hidden else 1
    for _ in range(n):
        f = float(rng.uniform(10, 200))
        s = float(f * rng.uniform(2, 200))
        d = float(s * np.exp(rng.uniform(-1.5, 1.5)))
        nn = float(rng.choice(_STOPS))
        cases.append(Case((f, nn, s, d), f"f = {f:.3g}, n = {nn:g}, focus {s:.4g}, object {d:.4g}"))
    return cases


SHEET.add(
    Question(
        id="circle_of_confusion",
        exercise=EXERCISE,
        points=2,
        signature="circle_of_confusion(focal_length, f_number, focus_distance, object_distance) -> c",
        reference=library_reference("optics", "circle_of_confusion"),
        generate=_coc_cases,
        compare=compare_close(rtol=1e-7, atol=1e-12, names=("c",)),
        lecture="01",
    )
)


def _dof_cases(rng, hidden):
    cases = [
        Case((50.0, 4.0, 3000.0, 0.025), "f = 50, f/4, focus 3 m, c = 0.025"),
        Case((50.0, 4.0, 50000.0, 0.025), "focused beyond the hyperfocal distance (far = inf)"),
    ]
    if hidden:
        H = 50.0**2 / (8.0 * 0.03) + 50.0
        cases.append(Case((50.0, 8.0, 0.999 * H, 0.03), "focused just inside the hyperfocal distance"))
        cases.append(Case((24.0, 16.0, 1e7, 0.02), "focused (almost) at infinity"))
    n = 8 if hidden else 1
    for _ in range(n):
        f = float(rng.uniform(10, 200))
        nn = float(rng.choice(_STOPS))
        c = float(rng.uniform(0.01, 0.04))
        H = f * f / (nn * c) + f
        s = float(f + (H - f) * np.exp(rng.uniform(-5, 0.5)))
        cases.append(Case((f, nn, s, c), f"f = {f:.3g}, n = {nn:g}, focus {s:.4g}, c = {c:.3g}"))
    return cases


SHEET.add(
    Question(
        id="depth_of_field",
        exercise=EXERCISE,
        points=2,
        signature="depth_of_field(focal_length, f_number, focus_distance, coc) -> (near, far)",
        reference=library_reference("optics", "depth_of_field"),
        generate=_dof_cases,
        compare=compare_close(rtol=1e-7, atol=1e-9, names=("near", "far")),
        n_outputs=2,
        output_names=("near", "far"),
        lecture="01",
    )
)


# --- hyperfocal distance and diffraction (new in issue 12) -----------------------


def _hyperfocal_cases(rng, hidden):
    cases = [
        Case((50.0, 4.0, 0.025), "f = 50 mm, f/4, c = 0.025 mm"),
        Case((18.0, 29.0, 0.02), "the lecture's 18 mm at f/29, c = 0.02 mm"),
    ]
    for _ in range(8 if hidden else 1):
        f, n, c = float(rng.uniform(10, 300)), float(rng.choice(_STOPS)), float(rng.uniform(0.01, 0.04))
        cases.append(Case((f, n, c), f"f = {f:.3g} mm, f/{n:g}, c = {c:.3g} mm"))
    if hidden:
        cases.append(Case((400.0, 1.4, 0.01), "a long fast lens (f counts least)"))
        cases.append(Case((8.0, 22.0, 0.04), "a short lens stopped down (f counts most)"))
    return cases


def _compare_hyperfocal(expected, got, case):
    msg = close_message(expected[0], got[0], 1e-9, 0.0, "H")
    if msg and got[0].shape == () and np.isclose(got[0], expected[0] - case.args[0], rtol=1e-9):
        return msg + "; that is f^2/(n c), the table approximation: the exact thin-lens value adds f"
    return msg


SHEET.add(
    Question(
        id="hyperfocal_distance",
        exercise=EXERCISE,
        points=1,
        signature="hyperfocal_distance(focal_length, f_number, coc) -> H",
        reference=library_reference("optics", "hyperfocal_distance"),
        generate=_hyperfocal_cases,
        compare=_compare_hyperfocal,
        lecture="01",
        hint="H = f^2 / (n c) + f: do not drop the + f",
    )
)


def _airy_cases(rng, hidden):
    cases = [Case((16.0, 550e-6), "550 nm at f/16"), Case((29.0, 550e-6), "550 nm at f/29")]
    for _ in range(6 if hidden else 1):
        lam, n = float(rng.uniform(400, 700)), float(rng.choice(_STOPS))
        cases.append(Case((n, lam * 1e-6), f"{lam:.0f} nm at f/{n:g}"))
    return cases


def _compare_airy(expected, got, case):
    # 2.44 or the exact 2 j_1 / pi = 2.4393...: both are right, a factor 2 or 10^3 is not.
    msg = close_message(expected[0], got[0], 1e-3, 0.0, "the diameter")
    if msg and got[0].shape == ():
        ratio = float(got[0]) / float(expected[0])
        if np.isclose(ratio, 0.5):
            return msg + "; that is the radius (1.22 lambda n), the question asks for the diameter"
        if any(np.isclose(ratio, 10.0**e) for e in (-6, -3, 3, 6)):
            return msg + f"; off by a factor {ratio:g}: the wavelength is already in mm, keep the units"
    return msg


SHEET.add(
    Question(
        id="airy_diameter",
        exercise=EXERCISE,
        points=1,
        signature="airy_diameter(f_number, wavelength) -> diameter, wavelength and diameter in mm",
        reference=library_reference("optics", "airy_diameter"),
        generate=_airy_cases,
        compare=_compare_airy,
        lecture="01",
    )
)

SHEET.add(
    choice_question(
        "mc_diffraction",
        EXERCISE,
        1,
        answer=3,
        n_choices=5,
        lecture="01",
        hint="compare 2.44 lambda n with c at each f-number",
    )
)

SHEET.add_written(
    WrittenQuestion(
        "w_pinhole",
        EXERCISE,
        2,
        lecture="01",
        prompt="Why a pinhole camera cannot be made both sharp and bright, and what a lens changes",
    )
)
