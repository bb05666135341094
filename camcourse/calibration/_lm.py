"""The sparse Levenberg-Marquardt solver behind §2.2's minimization of eq. (4).

:func:`_levenberg_marquardt` minimizes a sum of squared residuals given a
function that returns the residuals, the normal matrix ``J^T J`` and the
gradient ``J^T e``. The normal matrix is an object with a small interface
(``diag``, ``matvec``, ``solve_damped``), so that one view's dense 12 x 12
matrix (:class:`_DenseNormal`) and a multi-view problem's block-arrow matrix
(:class:`_ArrowNormal`, solved by a Schur complement) share one iteration.

Why not ``scipy.optimize.least_squares``
----------------------------------------
scipy's ``method="lm"`` (MINPACK) reaches the same optimum (the tests
``test_calibrate*_reaches_the_optimum_of_scipy_least_squares_lm`` check it), so
the reason is cost, and it is measured by ``benchmarks/bench_calibration.py``,
which runs both from the same start with the same analytic Jacobian and the
same tolerances (MINPACK with its own column scaling, ``x_scale="jac"``):

=====================================  ==========  ===================  =====
problem                                camcourse   least_squares "lm"   ratio
=====================================  ==========  ===================  =====
1 view, 432 points (12 parameters)     13.1 ms     19.1 ms              0.69
20 views x 156 corners (126 params)    79 ms       1365 ms              0.06
=====================================  ==========  ===================  =====

(2026-12-18, the project's shared 2-core machine at ``nice 15`` with a load
average near 8; a run under heavier load gave 27.3 against 39.0 ms and 133
against 2380 ms, the same ratios. Issue 14 had measured 7.1 against 9.1 ms
and 104 ms against about 1 s. Both solvers reach the same rms to 12 digits
and parameters within 3e-7 standard deviations of each other.)

For one view the gain is modest: MINPACK factorizes the 864 x 12 Jacobian by
QR at every iteration, camcourse solves a 12 x 12 system with ``J^T J`` it
has formed once per accepted step, and it evaluates the Jacobian together
with the trial residual (most steps are accepted). For many views the gain is
structural: ``least_squares`` sees a dense 6240 x 126 Jacobian (its sparse
``trf`` variant drops MINPACK's damping for a trust region and an iterative
solver), while each view's extrinsics here meet only the shared intrinsics,
so ``J^T J`` is block-arrow and the Schur complement of :class:`_ArrowNormal`
reduces every step to twenty 6 x 6 inversions and one 6 x 6 solve. The solver
also knows the model's domain (a point behind the camera, a scale ``s <= 0``:
``evaluate`` returns None and the step is rejected), which ``least_squares``
cannot be told, and tells a stall on that boundary from a minimum.

References
----------
.. [1] K. Madsen, H. B. Nielsen, O. Tingleff, "Methods for non-linear least
   squares problems", 2nd ed., IMM, DTU, 2004 (the damping update used here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# An rms reprojection error this small (pixels) is an exact fit up to rounding.
_RMS_FLOOR = 1e-10


class _DenseNormal:
    """Normal matrix ``A = J^T J`` stored densely (one view: 12 x 12)."""

    def __init__(self, A):
        self.A = A

    def diag(self):
        return np.diag(self.A).copy()

    def matvec(self, x):
        return self.A @ x

    def solve_damped(self, lam, d, rhs):
        """Solve ``(A + lam diag(d)) x = rhs`` in the variables scaled by ``sqrt(d)``."""
        q = np.sqrt(d)
        As = self.A / q[:, None] / q[None, :]
        As[np.diag_indices_from(As)] += lam
        return np.linalg.solve(As, rhs / q) / q

    def inverse(self):
        """``A^-1`` (computed in scaled variables), or None if singular."""
        q = np.sqrt(np.clip(np.diag(self.A), np.finfo(float).tiny, None))
        try:
            return np.linalg.inv(self.A / q[:, None] / q[None, :]) / q[:, None] / q[None, :]
        except np.linalg.LinAlgError:
            return None


class _ArrowNormal:
    """Block-arrow normal matrix of a multi-view problem.

    ``A = [[U, C_1 ... C_V], [C_1^T, E_1, 0 ...], ..., [C_V^T, 0, ..., E_V]]``
    with ``U`` (ni, ni) for the shared intrinsics, ``C_v`` (ni, 6) and
    ``E_v`` (6, 6) for view ``v``: the views' extrinsics never appear
    together in a residual. A damped system is solved by eliminating the
    extrinsics (Schur complement): ``(U - sum C_v E_v^-1 C_v^T) x_i =
    r_i - sum C_v E_v^-1 r_v``, then ``x_v = E_v^-1 (r_v - C_v^T x_i)``,
    so only 6 x 6 and ni x ni systems are ever factorized.
    """

    def __init__(self, U, C, E):
        self.U, self.C, self.E = U, C, E
        self.ni, self.V = U.shape[0], E.shape[0]

    def diag(self):
        return np.concatenate([np.diag(self.U), np.diagonal(self.E, axis1=1, axis2=2).ravel()])

    def matvec(self, x):
        xi, xv = x[: self.ni], x[self.ni :].reshape(self.V, 6)
        yi = self.U @ xi + np.einsum("vij,vj->i", self.C, xv)
        yv = np.einsum("vij,i->vj", self.C, xi) + np.einsum("vij,vj->vi", self.E, xv)
        return np.concatenate([yi, yv.ravel()])

    def _schur(self, U, C, E, ri, rv):
        Einv = np.linalg.inv(E)
        CE = C @ Einv  # (V, ni, 6)
        S = U - np.einsum("vij,vkj->ik", CE, C)
        xi = np.linalg.solve(S, ri - np.einsum("vij,vj->i", CE, rv))
        xv = np.einsum("vij,vj->vi", Einv, rv - np.einsum("vij,i->vj", C, xi))
        return xi, xv, S

    def solve_damped(self, lam, d, rhs):
        q = np.sqrt(d)
        qi, qv = q[: self.ni], q[self.ni :].reshape(self.V, 6)
        U = self.U / qi[:, None] / qi[None, :]
        U[np.diag_indices_from(U)] += lam
        C = self.C / qi[None, :, None] / qv[:, None, :]
        E = self.E / qv[:, :, None] / qv[:, None, :]
        E = E + lam * np.eye(6)
        r = rhs / q
        xi, xv, _ = self._schur(U, C, E, r[: self.ni], r[self.ni :].reshape(self.V, 6))
        return np.concatenate([xi, xv.ravel()]) / q

    def intrinsic_inverse(self):
        """The (ni, ni) intrinsic block of ``A^-1``: the inverse Schur complement."""
        q = np.sqrt(np.clip(self.diag(), np.finfo(float).tiny, None))
        qi, qv = q[: self.ni], q[self.ni :].reshape(self.V, 6)
        U = self.U / qi[:, None] / qi[None, :]
        C = self.C / qi[None, :, None] / qv[:, None, :]
        E = self.E / qv[:, :, None] / qv[:, None, :]
        try:
            Einv = np.linalg.inv(E)
            S = U - np.einsum("vij,vjk,vlk->il", C, Einv, C)
            return np.linalg.inv(S) / qi[:, None] / qi[None, :]
        except np.linalg.LinAlgError:
            return None


# Largest cosine between the residual and a Jacobian column at which a stop on
# the step-size test still counts as a minimum: at the minima of the lectures'
# problems it is about 1e-8, at a stall on the constraint s > 0 it is 1e-2 to 0.3.
_STALL_COSINE = 1e-4


def _step_stop(A, g, F, xtol, floor):
    """(converged, message) for a stop on the step-size test: a minimum only if the gradient vanishes."""
    if F <= floor:
        return True, "exact fit (rms below 1e-10 px)"
    d = A.diag()
    d[d <= 0] = 1.0
    cosine = float(np.max(np.abs(g / np.sqrt(d)))) / np.sqrt(F) if F > 0 else 0.0
    if cosine <= _STALL_COSINE:
        return True, f"relative step below xtol={xtol:g}"
    # The damping shrank the step to nothing while e(p) still slopes: the
    # downhill direction leaves the model's domain (s_j -> 0, a point behind
    # the camera) or is too ill-conditioned to follow.  Not a minimum.
    return False, (
        f"stalled: step below xtol={xtol:g} while the gradient is not small (largest "
        f"residual-Jacobian cosine {cosine:.2g}), e.g. on the constraint s > 0"
    )


@dataclass(frozen=True)
class LMResult:
    """Where :func:`_levenberg_marquardt` stopped.

    Attributes
    ----------
    p : ndarray
        The parameters.
    e : ndarray
        The residuals at ``p``.
    A : _DenseNormal or _ArrowNormal
        The normal matrix ``J^T J`` at ``p``.
    history : ndarray
        ``|e|^2 / n_points`` at the start and after each accepted step.
    iterations : int
        Linear solves taken.
    converged : bool
        Whether a convergence test was met.
    message : str
        Which test stopped the iteration.
    """

    p: np.ndarray
    e: np.ndarray
    A: object
    history: np.ndarray
    iterations: int
    converged: bool
    message: str


def _levenberg_marquardt(evaluate, p0, n_points, max_iterations, ftol, xtol, gtol):
    """Minimize |e(p)|^2 by Levenberg-Marquardt with Marquardt's diagonal scaling.

    ``evaluate(p, jac)`` returns ``e`` (jac False) or ``(e, A, g)`` with
    ``A`` the normal matrix ``J^T J`` (a :class:`_DenseNormal` or
    :class:`_ArrowNormal`) and ``g = J^T e`` (jac True), or None where the
    model is undefined (a point behind the camera, a negative scale): such
    a step is rejected. Returns an :class:`LMResult`.

    Each iteration solves ``(A + lam diag(A)) delta = -g`` (in the scaled
    variables ``z = sqrt(diag A) delta``, which makes the step independent
    of the units of each parameter), and compares the actual decrease of
    the cost with the decrease predicted by the linear model; the ratio rho
    drives the damping ``lam`` (Nielsen's rule [3]_: shrink smoothly after a
    good step, double-and-double after a bad one).

    Stops, converged, when: the fit is exact (rms < 1e-10 px); the scaled
    gradient is below ``gtol`` (cosine between the residual and each Jacobian
    column, MINPACK's test); both the actual and the predicted relative
    decrease are below ``ftol``; or the scaled step is below ``xtol``
    relative to the scaled parameters *and* the gradient is small (largest
    cosine below ``_STALL_COSINE``).  A tiny step with a gradient that is not
    small is a stall (typically on the constraint ``s > 0``), reported as not
    converged.
    """
    p = np.array(p0, dtype=float)
    e, A, g = evaluate(p, True)
    F = float(e @ e)
    history = [F / n_points]
    # Small initial damping: the scaled normal matrix has unit diagonal, and
    # from the linear initialization the problem is nearly Gauss-Newton.
    lam, nu = 1e-6, 2.0
    iterations = 0
    message = f"reached max_iterations={max_iterations} without meeting a convergence test"
    converged = False
    floor = n_points * _RMS_FLOOR**2
    while True:
        if F <= floor:
            converged, message = True, "exact fit (rms below 1e-10 px)"
            break
        d = A.diag()
        d[d <= 0] = 1.0  # a parameter with no influence: leave its scale alone
        dsq = np.sqrt(d)
        if np.max(np.abs(g / dsq)) <= gtol * np.sqrt(F):
            converged, message = True, f"scaled gradient below gtol={gtol:g}"
            break
        if iterations >= max_iterations:
            break
        iterations += 1
        try:
            delta = A.solve_damped(lam, d, -g)
        except np.linalg.LinAlgError:
            lam *= nu
            nu *= 2
            continue
        pred = -(2.0 * (delta @ g) + delta @ A.matvec(delta))
        small_step = np.linalg.norm(dsq * delta) <= xtol * (np.linalg.norm(dsq * p) + xtol)
        p_new = p + delta
        # The Jacobian is evaluated with the trial residual: most steps are
        # accepted, and then it is needed anyway.
        trial = evaluate(p_new, True)
        F_new = np.inf if trial is None else float(trial[0] @ trial[0])
        rho = (F - F_new) / pred if pred > 0 else -1.0
        if rho > 0:
            actual = F - F_new
            F_old = F
            p, F = p_new, F_new
            e, A, g = trial
            history.append(F / n_points)
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if actual <= ftol * F_old and pred <= ftol * F_old:
                converged, message = True, f"relative cost decrease below ftol={ftol:g}"
                break
            if small_step:
                converged, message = _step_stop(A, g, F, xtol, floor)
                break
        else:
            if small_step:
                converged, message = _step_stop(A, g, F, xtol, floor)
                break
            lam *= nu
            nu *= 2.0
    return LMResult(p, e, A, np.array(history), iterations, converged, message)
