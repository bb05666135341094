"""Exercises and their grading: instant checks, the release step and the batch grader.

- :func:`check` (``checks``): public checks with specific explanations, run in
  the student's notebook.
- ``registry`` and ``questions``: every graded question with its reference,
  input generator, comparator and forbidden modules (the ``questions`` modules
  register themselves when this package is imported).
- ``compare``: how an answer is judged (output normalization and the comparators).
- ``release``: instructor sources (``### BEGIN/END SOLUTION``) to student notebooks.
- ``batch``: ``camcourse grade``, every submission in a fresh, limited kernel;
  hidden inputs from the grader, outputs compared outside the student's reach.
- ``static``: the AST check for forbidden imports and calls.

The exercises follow the notes, one notebook per part (the module docstrings
of ``questions`` list every question):

- 01 optics: §1.1 (f-number, exposure, circle of confusion, depth of field);
- 02 rotations: App. B and Table 1 (cross-product matrix, Rodrigues' formula
  and its inverse);
- 03 projection and distortion: §2, eq. (1)-(3), §2.1 and §2.3;
- 04 calibration: §2.2, eq. (4) and App. C (the linear system, its unpacking,
  the residual and Jacobian of the refinement);
- 05 sensor and colour: App. A (gamma correction, pixel noise, demosaicing).
"""

# The question modules register themselves when imported; importing them here, once,
# means the registry itself never imports them (it stays a leaf, free of cycles).
from . import questions  # noqa: F401
from .checks import CheckResult, check, run_checks

__all__ = ["check", "run_checks", "CheckResult"]
