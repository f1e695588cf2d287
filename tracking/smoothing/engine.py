r"""Vectorised nonlinear least squares on GTSAM's sparse linear algebra.

What is estimated: a flat set of vector variables (6-D track states
``[e, n, u, ve, vn, vu]`` in ENU m and m/s, 1-D sensor azimuth biases in
radians, 3-D sensor position offsets or static emitter points in ENU m).
What constrains them: *linear* whitened blocks (motion factors and priors,
exact) and *measurement groups*: many detections of one measurement model of
:mod:`droneshield.tracking.measurements`, each tied to one variable, with a
robust kernel.

Why not ``gtsam.LevenbergMarquardtOptimizer`` over ``CustomFactor`` s: a
Python factor called back from inside GTSAM's optimisers costs about 0.3 ms
per call (measured, gtsam 4.3), 30x more than linearising the same graph
ourselves, which would put a 36,000-state track far beyond its 30 s budget.
So each iteration linearises every measurement group in one vectorised call
of the model's ``h`` / ``jacobian`` (the tracker's own code path), builds a
``gtsam.GaussianFactorGraph`` of whitened ``JacobianFactor`` s, and lets GTSAM
eliminate it (multifrontal, COLAMD ordering); the Levenberg–Marquardt loop
(Marquardt diagonal damping, iteration and wall-clock limits) is ours, and
the marginal covariances come from the QR Bayes tree of the final
linearisation (``GaussianBayesTree.marginalCovariance``). The :mod:`factors` module builds the same factors as GTSAM
``CustomFactor`` s for the incremental smoother; tests check both agree.

Robust kernels act on the whitened residual norm :math:`e` of each
detection, as GTSAM's ``noiseModel.Robust`` does (iteratively reweighted:
the row is scaled by :math:`\sqrt{w(e)}`):

.. math::
    \text{Huber: } \rho(e) = \begin{cases} e^2/2 & e \le k \\ k e - k^2/2 & e > k \end{cases},\ w = \min(1, k/e);
    \qquad \text{Cauchy: } \rho(e) = \tfrac{k^2}{2}\log(1 + e^2/k^2),\ w = \frac{1}{1 + e^2/k^2}
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np

__all__ = [
    "BIAS_CAPABLE",
    "KERNELS",
    "LeastSquaresProblem",
    "SolveResult",
    "default_threshold",
    "robust_loss",
    "robust_weight",
]

#: tuning constants of the 1-D kernels (95% efficiency at the Gaussian)
KERNELS = {"none": None, "huber": 1.345, "cauchy": 2.3849}


@functools.lru_cache(maxsize=64)
def default_threshold(kernel: str, dim: int = 1) -> float | None:
    """Kernel threshold on the whitened norm of a ``dim``-D residual.

    The 1-D constants above applied to the norm of a 2-D or 3-D residual would
    down-weight 40% of perfectly good detections (the norm is chi-distributed);
    so the threshold is scaled to the same tail probability:
    ``k_d = k_1 * sqrt(chi2.ppf(0.95, d)) / 1.96`` (for d = 1 it is ``k_1``).
    """
    from scipy.stats import chi2

    if kernel == "none":
        return None
    if kernel not in KERNELS:
        raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")
    return KERNELS[kernel] * float(np.sqrt(chi2.ppf(0.95, int(dim)))) / float(np.sqrt(chi2.ppf(0.95, 1)))

#: models whose component 0 is a compass azimuth (so an azimuth bias adds to it)
BIAS_CAPABLE = (
    "AzimuthModel",
    "AzElModel",
    "AzElRangeModel",
    "AzRangeModel",
    "AcousticAzimuthModel",
    "AcousticAzElModel",
)


_UNIT = {}


def _unit(d: int):
    """Cached unit noise model of dimension ``d`` (rows are already whitened)."""
    m = _UNIT.get(d)
    if m is None:
        m = _UNIT[d] = gtsam.noiseModel.Unit.Create(d)
    return m


def robust_weight(e: np.ndarray, kernel: str, k: float | None = None, dim: int = 1) -> np.ndarray:
    """IRLS weight of whitened residual norms ``e`` (dimensionless) of ``dim``-D residuals."""
    e = np.abs(np.asarray(e, dtype=float))
    if kernel == "none":
        return np.ones_like(e)
    k = default_threshold(kernel, dim) if k is None else float(k)
    if kernel == "huber":
        return np.where(e <= k, 1.0, k / np.maximum(e, 1e-300))
    if kernel == "cauchy":
        return 1.0 / (1.0 + (e / k) ** 2)
    raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")


def robust_loss(e: np.ndarray, kernel: str, k: float | None = None, dim: int = 1) -> np.ndarray:
    """Robust cost rho(e) of whitened residual norms of ``dim``-D residuals (the Gaussian cost is e^2/2)."""
    e = np.abs(np.asarray(e, dtype=float))
    if kernel == "none":
        return 0.5 * e * e
    k = default_threshold(kernel, dim) if k is None else float(k)
    if kernel == "huber":
        return np.where(e <= k, 0.5 * e * e, k * e - 0.5 * k * k)
    if kernel == "cauchy":
        return 0.5 * k * k * np.log1p((e / k) ** 2)
    raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")


@dataclass
class _Linear:
    """Whitened linear residual ``A_a x_a + A_b x_b - b`` per row (m rows of r)."""

    va: np.ndarray  # (m,) variable index
    Aa: np.ndarray  # (m, r, da)
    vb: np.ndarray | None
    Ab: np.ndarray | None
    b: np.ndarray  # (m, r)


@dataclass
class _Group:
    """Detections of one measurement model; row i observes variable ``var[i]``."""

    model: Any
    z: np.ndarray  # (n, dim)
    var: np.ndarray  # (n,) state (6-D) or point (3-D) variable
    point: bool  # the variable is a static 3-D point (velocity zero)
    kernel: str
    k: float | None
    bias_var: np.ndarray | None = None  # (n,) 1-D azimuth bias variable, or None
    offset_var: np.ndarray | None = None  # (n,) 3-D sensor position offset variable, or None
    inv_sigma: np.ndarray = field(default=None)  # (n, dim)
    tag: Any = None


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :meth:`LeastSquaresProblem.solve`.

    ``x``: the flat solution (read per variable with :meth:`LeastSquaresProblem.value`);
    ``cost`` the final robust cost (sum of rho); ``iterations``; ``converged``;
    ``stop``: why it stopped (``"converged"``, ``"max_iterations"``,
    ``"time_limit"``, ``"no_progress"``); ``elapsed_s``.
    """

    x: np.ndarray
    cost: float
    initial_cost: float
    iterations: int
    converged: bool
    stop: str
    elapsed_s: float


