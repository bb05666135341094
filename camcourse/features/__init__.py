"""Measuring image features (§2.2, Imaging): checkerboard corners, and why circles are worse.

§2.2 asks for the pixel coordinates ``xi_n`` of the target's features, listed in
the same order as their world coordinates ``W_n``. For a checkerboard,
:func:`find_checkerboard_corners` does this automatically. The package holds one
module per stage, each with its thresholds as named constants and their reasons:

- :mod:`.candidates` (steps 1-2). The picture is averaged down to a pyramid level of
  about 1000 pixels (:mod:`.detector`; a coarser and a finer level are fallbacks), so
  that nothing is tied to a fixed pixel scale. The level is normalised by its local
  mean and spread (spotlights, illumination ramps, gamma), smoothed, and the saddles
  of the intensity (``-det H > 0``: the intensity curves up along one diagonal and down
  along the other) are the candidates. The four cells around a corner make the
  pattern point-symmetric, so on a ring around a true corner the odd part of the
  intensity vanishes; the test takes the best of a few sub-pixel shifts of the ring,
  since a candidate at an integer peak is up to 0.7 px off.
- :mod:`.lattice` (step 3). From a seed, each corner predicts its four neighbours
  (extrapolating the last step follows perspective) and takes the nearest candidate if
  the segment between them crosses a cell edge (dark on one side, light on the
  other): this refuses two-cell steps, diagonals and steps off the board. A lattice
  larger than the board is cut to the ``cols x rows`` window with the most corners
  (refused if two windows tie); a few missing corners are predicted from a homography
  of their neighbours and kept only if they pass the corner tests. Finally every
  corner must agree with the homography of its neighbours: no corner is returned
  whose identity is not certain.
- :mod:`.refinement` (step 4), on crops of the full-resolution picture. ``"saddle"``
  (the default): at the true corner every image gradient nearby is perpendicular to
  the line joining its pixel to the corner, so the corner is the weighted
  least-squares point ``q`` with ``g_p . (q - p) = 0``. ``"lines"``: the notes' own
  method, a straight line fitted to each of the corner's two edges and the lines
  intersected. Both are capped: a corner that wants to move further than its
  estimate's uncertainty has locked onto something else.
- :mod:`.circles`: Figure 7's bias of circle centres.

For a two-plane target, detect one face at a time with ``mask`` (e.g. from
:func:`camcourse.imaging.visible_face`); each face then comes out in the order
of :func:`camcourse.targets.two_plane_target`.

Ordering rule: that of OpenCV's classic ``cv2.findChessboardCorners`` where it is
defined. (``cv2.findChessboardCornersSB`` returns the 180-degree reverse of it on
every board checked; tests/test_detector_real.py pins both facts.)

- rows hold ``cols`` corners (the longer side need not be horizontal);
- the handedness is that of OpenCV: going along a row then to the next row
  turns clockwise in the picture (the board's z axis points away from the
  camera);
- the cell enclosed by corners ``0``, ``1``, ``cols`` and ``cols + 1`` is dark,
  i.e. the dark cell of :meth:`camcourse.targets.Target.checkerboard` sits
  diagonally outside the first corner. This fixes the order completely when
  ``cols + rows`` is odd (e.g. 9 x 6), where it agrees with OpenCV;
- when the colours cannot tell (``cols + rows`` even, or a square board) the
  order is chosen among the remaining candidates so that rows are stacked
  top to bottom: the unit vector from corner 0 to the first corner of the last
  row has the largest downward component. OpenCV's rule is the same for
  boards with both counts even; for square boards OpenCV's choice is not
  documented and does differ (by a quarter turn on 2 of the 23 Learning OpenCV
  photographs).

:func:`ellipse_centre_bias` and :func:`ellipse_geometry` quantify Figure 7: a
circle's centre does not project to the centre of the ellipse that is its
image.
"""

from __future__ import annotations

from . import candidates, circles, detector, lattice, refinement  # noqa: F401  (the stages)
from .candidates import saddle_response
from .circles import EllipseGeometry, ellipse_centre_bias, ellipse_geometry
from .detector import find_checkerboard_corners
from .refinement import refine_corners

__all__ = [
    "find_checkerboard_corners",
    "saddle_response",
    "refine_corners",
    "ellipse_centre_bias",
    "ellipse_geometry",
    "EllipseGeometry",
]
