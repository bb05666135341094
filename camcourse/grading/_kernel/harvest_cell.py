"""The cell the grader runs in a graded kernel, once per question, after the notebook.

It calls the student's function on the question's hidden inputs through the
stub's harvester (``stub/camcourse/_harvest.py``). The grader sends the code
below this docstring as a cell, with the spec line naming the question's spec
file (:func:`camcourse.grading.sandbox.harvest_cell`). It runs in the
student's namespace, so it removes the two names it makes.
"""

__camcourse_spec = "SPEC"
import camcourse._harvest as __camcourse_h  # noqa: E402

__camcourse_h.harvest(globals(), __camcourse_spec)
del __camcourse_h, __camcourse_spec
