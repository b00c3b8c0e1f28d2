"""The offline optimum (docs/design.md §6): the lower bound no causal terrain follower can beat.

One sparse QP (OSQP) over the whole flight, with the exact terrain known in advance, the
altitude dynamics linearised as the thesis does (double integrator ``alt'' = U/m - g``,
zero-order hold at ``dt``, thesis B.2 ``c2d`` of ``Ac_/Bc_``), forward motion at constant
speed ``x_k = v t_k``, and the same thrust limits (and optionally the MPC's ``|dU| <= du_max``
per step):

    min  sum_k (alt_k - h(x_k) - c*)^2  +  w_effort sum_k (U_k - m g)^2
    s.t. alt_{k+1} = alt_k + dt vz_k + dt^2/2 (U_k/m - g),  vz_{k+1} = vz_k + dt (U_k/m - g)
         thrust_min <= U_k <= thrust_max,  |U_k - U_{k-1}| <= du_max  (U_{-1} = m g)
         alt_0 = h(0) + c*, vz_0 = 0 (trimmed at the desired clearance over the start)

With ``limits=True`` it also keeps the airframe's comfort limits the companion's planners keep
(``-max_descent <= vz <= max_climb``, ``-a_down <= U/m - g <= max_vert_accel``, from the airframe file).

With ``speed_free=True`` it chooses the along-track speed too -- never faster than asked, the speed
changing at most at the airframe's ``max_accel_mps2`` -- and the objective gains a time weight,
``+ w_time T`` (m^2 per second of flight: slowing down must buy that much squared error). Joint
altitude-and-speed is not a QP (the terrain is met where the speed puts the vehicle); the speed is
searched over the family ``v(s) = v* (1 - beta phi(s))``, ``phi = 1`` within ``slow_before_m`` ahead of
and ``slow_after_m`` past any place where the terrain changes by more than ``feature_m`` (else 0),
smoothed to the acceleration limit, ``beta`` in ``betas``; each member is the altitude QP above on
its timing, and the best objective wins (``beta = 0`` is the constant-speed oracle, so it is never
worse). A restricted search: the true joint optimum can only be lower. ``v0_mps`` starts the flight at
that speed (0: from rest, as a hover start; the profile then speeds up at ``max_accel_mps2``; default: at
the asked speed).

``band=(up, down)`` (m/s^2) also keeps the vertical acceleration within ``[-down, +up]``: the companion's
bounded-authority band in level flight at the clearance (``Pipeline.level_band``, docs/safety.md), which
its planners plan within, so that no target held for the autopilot's timeout brings the vehicle below the
floor. Without it the oracle solves the thesis's problem, which a companion that keeps that rule cannot
reach where the flight must descend hard (``tools.envelope`` reports the ratio to both).

    python -m tools.oracle --terrain step
    python -m tools.oracle --terrain step --preset realistic --limits --speed-free
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from tools.metrics import flight_metrics

log = logging.getLogger(__name__)


class OracleError(RuntimeError):
    """The oracle QP could not be solved (names the scenario and the solver status)."""


@dataclass(frozen=True)
class OracleResult:
    """The optimal flight, sampled at ``dt`` (arrays of length n+1; ``thrust[k]`` acts on [t_k, t_k+1))."""

    t: np.ndarray  # s
    x: np.ndarray  # m along track
    alt: np.ndarray  # m up
    vz: np.ndarray  # m/s up
    thrust: np.ndarray  # N (last sample repeats the last applied thrust)
    terrain: np.ndarray  # m, h(x)
    rms_err: float  # m
    rss_err: float  # m (root-sum-square over the dt samples)
    min_clear: float  # m
    max_err: float  # m
    energy: float  # N s
    sat_frac: float  # fraction of time at a thrust limit
    solve_s: float  # wall time of the OSQP solve (s)
    metrics: dict  # the full tools.metrics.flight_metrics dict

    def truth_rows(self) -> list[dict]:
        return _rows(self.t, self.x, self.alt, self.terrain, self.thrust)


def _rows(t, x, alt, h, u) -> list[dict]:
    c = alt - h
    return [
        {
            "t": float(a),
            "x": float(b),
            "alt": float(d),
            "terrain": float(e),
            "clearance": float(f),
            "thrust": float(g),
        }
        for a, b, d, e, f, g in zip(t, x, alt, h, c, u, strict=True)
    ]


def _load_terrain(terrain, seed: int):
    if hasattr(terrain, "heights"):
        return terrain
    from sitl.terrain import make_terrain

    return make_terrain(terrain, seed)


def _load_preset(preset):
    if hasattr(preset, "mass_kg"):
        return preset
    from sitl.dynamics import load_preset

    return load_preset(preset)


def _limits(preset, g: float, mass: float):
    """(max_climb, max_descent, a_up, a_down) of the airframe file named like the preset."""
    from companion.airframe import load_airframe

    af = load_airframe(preset if isinstance(preset, str) else preset.name)
    a_dn = min(af.max_vert_accel_mps2, 0.8 * g)
    return af.max_climb_mps, af.max_descent_mps, af.max_vert_accel_mps2, a_dn, af.max_accel_mps2


def oracle(
    terrain="step",
    preset="thesis",
    clearance_m: float = 40.0,
    speed_mps: float = 10.0,
    distance_m: float = 110.0,
    dt: float = 0.01,
    seed: int = 0,
    du_max: float | None = None,
    thrust_limits: bool = True,
    w_effort: float = 1e-4,
    x0_m: float = 0.0,
    limits: bool = False,
    speed_free: bool = False,
    w_time: float = 1.0,
    betas=(0.0, 0.15, 0.3, 0.45, 0.6, 0.75),
    feature_m: float = 0.5,
    slow_before_m: float = 15.0,
    slow_after_m: float = 5.0,
    eps: float = 1e-8,
    v0_mps: float | None = None,
    band: tuple[float, float] | None = None,
) -> OracleResult:
    """Solve the whole-flight QP. ``terrain``/``preset`` are names (sitl) or objects with
    ``.heights(xs)`` / ``.mass_kg, .g, .thrust_min_n, .thrust_max_n``.

    ``w_effort`` weighs (U - m g)^2 [1/N^2 relative to m^2]; it only regularises (default keeps its
    share of the objective negligible). ``thrust_limits=False`` drops the thrust bounds (the thesis's
    "without constraints" case); ``du_max`` [N per step] adds the MPC's rate limit. ``limits``: the
    airframe's comfort limits; ``speed_free``: the speed search (module docstring), ``w_time`` [m^2/s];
    ``band``: the bounded-authority band (module docstring).
    """
    ter = _load_terrain(terrain, seed)
    pre = _load_preset(preset)
    if speed_mps <= 0 or distance_m <= 0 or dt <= 0:
        raise ValueError(
            f"oracle: speed_mps, distance_m and dt must be > 0 (got {speed_mps}, {distance_m}, {dt})"
        )
    m, g = float(pre.mass_kg), float(pre.g)
    lim = _limits(preset, g, m) if (limits or speed_free) else None
    vert = lim[:4] if limits else None
    if band is not None:  # the bounded-authority band narrows the vertical acceleration each way
        up, down = band
        v_up, v_dn, a_up, a_dn = vert if vert is not None else (np.inf, np.inf, np.inf, np.inf)
        vert = (v_up, v_dn, min(a_up, up), min(a_dn, down))
    if not speed_free:
        n = int(round(distance_m / speed_mps / dt))
        t = np.arange(n + 1) * dt
        return _altitude_qp(ter, pre, t, x0_m + speed_mps * t, clearance_m, dt, du_max, thrust_limits,
                            w_effort, x0_m, distance_m, vert, eps)  # fmt: skip
    a_x = lim[4]
    ds = 0.1
    s = np.arange(0.0, distance_m + ds / 2, ds)
    h = np.asarray(ter.heights(x0_m + s), dtype=float)
    phi = _features(h, ds, feature_m, slow_before_m, slow_after_m)
    best, best_j = None, np.inf
    for beta in betas:
        v = _accel_limited(speed_mps * (1.0 - beta * phi), ds, a_x, speed_mps, v0_mps)
        ts = np.concatenate([[0.0], np.cumsum(ds / (0.5 * (v[1:] + v[:-1])))])
        n = int(np.ceil(ts[-1] / dt))
        t = np.arange(n + 1) * dt
        x = x0_m + np.interp(t, ts, s)
        r = _altitude_qp(ter, pre, t, x, clearance_m, dt, du_max, thrust_limits, w_effort, x0_m, distance_m,
                         vert, eps)  # fmt: skip
        e = r.alt - r.terrain - clearance_m
        j = float(np.sum(e[:-1] ** 2) * dt + w_time * t[-1])
        log.debug("oracle speed beta %.2f: T %.2f s rms %.4f J %.4f", beta, t[-1], r.rms_err, j)
        if j < best_j:
            best, best_j = r, j
    return best


def _features(h: np.ndarray, ds: float, feature_m: float, before_m: float, after_m: float) -> np.ndarray:
    """1 within ``before_m`` ahead of / ``after_m`` past a cell where h changes by > ``feature_m`` in 1 m."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    w = max(int(round(1.0 / ds)), 1)
    span = maximum_filter1d(h, 2 * w + 1, mode="nearest") - minimum_filter1d(h, 2 * w + 1, mode="nearest")
    hot = (span > feature_m).astype(float)
    nb, na = int(round(before_m / ds)), int(round(after_m / ds))
    # phi(s) = 1 if a hot cell lies in [s - after, s + before]
    return maximum_filter1d(hot, nb + na + 1, origin=(na - nb) // 2, mode="constant")


def _accel_limited(v: np.ndarray, ds: float, a: float, v_max: float, v0: float | None = None) -> np.ndarray:
    """The highest profile <= v whose v^2 changes by at most 2 a ds per cell (forward, backward pass),
    starting at ``v0`` (default ``v_max``)."""
    v2 = np.minimum(v, v_max) ** 2
    v2[0] = min(v2[0], (v_max if v0 is None else v0) ** 2)
    step = 2 * a * ds
    for i in range(1, v2.size):
        v2[i] = min(v2[i], v2[i - 1] + step)
    for i in range(v2.size - 2, -1, -1):
        v2[i] = min(v2[i], v2[i + 1] + step)
    return np.sqrt(np.maximum(v2, 0.01))


def _altitude_qp(
    ter, pre, t, x, clearance_m, dt, du_max, thrust_limits, w_effort, x0_m, distance_m, vert, eps
):
    """The altitude QP on the timing ``x(t)`` (module docstring)."""
    n = t.size - 1
    h = np.asarray(ter.heights(x), dtype=float)
    m, g = float(pre.mass_kg), float(pre.g)
    hover = m * g
    alt_start = float(h[0]) + clearance_m

    # Variables z = [d_0..d_n, w_0..w_n, u_0..u_{n-1}] with d = alt - alt_start, w = vz, u = U - m g:
    # deviation variables keep the QP well scaled (all O(1..10)).
    nd, nu = n + 1, n
    nz = 2 * nd + nu
    iD, iW, iU = 0, nd, 2 * nd
    ref = h + clearance_m - alt_start  # desired d_k
    P = sp.diags(np.r_[np.full(nd, 2.0), np.zeros(nd), np.full(nu, 2.0 * w_effort)], format="csc")
    q = np.r_[-2.0 * ref, np.zeros(nd), np.zeros(nu)]

    # Dynamics: d_{k+1} - d_k - dt w_k - dt^2/(2m) u_k = 0 ; w_{k+1} - w_k - dt/m u_k = 0
    k = np.arange(n)
    rows, cols, vals = [], [], []

    def add(r, c, v):
        rows.append(r)
        cols.append(c)
        vals.append(np.broadcast_to(v, r.shape))

    add(k, iD + k + 1, 1.0)
    add(k, iD + k, -1.0)
    add(k, iW + k, -dt)
    add(k, iU + k, -dt * dt / (2 * m))
    add(n + k, iW + k + 1, 1.0)
    add(n + k, iW + k, -1.0)
    add(n + k, iU + k, -dt / m)
    # initial state
    add(np.array([2 * n]), np.array([iD]), 1.0)
    add(np.array([2 * n + 1]), np.array([iW]), 1.0)
    n_eq = 2 * n + 2
    lo = [np.zeros(n_eq)]
    hi = [np.zeros(n_eq)]
    r0 = n_eq
    u_lo, u_hi = -np.inf, np.inf
    if thrust_limits:
        u_lo, u_hi = pre.thrust_min_n - hover, pre.thrust_max_n - hover
    if vert is not None:  # the airframe's comfort limits: rate and vertical acceleration
        v_up, v_dn, a_up, a_dn = vert
        kk = np.arange(nd)
        add(r0 + kk, iW + kk, 1.0)
        lo.append(np.full(nd, -v_dn))
        hi.append(np.full(nd, v_up))
        r0 += nd
        u_lo, u_hi = max(u_lo, -a_dn * m), min(u_hi, a_up * m)
    if np.isfinite(u_lo) or np.isfinite(u_hi):
        add(r0 + k, iU + k, 1.0)
        lo.append(np.full(n, u_lo))
        hi.append(np.full(n, u_hi))
        r0 += n
    if du_max is not None:
        # u_0 - u_{-1} with u_{-1} = 0 (trimmed), then u_k - u_{k-1}
        add(r0 + k, iU + k, 1.0)
        add(r0 + k[1:], iU + k[1:] - 1, -1.0)
        lo.append(np.full(n, -du_max))
        hi.append(np.full(n, du_max))
        r0 += n
    A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r0, nz))
    lo_v, hi_v = np.concatenate(lo), np.concatenate(hi)

    import osqp

    solver = osqp.OSQP()
    solver.setup(
        P, q, A, lo_v, hi_v, verbose=False, eps_abs=eps, eps_rel=eps, max_iter=200000, polishing=True,
        polish_refine_iter=10,
    )  # fmt: skip
    t0 = time.perf_counter()
    res = solver.solve(raise_error=False)
    solve_s = time.perf_counter() - t0
    status = str(res.info.status)
    if res.x is None or "solved" not in status.lower() or np.any(~np.isfinite(res.x)):
        raise OracleError(f"oracle QP on terrain {getattr(ter, 'name', ter)!r}: OSQP status {status!r}")
    if status.lower() != "solved":
        log.warning("oracle QP: OSQP status %r (n=%d)", status, n)
    z = res.x
    d, w, u = z[iD : iD + nd], z[iW : iW + nd], z[iU : iU + nu]
    if np.isfinite(u_lo) or np.isfinite(u_hi):  # solver tolerance can leave |u| a hair outside
        u = np.clip(u, u_lo, u_hi)
    alt = alt_start + d
    thrust = np.r_[u, u[-1]] + hover
    met = flight_metrics(
        _rows(t, x, alt, h, thrust),
        clearance_m,
        pre.thrust_min_n if thrust_limits else -np.inf,
        pre.thrust_max_n if thrust_limits else np.inf,
        x_from=x0_m,
        x_to=x0_m + distance_m,
        sat_tol_n=1e-3,
    )
    log.debug("oracle %s: n=%d rms=%.4f solve %.3f s", getattr(ter, "name", ter), n, met["rms_err"], solve_s)
    return OracleResult(
        t=t, x=x, alt=alt, vz=w, thrust=thrust, terrain=h,
        rms_err=met["rms_err"], rss_err=met["rss_err"], min_clear=met["min_clear"], max_err=met["max_err"],
        energy=met["energy"], sat_frac=met["sat_frac"], solve_s=solve_s, metrics=met,
    )  # fmt: skip


