"""Task switches without an oracle: online switch detectors, and how detections are scored.

The paper's controller is told when a task ends (``task_switch()`` at the schedule's switch), and
everything task-local hangs on it: the consolidation of (31)-(33), the probing-noise window, the
actor's learning window.  A detector here decides instead, from what the controller sees at each
sample (``ControllerConfig.switch_detect``):

``'reference'`` -- a change of the reference generator h of (2), x_d(k+1) = h(x_d(k)).  Every
    reference this library ships is affine per joint while a task runs (eq (41):
    ``DecayingSinusoid.transition``; the suites' sinusoids around their operating point once the
    blend is over), so each joint's (q_d, q_d') is fitted online by least squares over
    a sliding window, [q_d, q_d'](k+1) = Theta^T [q_d, q_d', 1](k), and the statistic is the one-step
    prediction residual made before the fit sees the sample.  A new task's h breaks the fit at once.
``'td'`` -- a surge of the TD error (14): a short average of E^2 against its long average.

Both raise an alarm when the statistic exceeds ``threshold`` times its running level (and an
absolute floor), then hold off for ``holdoff`` steps while the level is re-learnt on the new task
(the run starts held off too: its first task starts in a blend).  A task shorter than the hold-off
cannot be detected twice; a detector whose statistic never settles stays silent.

:func:`score_detections` matches detections to the schedule's switches: each given switch takes
the first detection in [switch, switch + tolerance) (and before the next switch); its delay is that
difference; a switch with none is missed; every other detection is a false alarm.
"""
from __future__ import annotations

import math

import numpy as np

from lhl_mujoco.errors import ConfigError

__all__ = ["ReferenceChangeDetector", "TDSurgeDetector", "make_detector", "score_detections", "DEFAULT_THRESHOLD",
           "DEFAULT_TOLERANCE"]

#: The alarm ratio of each detector when ``ControllerConfig.switch_threshold`` is 0.
DEFAULT_THRESHOLD = {"reference": 100.0, "td": 10.0}
#: Steps after a given switch within which a detection counts as its detection.
DEFAULT_TOLERANCE = 500


class _Alarm:
    """Alarm when ``stat > threshold * max(level, floor)``; ``level`` an exponential average of the
    statistic over the armed steps (factor ``slow``; ``geometric``: of its logarithm, so a level that
    falls by orders of magnitude is followed as fast as one that moves by a few percent); held off
    for ``holdoff`` steps at the start and after each alarm, during which the level restarts on the
    new data."""

    def __init__(self, threshold: float, holdoff: int, floor: float, slow: float, geometric: bool = False,
                 growth: float = math.inf):
        if not (math.isfinite(threshold) and threshold > 1):
            raise ConfigError(f"switch detector threshold must be a finite number > 1, got {threshold!r}")
        if int(holdoff) != holdoff or holdoff < 1:
            raise ConfigError(f"switch detector holdoff must be a positive integer, got {holdoff!r}")
        self.threshold, self.holdoff, self.floor, self.slow = float(threshold), int(holdoff), float(floor), float(slow)
        self.geometric = bool(geometric)
        # once armed, a sample enters the level at most ``growth`` times the level: a surge that builds
        # up over a few hundred steps cannot lift its own baseline with it
        self.growth = float(growth)
        self.level = None
        self.wait = int(holdoff)
        self.k = 0
        self.alarms: list[int] = []
        self.last_ratio = 0.0

    def _observe(self, stat: float) -> bool:
        """Feed one value of the statistic at step k (the transition k -> k + 1); True on an alarm."""
        k = self.k
        self.k += 1
        if not math.isfinite(stat):
            return False
        fire = False
        if self.wait <= 0 and self.level is not None:
            self.last_ratio = stat / max(self.level, self.floor)
            if self.last_ratio > self.threshold:
                fire = True
        if fire:
            self.alarms.append(k)
            self.wait = self.holdoff
            self.level = None
            return True
        armed = self.wait <= 0
        self.wait -= 1
        if armed and math.isfinite(self.growth):
            stat = min(stat, self.growth * max(self.level, self.floor))
        if self.level is None:
            self.level = stat
        elif self.geometric:
            self.level = math.exp(self.slow * math.log(max(self.level, 1e-300)) + (1.0 - self.slow) * math.log(max(stat, 1e-300)))
        else:
            self.level = self.slow * self.level + (1.0 - self.slow) * stat
        return False


