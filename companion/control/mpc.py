"""``mpc``: the thesis altitude MPC (Table 4.2 + B.2), solved with OSQP, warm-started.

Model (B.2): the double integrator ``z'' = U/m - g`` discretised with a zero-order hold at
``dt = 0.01`` s; state ``x = [alt, vz]``, input deviation ``w = U - m g`` (B.1 passes the
hover thrust ``us = 9.8`` as the steady input). Cost, eq. 4.21 with x_0 fixed:

    sum_{k=1}^{N-1} (x_k - r_k)' Q (x_k - r_k) + (x_N - r_N)' P (x_N - r_N) + sum_{k=0}^{N-1} R w_k^2

``N = 50``, ``Q = diag(100, 0.01)``, ``R = 0.01``, ``P = 500 I``; constraints
``thrust_min <= U_k <= thrust_max`` (0..100 N, VehicleParams) and ``|U_k - U_{k-1}| <= 3`` N with
``U_{-1}`` the thrust applied last cycle (B.1 starts from ``u_ = 9.8``). The reference ``r_k`` is
the plan's profile over the horizon (``plan.s/plan.alt`` mapped to time with the current forward
speed; its slope times the speed is the climb reference) when the plan has one, else constant
``[alt_ref, climb_ref]``.

Condensed QP in the N inputs: ``X = Phi x0 + Gamma W``; the Hessian and the constraint matrix are
fixed, so the OSQP problem is built once and each cycle only ``q``, ``l``, ``u`` change (warm
start from the previous solution). The first move is projected onto the thrust and slew limits
so that the tolerance of the iterative solver never shows up as a violated limit. When the
unconstrained optimum ``-H^-1 q`` already satisfies every limit (most cycles) it is the solution
and OSQP is skipped (``unconstrained_first``).

Deviations: B.2's state bounds (``0 <= alt <= 50``, ``|vz| <= 10``) are omitted -- with a terrain
follower the altitude band is the planner's business and an altitude of 50 m is a normal
operating point on a 10 m hill; ``thrust_limits=False`` drops the absolute thrust bounds but keeps
the slew limit. Forward speed: the B.5 loop (``_velocity``).
"""

from __future__ import annotations

import logging

import numpy as np

from companion.control._osqp import OsqpCycle
from companion.control._velocity import VelocityLoop
from companion.control.base import CONTROLLERS, VehicleParams
from companion.messages import Command, Plan, VehicleState

log = logging.getLogger(__name__)


class MpcSolveError(RuntimeError):
    pass