class LeastSquaresProblem:
    """A sparse robust least-squares problem over vector variables (see module doc).

    Variables are numbered 0, 1, ... in the order added; that number is also
    their GTSAM key.
    """

    def __init__(self):
        self._dims: list[int] = []
        self._x0: list[np.ndarray] = []
        self._linear: list[_Linear] = []
        self._groups: list[_Group] = []
        self._last_graph = None

    # ------------------------------------------------------------ building
    def add_variables(self, initial: np.ndarray) -> np.ndarray:
        """Add ``len(initial)`` variables of dimension ``initial.shape[1]``; returns their indices."""
        x = np.atleast_2d(np.asarray(initial, dtype=float))
        if not np.all(np.isfinite(x)):
            raise ValueError("initial values must be finite")
        start = len(self._dims)
        self._dims.extend([x.shape[1]] * x.shape[0])
        self._x0.extend(list(x))
        return np.arange(start, start + x.shape[0])

    @property
    def n_variables(self) -> int:
        return len(self._dims)

    def dim(self, var: int) -> int:
        return self._dims[var]

    def add_linear(self, va, Aa, b, vb=None, Ab=None) -> None:
        """Whitened linear rows ``A_a x[va] + A_b x[vb] - b`` (each row block ~ N(0, I))."""
        va = np.atleast_1d(np.asarray(va, dtype=np.int64))
        Aa = np.asarray(Aa, dtype=float).reshape(len(va), -1, self._dims[int(va[0])])
        b = np.asarray(b, dtype=float).reshape(len(va), Aa.shape[1])
        if vb is not None:
            vb = np.atleast_1d(np.asarray(vb, dtype=np.int64))
            Ab = np.asarray(Ab, dtype=float).reshape(len(vb), Aa.shape[1], self._dims[int(vb[0])])
        self._linear.append(_Linear(va, Aa, vb, Ab, b))

    def add_prior(self, var, mean, cov) -> None:
        """Gaussian prior ``x[var] ~ N(mean, cov)`` on one or many variables (rows)."""
        var = np.atleast_1d(np.asarray(var, dtype=np.int64))
        d = self._dims[int(var[0])]
        mean = np.asarray(mean, dtype=float).reshape(len(var), d)
        cov = np.broadcast_to(np.asarray(cov, dtype=float), (len(var), d, d))
        W = np.linalg.inv(np.linalg.cholesky(cov))  # W cov W^T = I
        self.add_linear(var, W, np.einsum("nij,nj->ni", W, mean))

    def add_measurements(
        self,
        model,
        z,
        var,
        kernel: str = "huber",
        k: float | None = None,
        point: bool = False,
        bias_var=None,
        offset_var=None,
        tag: Any = None,
    ) -> None:
        """Rows of ``model`` (one per detection) observing variables ``var``.

        ``z`` (n, dim) in the model's units (radians, m, px); ``point``: the
        variables are static 3-D ENU points; ``bias_var``: 1-D variables added
        to the azimuth (component 0), i.e. measured az = true az + bias;
        ``offset_var``: 3-D sensor position offsets (the sensor is at its
        nominal position plus the offset).
        """
        z = np.atleast_2d(np.asarray(z, dtype=float))
        var = np.atleast_1d(np.asarray(var, dtype=np.int64))
        if kernel not in KERNELS:
            raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")
        if bias_var is not None:
            if type(model).__name__ not in BIAS_CAPABLE:
                raise ValueError(f"{type(model).__name__} has no azimuth component for a bias")
            bias_var = np.broadcast_to(np.asarray(bias_var, dtype=np.int64), var.shape).copy()
        if offset_var is not None:
            if type(model).__name__ == "PositionModel":
                raise ValueError("PositionModel does not depend on a sensor position")
            offset_var = np.broadcast_to(np.asarray(offset_var, dtype=np.int64), var.shape).copy()
        R = np.broadcast_to(model.R(), (len(var), model.dim, model.dim))
        sig = np.sqrt(np.einsum("nii->ni", R))
        self._groups.append(_Group(model, z, var, point, kernel, k, bias_var, offset_var, 1.0 / sig, tag))

    # ------------------------------------------------------------ evaluation
    def _layout(self):
        dims = np.asarray(self._dims, dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(dims)[:-1]])
        return dims, offsets

    def flat_initial(self) -> np.ndarray:
        return np.concatenate(self._x0) if self._x0 else np.zeros(0)

    def value(self, x: np.ndarray, var) -> np.ndarray:
        """Rows of the solution ``x`` for variable indices ``var`` (all of one dimension)."""
        var = np.atleast_1d(np.asarray(var, dtype=np.int64))
        dims, offsets = self._layout()
        d = int(dims[var[0]])
        return x[offsets[var][:, None] + np.arange(d)[None, :]]

    def _group_eval(self, g: _Group, x: np.ndarray, jac: bool):
        """Whitened residuals (n, dim), robust weights (n,), and whitened Jacobian blocks."""
        X = self.value(x, g.var)
        if g.point:
            X = np.concatenate([X, np.zeros_like(X)], axis=1)
        if g.offset_var is not None:
            off = self.value(x, g.offset_var)
            X = X.copy()
            X[:, :3] -= off  # h depends on p - s only: moving s by o is moving p by -o
        zhat = np.array(g.model.h(X), dtype=float)
        if g.bias_var is not None:
            zhat[:, 0] += self.value(x, g.bias_var)[:, 0]
        r = g.model.residual(g.z, zhat) * g.inv_sigma  # whitened z - h
        e = np.linalg.norm(r, axis=1)
        w = robust_weight(e, g.kernel, g.k, g.model.dim)
        if not jac:
            return r, e, w, None
        J = np.asarray(g.model.jacobian(X), dtype=float) * g.inv_sigma[:, :, None]
        blocks = {"x": J[:, :, :3] if g.point else J}
        if g.offset_var is not None:
            blocks["offset"] = -J[:, :, :3]
        if g.bias_var is not None:
            Jb = np.zeros((len(g.var), g.model.dim, 1))
            Jb[:, 0, 0] = g.inv_sigma[:, 0]
            blocks["bias"] = Jb
        return r, e, w, blocks

    def cost(self, x: np.ndarray) -> float:
        """Total cost: 1/2 |linear rows|^2 + sum rho(e) of every detection."""
        c = 0.0
        for lin in self._linear:
            res = np.einsum("nij,nj->ni", lin.Aa, self.value(x, lin.va)) - lin.b
            if lin.vb is not None:
                res += np.einsum("nij,nj->ni", lin.Ab, self.value(x, lin.vb))
            c += 0.5 * float(np.sum(res * res))
        for g in self._groups:
            _, e, _, _ = self._group_eval(g, x, jac=False)
            c += float(np.sum(robust_loss(e, g.kernel, g.k, g.model.dim)))
        return c

    def group_residuals(self, x: np.ndarray):
        """Per group: (tag, whitened residual norms (n,), weights (n,)) at ``x``."""
        out = []
        for g in self._groups:
            _, e, w, _ = self._group_eval(g, x, jac=False)
            out.append((g.tag, e, w))
        return out

    def linearise(self, x: np.ndarray) -> gtsam.GaussianFactorGraph:
        """The whitened, robust-reweighted Gauss–Newton system at ``x`` (solves for the step)."""
        return self._linearise(x)[0]

    def _linearise(self, x: np.ndarray):
        """(GaussianFactorGraph, diagonal of its Hessian as a flat array) at ``x``."""
        dims, offsets = self._layout()
        hdiag = np.zeros(int(np.sum(dims)))

        def acc(var, A):
            cols = offsets[var][:, None] + np.arange(A.shape[2])[None, :]
            np.add.at(hdiag, cols.ravel(), np.einsum("nij,nij->nj", A, A).ravel())

        gfg = gtsam.GaussianFactorGraph()
        push, JF, unit = gfg.push_back, gtsam.JacobianFactor, _unit
        for lin in self._linear:
            res = np.einsum("nij,nj->ni", lin.Aa, self.value(x, lin.va)) - lin.b
            if lin.vb is not None:
                res += np.einsum("nij,nj->ni", lin.Ab, self.value(x, lin.vb))
            rhs = -res
            Aa = np.ascontiguousarray(lin.Aa)
            acc(lin.va, Aa)
            if lin.vb is not None:
                acc(lin.vb, lin.Ab)
            if lin.vb is None:
                for i in range(len(lin.va)):
                    push(JF(int(lin.va[i]), Aa[i], rhs[i], unit(Aa.shape[1])))
            else:
                Ab = np.ascontiguousarray(lin.Ab)
                for i in range(len(lin.va)):
                    push(JF(int(lin.va[i]), Aa[i], int(lin.vb[i]), Ab[i], rhs[i], unit(Aa.shape[1])))
        for g in self._groups:
            r, _e, w, blocks = self._group_eval(g, x, jac=True)
            sw = np.sqrt(w)
            rhs = r * sw[:, None]
            um = _unit(g.model.dim)
            Jx = np.ascontiguousarray(blocks["x"] * sw[:, None, None])
            acc(g.var, Jx)
            extra = []
            if "bias" in blocks:
                extra.append((g.bias_var, np.ascontiguousarray(blocks["bias"] * sw[:, None, None])))
            if "offset" in blocks:
                extra.append((g.offset_var, np.ascontiguousarray(blocks["offset"] * sw[:, None, None])))
            if not extra:
                for i in range(len(g.var)):
                    push(JF(int(g.var[i]), Jx[i], rhs[i], um))
            elif len(extra) == 1:
                v2, A2 = extra[0]
                for i in range(len(g.var)):
                    push(JF(int(g.var[i]), Jx[i], int(v2[i]), A2[i], rhs[i], um))
            else:
                (v2, A2), (v3, A3) = extra
                for i in range(len(g.var)):
                    push(JF(int(g.var[i]), Jx[i], int(v2[i]), A2[i], int(v3[i]), A3[i], rhs[i], um))
            for v2, A2 in extra:
                acc(v2, A2)
        return gfg, hdiag

    # ------------------------------------------------------------ solving
    def _step(self, lin, dims, offsets, lam: float, ordering):
        gfg, hdiag = lin
        damped = gfg.clone() if lam > 0 else gfg
        if lam > 0:
            # Marquardt: damp each component in proportion to its own curvature
            sd = np.sqrt(lam * np.maximum(hdiag, 1e-9))
            for v in range(len(dims)):
                d = int(dims[v])
                damped.push_back(gtsam.JacobianFactor(v, np.diag(sd[offsets[v] : offsets[v] + d]), np.zeros(d), _unit(d)))
        # QR on the whitened rows: Cholesky on the normal equations squares a condition
        # number that short time steps (stiff motion rows) already make large
        sol = (damped.optimize(ordering, gtsam.EliminateQR) if ordering is not None
               else damped.optimize(gtsam.EliminateQR))
        delta = np.empty(int(np.sum(dims)))
        for v in range(len(dims)):
            delta[offsets[v] : offsets[v] + dims[v]] = sol.at(v)
        return delta

    def solve(
        self,
        x0: np.ndarray | None = None,
        max_iterations: int = 30,
        time_limit_s: float = 30.0,
        rel_tol: float = 1e-6,
        lambda0: float = 0.0,
        ordering: gtsam.Ordering | None = None,
    ) -> SolveResult:
        """Levenberg–Marquardt from ``x0`` (default: the initial values).

        ``lambda0 = 0`` starts with undamped Gauss–Newton steps (cheapest:
        no damping factors) and adds Marquardt damping only after a step fails.

        Stops at ``max_iterations`` accepted-or-rejected steps, after
        ``time_limit_s`` of wall clock, or when the relative cost decrease of
        an accepted step is below ``rel_tol``. A linear system GTSAM finds
        indeterminate is retried with more damping; the best point so far is
        always returned (never raises for numerical trouble).
        """
        start = time.perf_counter()
        dims, offsets = self._layout()
        x = self.flat_initial() if x0 is None else np.array(x0, dtype=float)
        cost = self.cost(x)
        initial_cost = cost
        lam = lambda0
        stop, it = "max_iterations", 0
        converged = False
        gfg = None
        while it < max_iterations:
            if time.perf_counter() - start > time_limit_s:
                stop = "time_limit"
                break
            if gfg is None:
                gfg = self._linearise(x)
            it += 1
            try:
                delta = self._step(gfg, dims, offsets, lam, ordering)
            except RuntimeError:
                lam = max(lam * 10.0, 1e-5)
                if lam > 1e10:
                    stop = "no_progress"
                    break
                continue
            x_new = x + delta
            new_cost = self.cost(x_new) if np.all(np.isfinite(x_new)) else np.inf
            if new_cost <= cost:
                decrease = (cost - new_cost) / max(cost, 1e-300)
                x, cost = x_new, new_cost
                gfg = None
                lam = lam / 10.0 if lam > 1e-7 else 0.0  # back to Gauss–Newton when it works
                if decrease < rel_tol:
                    converged, stop = True, "converged"
                    break
            else:
                lam = max(lam * 10.0, 1e-5)
                if lam > 1e10:
                    converged, stop = True, "converged"  # no step lowers the cost: a minimum to precision
                    break
        self._last_graph = None
        return SolveResult(x, cost, initial_cost, it, converged, stop, time.perf_counter() - start)

    def marginals(self, x: np.ndarray, variables) -> np.ndarray:
        """Marginal covariances (len(variables), d, d) at ``x`` from the undamped linearisation.

        Raises ValueError when the system is indeterminate (unobservable variables).
        """
        gfg = self.linearise(x)
        try:
            m = gfg.eliminateMultifrontal(function=gtsam.EliminateQR)
        except RuntimeError as exc:
            raise ValueError(f"indeterminate system: some variables are unobservable ({str(exc).strip().splitlines()[0]})")
        variables = [int(v) for v in np.atleast_1d(variables)]
        d = self._dims[variables[0]] if variables else 0
        out = np.empty((len(variables), d, d))
        try:
            for i, v in enumerate(variables):
                out[i] = m.marginalCovariance(v)
        except RuntimeError as exc:  # GTSAM's IndeterminateLinearSystemException, raised while back-substituting
            raise ValueError(f"indeterminate system: some variables are unobservable ({str(exc).strip().splitlines()[0]})")
        return out

    def state_information(self, x: np.ndarray, variables) -> np.ndarray:
        """Measurement information ``sum J^T W J`` (len(variables), d, d) on each of ``variables`` at ``x``.

        Whitened, robust-reweighted Jacobians of every measurement group on a
        state variable (the same rows :meth:`linearise` builds); groups with a
        bias or offset variable, or on static points, are not included.
        """
        variables = np.atleast_1d(np.asarray(variables, dtype=np.int64))
        d = self._dims[int(variables[0])] if len(variables) else 0
        pos = {int(v): i for i, v in enumerate(variables)}
        out = np.zeros((len(variables), d, d))
        for g in self._groups:
            if g.point or g.bias_var is not None or g.offset_var is not None:
                continue
            _r, _e, w, blocks = self._group_eval(g, x, jac=True)
            J = blocks["x"] * np.sqrt(w)[:, None, None]
            idx = np.array([pos.get(int(v), -1) for v in g.var])
            ok = idx >= 0
            np.add.at(out, idx[ok], np.einsum("nri,nrj->nij", J[ok], J[ok]))
        return out