class ReferenceChangeDetector(_Alarm):
    """A change of the reference generator, from x_d alone (see the module docstring).

    Each joint's affine one-step model is the least-squares fit over the last ``window`` samples
    (a sliding window, not exponential forgetting: once a blend has left the window the fit of a
    sinusoid is exact again, however little the sinusoid excites it).

    Parameters
    ----------
    n : int
        State size (positions then velocities): n / 2 joints, each fitted on its own.
    threshold : float
        Alarm ratio of the prediction residual to its running (geometric) level.
    holdoff : int
        Steps without alarms at the start and after each alarm.
    window : int
        Samples of the sliding least-squares fit.
    floor : float
        Absolute residual level (rad, rad/s) below which the running level is not taken: an exact
        reference predicts to rounding error, and ``threshold`` times rounding error is no surge.
    """

    def __init__(self, n: int, threshold: float = DEFAULT_THRESHOLD["reference"], holdoff: int = 500,
                 window: int = 100, floor: float = 1e-7):
        super().__init__(threshold, holdoff, floor, slow=0.99, geometric=True)
        if n % 2 or n <= 0:
            raise ConfigError(f"state size n must be even and > 0, got {n}")
        if int(window) != window or window < 4:
            raise ConfigError(f"reference detector window must be an integer >= 4, got {window!r}")
        self.nq, self.window = n // 2, int(window)
        self.Zbuf = np.zeros((self.window, self.nq, 3))
        self.Ybuf = np.zeros((self.window, self.nq, 2))
        self.Szz = np.zeros((self.nq, 3, 3))  # sums of z z^T and z y^T over the window, per joint
        self.Szy = np.zeros((self.nq, 3, 2))
        self.theta = np.zeros((self.nq, 3, 2))
        self.filled = 0

    def residual(self, xd, xd_next) -> float:
        """The a-priori one-step residual of every joint's fit (max-norm), then the fit's update.

        Parameters
        ----------
        xd, xd_next : array_like of shape (n,)
            The reference at step k and the one the task continues with at k + 1.

        Returns
        -------
        float
        """
        xd, xd_next = np.asarray(xd, float), np.asarray(xd_next, float)
        nq, W = self.nq, self.window
        Z = np.stack([xd[:nq], xd[nq:], np.ones(nq)], axis=1)  # (nq, 3): joint i's regressor
        Y = np.stack([xd_next[:nq], xd_next[nq:]], axis=1)  # (nq, 2)
        r = Y - np.einsum("ij,ijk->ik", Z, self.theta)
        i = self.filled % W
        if self.filled >= W:  # the sample leaving the window
            Zo, Yo = self.Zbuf[i], self.Ybuf[i]
            self.Szz -= Zo[:, :, None] * Zo[:, None, :]
            self.Szy -= Zo[:, :, None] * Yo[:, None, :]
        self.Zbuf[i], self.Ybuf[i] = Z, Y
        self.Szz += Z[:, :, None] * Z[:, None, :]
        self.Szy += Z[:, :, None] * Y[:, None, :]
        self.filled += 1
        if i == W - 1:  # once per window, the sums afresh (no rounding drift over a long run)
            self.Szz = np.einsum("wia,wib->iab", self.Zbuf, self.Zbuf)
            self.Szy = np.einsum("wia,wib->iab", self.Zbuf, self.Ybuf)
        ridge = 1e-10 * (np.einsum("ijj->i", self.Szz) + 1e-300)
        self.theta = np.linalg.solve(self.Szz + ridge[:, None, None] * np.eye(3), self.Szy)
        return float(np.max(np.abs(r)))

    def update(self, xd, xd_next, td=None) -> bool:
        """One sample: True when a switch is detected (it takes effect before the next step).

        Parameters
        ----------
        xd, xd_next : array_like of shape (n,)
            The reference at step k and the one the task continues with at k + 1.
        td : float, optional
            Unused (the interface of every detector).

        Returns
        -------
        bool
        """
        return self._observe(self.residual(xd, xd_next))