class DoubleIntegratorMPC:
    """Condensed linear MPC for ``x = [p, v]``, ``p'' = gain * w`` with ZOH at ``dt``.

    ``solve(x0, ref, w_prev)`` -> the N planned inputs ``w``; ``ref`` is (N, 2) or (2,).
    """

    def __init__(
        self,
        dt: float,
        n: int = 50,
        q=(100.0, 0.01),
        r: float = 0.01,
        p=(500.0, 500.0),
        gain: float = 1.0,
        w_min: float = -np.inf,
        w_max: float = np.inf,
        dw_max: float = np.inf,
        eps: float = 1e-3,
        max_iter: int = 4000,
        refine_iters: int = 8,
        unconstrained_first: bool = True,
    ):
        if dt <= 0 or n < 2:
            raise ValueError(f"DoubleIntegratorMPC: need dt > 0 and n >= 2, got dt={dt}, n={n}")
        self.dt, self.n, self.gain = dt, n, gain
        a = np.array([[1.0, dt], [0.0, 1.0]])
        b = np.array([dt * dt / 2.0, dt]) * gain
        # Phi (2N x 2), Gamma (2N x N): x_{k+1} rows for k = 0..N-1
        phi = np.zeros((2 * n, 2))
        gam = np.zeros((2 * n, n))
        ak = np.eye(2)
        powers = [np.eye(2)]
        for k in range(n):
            ak = a @ ak
            phi[2 * k : 2 * k + 2] = ak
            powers.append(ak)
        for k in range(n):
            for j in range(k + 1):
                gam[2 * k : 2 * k + 2, j] = powers[k - j] @ b
        wq = np.tile(np.asarray(q, dtype=float), n)
        wq[-2:] = np.asarray(p, dtype=float)
        self.phi, self.gam, self.wq = phi, gam, wq
        qg = gam.T * wq  # Gamma' Qbar
        h = qg @ gam + r * np.eye(n)
        self._m_x0 = qg @ phi  # q = M_x0 x0 - M_ref ref
        self._m_ref = qg
        import osqp  # here, not at import: a flight without an OSQP stage starts ~0.3 s sooner
        from scipy import sparse

        ad = sparse.vstack([sparse.eye(n), sparse.eye(n) - sparse.eye(n, k=-1)], format="csc")
        self._h = h
        self._hinv = np.linalg.inv(h)
        self._ad = ad.toarray()
        self.w_min, self.w_max, self.dw_max = w_min, w_max, dw_max
        self._l = np.concatenate([np.full(n, w_min), np.full(n, -dw_max)])
        self._u = np.concatenate([np.full(n, w_max), np.full(n, dw_max)])
        self._solver = osqp.OSQP()
        self._solver.setup(
            sparse.triu(sparse.csc_matrix(h), format="csc"),
            np.zeros(n),
            ad,
            self._l.copy(),
            self._u.copy(),
            verbose=False,
            warm_starting=True,
            eps_abs=eps,
            eps_rel=eps,
            max_iter=max_iter,
            polishing=False,
            adaptive_rho=True,
            check_termination=10,
        )
        self._fast = OsqpCycle(self._solver)
        self.last_status = ""
        self.last_iter = 0
        self.last_refined = False
        self.refine_iters = refine_iters
        self.eps = eps
        self.eps_fallback = 1e-7
        self.unconstrained_first = unconstrained_first

    def solve(self, x0: np.ndarray, ref: np.ndarray, w_prev: float) -> np.ndarray:
        if type(ref) is np.ndarray and ref.shape == (self.n, 2) and ref.dtype == np.float64:
            ref = ref.reshape(-1)  # the profile's reference (every cycle): what broadcast_to gives, 7 us less
        else:
            ref = np.broadcast_to(np.asarray(ref, dtype=float), (self.n, 2)).reshape(-1)
        q = self._m_x0 @ np.asarray(x0, dtype=float) - self._m_ref @ ref
        self._l[self.n] = w_prev - self.dw_max
        self._u[self.n] = w_prev + self.dw_max
        if self.unconstrained_first:
            # Most cycles no limit is active: then the unconstrained optimum -H^-1 q is the answer
            # (what _refine returns from OSQP's iterate then, to the same tolerance) and OSQP is
            # not needed; it is warm-started there for the next constrained cycle.
            w = -(self._hinv @ q)
            aw = self._ad @ w
            if (aw <= self._u + 1e-7).all() and (aw >= self._l - 1e-7).all():
                self.last_status, self.last_iter, self.last_refined = "unconstrained", 0, True
                self._fast.warm_start(w)
                return w
        self._fast.update(q=q, l=self._l, u=self._u)
        res = self._fast.solve()
        self.last_status = res.status
        self.last_iter = res.iter
        if res.x is None or not np.isfinite(res.x).all():
            raise MpcSolveError(f"OSQP failed: status {res.status!r}")
        w = self._refine(q, res.x, res.y)
        if w is None:
            # Rare (a few per thousand in a saturated step): finish the ADMM to a tight tolerance.
            self._solver.update_settings(eps_abs=self.eps_fallback, eps_rel=self.eps_fallback)
            res = self._fast.solve()
            self._solver.update_settings(eps_abs=self.eps, eps_rel=self.eps)
            self.last_iter += res.iter
            if res.x is None or not np.all(np.isfinite(res.x)):
                raise MpcSolveError(f"OSQP failed: status {res.status!r}")
            w = self._refine(q, res.x, res.y)
        self.last_refined = w is not None
        return res.x if w is None else w

    def _refine(self, q: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray | None:
        """Exact solution from OSQP's guess of the active set (primal-dual active-set steps).

        ADMM converges slowly on the chained slew constraints, so OSQP runs to a loose tolerance
        and we finish with the equality-constrained QP of the guessed active set (Schur complement
        with the precomputed inverse Hessian), updating the set until the KKT conditions hold
        exactly -- what OSQP's polishing does, but also when no constraint is active.
        Returns None if that does not settle; the caller then uses OSQP's iterate.
        """
        a, lo, hi, hinv = self._ad, self._l, self._u, self._hinv
        w_free = -(hinv @ q)
        key_prev = None
        tol = 1e-7
        hi_tol, lo_tol = hi + tol, lo - tol
        for _ in range(self.refine_iters):
            ax = a @ x
            up = (y + (ax - hi)) > 0
            dn = (y + (ax - lo)) < 0
            key = (up.tobytes(), dn.tobytes())
            if key == key_prev:
                return None  # settled on a set that failed the check below
            key_prev = key
            act = up | dn
            if not act.any():  # the usual case: the unconstrained optimum, if it is feasible
                x = w_free
                ax = a @ x
                if (ax <= hi_tol).all() and (ax >= lo_tol).all():
                    return x
                y = np.zeros_like(y)
                continue
            rows = np.flatnonzero(act)
            a_act = a[rows]
            ah = a_act @ hinv
            up_act = up[rows]
            b = np.where(up_act, hi[rows], lo[rows])
            try:
                lam = np.linalg.solve(ah @ a_act.T, a_act @ w_free - b)
            except np.linalg.LinAlgError:
                return None
            x = w_free - ah.T @ lam
            y = np.zeros_like(y)
            y[rows] = lam
            ax = a @ x
            # y is lam on the active rows and 0 elsewhere: only lam's signs need checking
            if (
                (ax <= hi_tol).all()
                and (ax >= lo_tol).all()
                and (lam[up_act] >= -1e-9).all()
                and (lam[dn[rows]] <= 1e-9).all()
            ):
                return x
        return None

    def predict(self, x0: np.ndarray, w: np.ndarray) -> np.ndarray:
        """States x_1..x_N (N, 2) for inputs ``w``."""
        return (self.phi @ np.asarray(x0, dtype=float) + self.gam @ w).reshape(self.n, 2)

    def clip_first(self, w0: float, w_prev: float) -> float:
        lo = max(self.w_min, w_prev - self.dw_max)
        hi = min(self.w_max, w_prev + self.dw_max)
        return min(max(w0, lo), hi)


def gradient(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``np.gradient(f, x)`` for 1-D float arrays (same formulas, so the same bits) without its
    generic-array overhead: second-order central differences inside, one-sided at the ends."""
    dx = x[1:] - x[:-1]
    out = np.empty(f.size)
    d0 = dx[0]
    if (dx == d0).all():
        out[1:-1] = (f[2:] - f[:-2]) / (2.0 * d0)
        out[0] = (f[1] - f[0]) / d0
        out[-1] = (f[-1] - f[-2]) / d0
        return out
    dx1, dx2 = dx[:-1], dx[1:]
    a = -(dx2) / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    out[0] = (f[1] - f[0]) / d0
    out[-1] = (f[-1] - f[-2]) / dx[-1]
    return out


def profile_reference(plan: Plan, state: VehicleState, n: int, dt: float) -> np.ndarray:
    """(n, 2) reference [alt, vz] at t + k dt, k = 1..n, from the plan's profile if it has one."""
    ps = plan.s
    if ps.size >= 2 and ps[-1] > ps[0]:
        ps = np.asarray(ps, dtype=float)
        pa = np.asarray(plan.alt, dtype=float)
        speed = max(state.vx, 0.0)
        sk = state.x + speed * dt * _steps(n)
        out = np.empty((n, 2))
        out[:, 0] = np.interp(sk, ps, pa)
        out[:, 1] = np.interp(sk, ps, gradient(pa, ps)) * speed
        return out
    return np.array([plan.alt_ref, plan.climb_ref])


_STEPS: dict[int, np.ndarray] = {}


def _steps(n: int) -> np.ndarray:
    """1, 2, ..., n (cached: the horizon does not change)."""
    k = _STEPS.get(n)
    if k is None:
        k = _STEPS[n] = np.arange(1, n + 1)
    return k


@CONTROLLERS.register("mpc", "thesis MPC (Table 4.2): N=50, OSQP; thrust + pitch")
class MpcController:
    """Altitude MPC of Table 4.2 / B.2 (OSQP) + B.5 speed->pitch loop."""

    name = "mpc"
    mode = "attitude"

    def __init__(
        self,
        vehicle: VehicleParams,
        dt: float = 0.01,
        thrust_limits: bool = True,
        horizon: int = 50,
        q=(100.0, 0.01),
        r: float = 0.01,
        p: float = 500.0,
        max_slew_n: float = 3.0,
        use_profile: bool = True,
        eps: float = 1e-3,
        vel_kp: float | None = None,
        vel_ki: float | None = None,
        vel_kd: float | None = None,
    ):
        if dt <= 0:
            raise ValueError(f"mpc: dt must be > 0, got {dt}")
        self.vehicle = v = vehicle
        self.dt = dt
        self.thrust_limits = thrust_limits
        self.use_profile = use_profile
        self.hover = v.mass_kg * v.g
        w_min = v.thrust_min_n - self.hover if thrust_limits else -np.inf
        w_max = v.thrust_max_n - self.hover if thrust_limits else np.inf
        self.core = DoubleIntegratorMPC(
            dt, horizon, q, r, (p, p), 1.0 / v.mass_kg, w_min, w_max, max_slew_n, eps=eps
        )
        self.velocity = VelocityLoop.for_vehicle(dt, v, vel_kp, vel_ki, vel_kd)
        self.reset()

    def reset(self) -> None:
        self._u_last = self.hover
        self.velocity.reset()

    def carry_state(self, old: MpcController) -> None:
        """Continue ``old``'s flight under this controller's new thrust model: the last thrust (N) and the
        speed loop's integral (see ``Pipeline.set_vehicle``)."""
        self._u_last = old._u_last
        self.velocity.carry(old.velocity)

    def reference(self, state: VehicleState, plan: Plan) -> np.ndarray:
        if self.use_profile:
            return profile_reference(plan, state, self.core.n, self.dt)
        return np.array([plan.alt_ref, plan.climb_ref])

    def thrust(self, state: VehicleState, plan: Plan) -> float:
        x0 = np.array([state.alt, state.vz_up])
        w_prev = self._u_last - self.hover
        try:
            w = self.core.solve(x0, self.reference(state, plan), w_prev)
            w0 = self.core.clip_first(float(w[0]), w_prev)
        except MpcSolveError as exc:
            # Holding the last thrust is the least surprising thing to do for one cycle.
            log.warning("mpc: %s; holding the last thrust", exc)
            w0 = self.core.clip_first(w_prev, w_prev)
        self._u_last = self.hover + w0
        return self._u_last

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command:
        u = self.thrust(state, plan)
        pitch = self.velocity.update(plan.speed_ref, state.vx)
        return Command(t=t, mode="attitude", thrust_n=u, pitch=pitch, controller=self.name)