def dynamics_residual(res: OracleResult, mass_kg: float, g: float, dt: float) -> float:
    """Max violation of the discrete dynamics by a solution (m and m/s)."""
    a = res.thrust[:-1] / mass_kg - g
    r1 = res.alt[1:] - res.alt[:-1] - dt * res.vz[:-1] - 0.5 * dt * dt * a
    r2 = res.vz[1:] - res.vz[:-1] - dt * a
    return float(max(np.max(np.abs(r1)), np.max(np.abs(r2))))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.oracle", description=__doc__.split("\n\n")[0])
    p.add_argument("--terrain", default="step")
    p.add_argument("--preset", default="thesis")
    p.add_argument("--clearance", type=float, default=40.0, help="c* [m]")
    p.add_argument("--speed", type=float, default=10.0, help="forward speed [m/s]")
    p.add_argument("--distance", type=float, default=110.0, help="flight length [m]")
    p.add_argument("--dt", type=float, default=0.01, help="QP step [s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--du-max", type=float, default=None, help="|dU| per step [N] (MPC's 3)")
    p.add_argument("--no-thrust-limits", action="store_true")
    p.add_argument("--limits", action="store_true", help="the airframe's comfort climb/descent/accel limits")
    p.add_argument("--speed-free", action="store_true", help="choose the speed too (with --w-time)")
    p.add_argument("--w-time", type=float, default=1.0, help="time weight [m^2 per s of flight]")
    a = p.parse_args(argv)
    try:
        r = oracle(
            a.terrain, a.preset, a.clearance, a.speed, a.distance, a.dt, a.seed, a.du_max,
            not a.no_thrust_limits, limits=a.limits, speed_free=a.speed_free, w_time=a.w_time,
        )  # fmt: skip
    except (ValueError, OSError, OracleError) as e:
        print(f"tools.oracle: error: {e}", file=sys.stderr)
        return 2
    for key in ("rms_err", "rss_err", "min_clear", "max_err", "energy", "sat_frac", "solve_s"):
        print(f"{key:>10}: {getattr(r, key):.6g}")
    print(f"{'duration':>10}: {r.t[-1]:.6g}\n{'mean_v':>10}: {(r.x[-1] - r.x[0]) / r.t[-1]:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
