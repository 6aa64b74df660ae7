"""Gait metrics of a walking trial as pure functions of its recorded arrays (``walking.run_walk``).

Shapes: T control instants, N seeds (only the seeds that count: those that walked to the end);
``times`` (T,) s since the start; positions m, world frame; speeds m/s; angles rad. Event
lists (touchdowns, swings) hold one 1-D array per seed. A metric that has nothing to measure
returns None.
"""

from __future__ import annotations

import numpy as np

PLACEMENT_SATURATED_M = 1e-3
"""An Eq. 17 forward target closer than this to the COM counts as clamped (m)."""


def mean_speed(times, com_x, window) -> float:
    """Forward COM travel over the measured ``window`` ((T,) bool) divided by its duration,
    averaged over seeds; ``com_x`` (T, N)."""
    x, t = np.asarray(com_x)[window], np.asarray(times)[window]
    return float(((x[-1] - x[0]) / (t[-1] - t[0])).mean())


def one_second_moves(track, samples_per_s: int) -> np.ndarray:
    """Displacements over consecutive 1 s intervals: ``track`` (T, N, ...) sampled
    ``samples_per_s`` times a second -> (K, N, ...), K = (T - 1) // samples_per_s."""
    track = np.asarray(track)
    ends = track[samples_per_s::samples_per_s]
    return ends - track[:-samples_per_s:samples_per_s][: len(ends)]


def speed_std(com_x, samples_per_s: int) -> float | None:
    """Standard deviation of the 1 s forward COM speeds, all seeds together; ``com_x`` (T, N)."""
    v = one_second_moves(com_x, samples_per_s) / 1.0
    return float(v.std()) if v.size else None


def path_speed(com_xy, samples_per_s: int) -> float | None:
    """Mean horizontal COM speed along the walked path (1 s displacements); ``com_xy`` (T, N, 2)."""
    d = np.linalg.norm(one_second_moves(com_xy, samples_per_s), axis=-1)
    return float(d.mean()) if d.size else None


def _stepping(touch_x) -> list[np.ndarray]:
    """The seeds' touchdown positions, for the seeds with more than two touchdowns."""
    return [np.asarray(tx, float) for tx in touch_x if np.size(tx) > 2]


def step_length(touch_x) -> float | None:
    """Mean forward distance between consecutive touchdowns (opposite feet), averaged over the
    seeds with more than two; ``touch_x``: per seed, (K,) forward touchdown positions, m."""
    seeds = _stepping(touch_x)
    return float(np.mean([np.diff(tx).mean() for tx in seeds])) if seeds else None


def cadence(touch_x, seconds: float) -> float | None:
    """Touchdowns per minute over ``seconds`` of measuring, averaged over the seeds with more
    than two (those of ``step_length``)."""
    seeds = _stepping(touch_x)
    return float(np.mean([60.0 * tx.size / seconds for tx in seeds])) if seeds else None


def max_torso_angle(angle, single) -> float:
    """Largest torso angle P (Eq. 4) during single support, ``angle`` and ``single`` (T, N) (0
    without single support)."""
    return float(np.max(np.asarray(angle)[np.asarray(single, bool)], initial=0.0))


def yaw_error(torso_yaw, heading) -> np.ndarray:
    """|torso yaw - walking heading| wrapped to [0, pi] (rad), any shape."""
    return np.abs(np.remainder(np.asarray(torso_yaw) - heading + np.pi, 2 * np.pi) - np.pi)


def max_torso_yaw(yaw_err) -> float:
    """Largest angle between the torso's heading and the walking heading, ``yaw_err`` (T, N) rad."""
    return float(np.max(yaw_err, initial=0.0))


def torso_yaw_rms(yaw_err) -> float:
    """Root-mean-square of ``yaw_err`` (T, N) rad over every instant and seed (0 if none)."""
    e = np.asarray(yaw_err, float)
    return float(np.sqrt((e**2).sum() / max(e.size, 1)))


def lateral_drift(torso_y, start_y) -> float:
    """Largest |lateral torso displacement| from the start: ``torso_y`` (T, N), ``start_y`` (N,) m."""
    return float(np.abs(np.asarray(torso_y) - start_y).max())


def min_swing_clearance(clearances) -> float | None:
    """Over every step of every seed, the smallest peak sole height reached during a swing;
    ``clearances``: per seed, (K,) m."""
    lows = [np.min(c) for c in clearances if np.size(c)]
    return float(min(lows)) if lows else None


def placement_forward(placements) -> float | None:
    """Mean forward distance of Eq. 17's swing-foot target ahead of the COM at the tick before
    touchdown, over every touchdown; ``placements``: per seed, (K,) m."""
    p = np.concatenate([np.asarray(x, float).reshape(-1) for x in placements] + [np.zeros(0)])
    return float(p.mean()) if p.size else None