class TDSurgeDetector(_Alarm):
    """A surge of the TD error: an average of E^2 over ~``1 / (1 - fast)`` samples against its level
    over ~``1 / (1 - slow)`` samples.

    Parameters
    ----------
    threshold : float
        Alarm ratio of the short average to the level.
    holdoff : int
        Steps without alarms at the start and after each alarm.
    fast, slow : float
        The two averages' factors.
    floor : float
        Absolute E^2 level below which the running level is not taken.
    growth : float
        Once armed, a sample enters the level at most this many times the level.
    """

    def __init__(self, threshold: float = DEFAULT_THRESHOLD["td"], holdoff: int = 500, fast: float = 0.9,
                 slow: float = 0.995, floor: float = 1e-12, growth: float = 2.0):
        super().__init__(threshold, holdoff, floor, slow, growth=growth)
        if not 0 <= fast < slow < 1:
            raise ConfigError(f"TD detector needs 0 <= fast < slow < 1, got {fast!r}, {slow!r}")
        self.fast = float(fast)
        self.short = None

    def update(self, xd=None, xd_next=None, td=None) -> bool:
        """One sample: True when a switch is detected (it takes effect before the next step).

        Parameters
        ----------
        xd, xd_next : array_like, optional
            Unused (the interface of every detector).
        td : float, optional
            The step's TD error; None or non-finite: the sample is skipped.

        Returns
        -------
        bool
        """
        if td is None or not math.isfinite(td):
            self.k += 1
            return False
        s = float(td) ** 2
        self.short = s if self.short is None else self.fast * self.short + (1.0 - self.fast) * s
        fire = self._observe(self.short)
        if fire:
            self.short = None
        return fire


def make_detector(config, n: int):
    """The detector a :class:`~lhl_mujoco.core.config.ControllerConfig` asks for, or None ('given').

    Parameters
    ----------
    config : ControllerConfig
        Its ``switch_detect``, ``switch_threshold`` and ``switch_holdoff``.
    n : int
        The state size.

    Returns
    -------
    ReferenceChangeDetector, TDSurgeDetector or None
    """
    kind = config.switch_detect
    if kind == "given":
        return None
    thr = config.switch_threshold or DEFAULT_THRESHOLD[kind]
    if kind == "reference":
        return ReferenceChangeDetector(n, thr, config.switch_holdoff)
    if kind == "td":
        return TDSurgeDetector(thr, config.switch_holdoff)
    raise ConfigError(f"unknown switch detector {kind!r}")


def score_detections(given, detected, tolerance: int = DEFAULT_TOLERANCE) -> dict:
    """Match detected switch steps to the given ones.

    Parameters
    ----------
    given : sequence of int
        The schedule's switch steps (the first step of each new task).
    detected : sequence of int
        The steps at which a detected switch took effect.
    tolerance : int
        A detection counts for a given switch s if it lies in [s, s + tolerance) and before the next
        given switch.

    Returns
    -------
    dict
        ``delays`` (one per given switch, None where missed), ``missed``, ``false_alarms`` (the
        unmatched detections), ``n_given``, ``n_detected``, ``mean_delay`` and ``max_delay`` (steps,
        over the switches found; None if none was).
    """
    g = sorted(int(v) for v in given)
    d = sorted(int(v) for v in detected)
    used = set()
    delays = []
    for i, s in enumerate(g):
        stop = min(s + int(tolerance), g[i + 1] if i + 1 < len(g) else s + int(tolerance))
        hit = next((j for j, v in enumerate(d) if j not in used and s <= v < stop), None)
        if hit is None:
            delays.append(None)
        else:
            used.add(hit)
            delays.append(d[hit] - s)
    found = [v for v in delays if v is not None]
    return {"delays": delays, "missed": sum(v is None for v in delays),
            "false_alarms": [v for j, v in enumerate(d) if j not in used], "n_given": len(g), "n_detected": len(d),
            "mean_delay": float(np.mean(found)) if found else None, "max_delay": int(max(found)) if found else None}