def placement_saturated_fraction(placements, saturated_m: float = PLACEMENT_SATURATED_M) -> float | None:
    """The fraction of touchdowns whose Eq. 17 forward target was clamped at the COM (within
    ``saturated_m``: Eq. 16's radicand <= 0)."""
    p = np.concatenate([np.asarray(x, float).reshape(-1) for x in placements] + [np.zeros(0)])
    return float((np.abs(p) <= saturated_m).mean()) if p.size else None


def touchdown_errors(errors) -> dict[str, float] | None:
    """Medians of the landed sole minus the commanded target, in the ground plane: ``errors``
    per seed, (K, 2) [forward, lateral] m (heading frame, lateral positive to the left) ->
    ``{"distance": median |e|, "forward": median e_f, "lateral": median e_l}``."""
    e = np.concatenate([np.asarray(x, float).reshape(-1, 2) for x in errors] + [np.zeros((0, 2))])
    if not e.size:
        return None
    return {"distance": float(np.median(np.linalg.norm(e, axis=-1))), "forward": float(np.median(e[:, 0])),
            "lateral": float(np.median(e[:, 1]))}


# ---- what explains the speed (issue 29): the stance leg's knee and ankle, the ground's push ----
ANKLE_STOP_TOLERANCE_RAD = 0.01
"""An ankle within this of its dorsiflexion stop, or past it (the soft limit), is at the stop (rad)."""


def _seed_events(touchdown) -> list[np.ndarray]:
    """Per seed, the instants (indices into T) of its touchdowns; ``touchdown`` (T, N) bool."""
    td = np.asarray(touchdown, bool)
    return [np.nonzero(td[:, i])[0] for i in range(td.shape[1])]


def knee_at_touchdown(knee_angle, touchdown) -> float | None:
    """Mean knee angle (rad, 0 straight, flexion positive) of the landing leg at its touchdown,
    over every touchdown of every seed; ``knee_angle`` (T, N) the stance leg's knee (the landed
    one at a touchdown instant), ``touchdown`` (T, N) bool."""
    a = np.asarray(knee_angle, float)[np.asarray(touchdown, bool)]
    return float(a.mean()) if a.size else None


def stance_knee_work_per_step(knee_work, touchdown) -> float | None:
    """Mean work (J) the stance knee does per step: ``knee_work`` (T, N) the stance leg's knee
    torque times its angle change over each instant's control period (J, positive: the knee
    gives energy), summed from one touchdown to the next (the instants after a touchdown up
    to and including the next one's), over every complete step of every seed."""
    w = np.asarray(knee_work, float)
    steps = [w[a + 1:b + 1, i].sum() for i, ev in enumerate(_seed_events(touchdown)) for a, b in zip(ev[:-1], ev[1:])]
    return float(np.mean(steps)) if steps else None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs, end exclusive, of the runs of True in a 1-D bool array that
    begin and end inside it (a run cut by either end is dropped)."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(s, e) for s, e in zip(starts, ends) if s > 0 and e < mask.size]


def forward_impulse_quarters(forward_force, single, dt: float) -> list[float] | None:
    """Mean forward ground impulse (N s) on the stance foot in each quarter of single support:
    ``forward_force`` (T, N) the ground's force on the stance foot along the walking heading
    (N), ``single`` (T, N) bool single support, ``dt`` the period of an instant (s). Each
    complete single-support phase of K instants is cut into quarters by instant (instant k in
    quarter floor(4 k / K)); a quarter's impulse is its forces times ``dt``, summed; the four
    are averaged over phases. None without a phase of at least four instants."""
    f, s = np.asarray(forward_force, float), np.asarray(single, bool)
    sums = []
    for i in range(f.shape[1]):
        for a, b in _runs(s[:, i]):
            if b - a >= 4:
                quarter = (4 * np.arange(b - a)) // (b - a)
                sums.append(np.bincount(quarter, weights=f[a:b, i], minlength=4) * dt)
    return [float(v) for v in np.mean(sums, axis=0)] if sums else None


def ankle_at_stop_fraction(ankle_angle, single, stop_rad: float, tolerance_rad: float = ANKLE_STOP_TOLERANCE_RAD
                           ) -> float | None:
    """The fraction of single-support instants at which the stance ankle is at its
    dorsiflexion stop: ``ankle_angle`` (T, N) the stance ankle-y angle (rad, dorsiflexion
    positive) >= ``stop_rad - tolerance_rad``; ``single`` (T, N) bool."""
    a = np.asarray(ankle_angle, float)[np.asarray(single, bool)]
    return float((a >= stop_rad - tolerance_rad).mean()) if a.size else None


def trailing_load(trailing_force, double) -> float | None:
    """Mean normal force (N) on the trailing foot in double support: ``trailing_force`` (T, N)
    the normal force on the foot behind (the leg that is not the stance leg), ``double``
    (T, N) bool double support."""
    f = np.asarray(trailing_force, float)[np.asarray(double, bool)]
    return float(f.mean()) if f.size else None
