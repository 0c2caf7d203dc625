"""Options of the hierarchical agent and their termination (paper Eq. 14 + threshold).

The options are the robot's physical modes: ``WATER`` (0), ``TRANSITION`` (1) and ``LAND``
(2). The environment runs with ``mode_control="agent"`` and executes, every control step,
``{"mode": o, "command": a_safe}`` with ``o`` the option in force.

Termination ``beta(s) in {0, 1}``, evaluated on the state ``s`` reached after every
environment step (and forced at episode start). The option in force ``o`` ends
(``beta = 1``) when any of these holds, checked in this order (the first gives the reason):

(a) ``"enter_transition"``: the robot ENTERED the transition region: the domain under the
    robot (the environment's true domain of the robot's cell) is ``transition`` now and
    was ``water`` or ``land`` before the step. Staying inside the transition region does
    not fire again; leaving it does not fire (a waypoint or the threshold does then).
(b) ``"waypoint"``: the robot reached a waypoint: the guidance's next-waypoint index
    (``EnvCore.next_waypoint``) increased during the step while the plan stayed the same
    object. A replan resets the index to 0: that is not a waypoint reached.
(c) ``"threshold"``: with ``p = pi_H(.|s)``, ``p[o] < termination_threshold * max(p)``:
    the high-level policy now prefers another option by more than the factor
    ``1 / termination_threshold``. ``termination_threshold`` is in ``(0, 1]`` (default
    0.5; the paper studies 0.3 .. 0.9). A higher threshold terminates more readily: at 1
    any option that is not (one of) the most probable ends at once.

(d) ``"timeout"`` (an extension, OFF by default, not in the paper): the option has run
    ``max_option_steps`` steps. ``None`` (default) keeps the paper's rule (a)-(c).

Plus ``"start"`` at the first step of an episode. At a termination ``pi_H`` picks the
next option at ``s`` (sampled during training, argmax in evaluation); it may pick the
same option again (a new option execution begins either way; a *switch* is counted only
when the option changes).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["LAND", "N_OPTIONS", "OPTION_NAMES", "REASONS", "TRANSITION", "WATER", "OptionTracker",
           "check_threshold", "termination_reason"]

WATER, TRANSITION, LAND = 0, 1, 2
N_OPTIONS = 3
OPTION_NAMES = ("water", "transition", "land")
#: Termination reasons (``None``: the option continues).
REASONS = ("start", "enter_transition", "waypoint", "threshold", "timeout")


def check_threshold(threshold: Any) -> float:
    """Validates ``termination_threshold`` (a number in ``(0, 1]``)."""
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.floating)):
        raise ValueError(f"termination_threshold: expected a number in (0, 1], got {threshold!r}")
    t = float(threshold)
    if not 0.0 < t <= 1.0:
        raise ValueError(f"termination_threshold: expected a number in (0, 1], got {threshold!r}")
    return t


def termination_reason(prev_domain: int, domain: int, prev_waypoint: int, waypoint: int, same_plan: bool,
                       probs: np.ndarray | None, option: int, threshold: float) -> str | None:
    """The termination rule of the module docstring for one step (``None``: continue).

    Args:
        prev_domain, domain: domain under the robot before and after the step (0, 1, 2).
        prev_waypoint, waypoint: next-waypoint index before and after the step.
        same_plan: whether the plan did not change during the step.
        probs: ``pi_H(.|s)`` at the new state (``None`` skips the threshold test).
        option: the option in force.
        threshold: ``termination_threshold`` in ``(0, 1]``.
    """
    if domain == TRANSITION and prev_domain in (WATER, LAND):
        return "enter_transition"
    if same_plan and waypoint > prev_waypoint:
        return "waypoint"
    if probs is not None and probs[option] < threshold * probs.max():
        return "threshold"
    return None


class OptionTracker:
    """Per-environment state of the termination rule (domain, waypoint index, plan).

    The training loop and the evaluation controller both use it, so the rule is the same
    code in both::

        tracker.reset(env)                      # after env.reset: termination "start"
        ... env.step(...)
        reason = tracker.step(env, probs, option)   # after each step
    """

    def __init__(self, threshold: float = 0.5, max_option_steps: int | None = None) -> None:
        self.threshold = check_threshold(threshold)
        if max_option_steps is not None and (isinstance(max_option_steps, bool) or not isinstance(
                max_option_steps, (int, np.integer)) or max_option_steps < 1):
            raise ValueError(f"max_option_steps: expected None or an integer >= 1, got {max_option_steps!r}")
        self.max_option_steps = None if max_option_steps is None else int(max_option_steps)
        self._k = 0
        self._domain = -1
        self._waypoint = 0
        self._plan: Any = None

    @staticmethod
    def _read(env: Any) -> tuple[int, int, Any]:
        base = getattr(env, "unwrapped", env)
        # _prev_domain: the env's true domain of the robot's cell after the last step.
        return int(base._prev_domain), int(base._core.next_waypoint), base.plan_xy

    def reset(self, env: Any) -> str:
        self._domain, self._waypoint, self._plan = self._read(env)
        self._k = 0
        return "start"

    def step(self, env: Any, probs: np.ndarray | None, option: int) -> str | None:
        """The reason the option in force ends after this step (``None``: it continues);
        a returned reason starts the count of the next option's steps."""
        domain, waypoint, plan = self._read(env)
        reason = termination_reason(self._domain, domain, self._waypoint, waypoint, plan is self._plan,
                                    probs, option, self.threshold)
        self._domain, self._waypoint, self._plan = domain, waypoint, plan
        self._k += 1
        if reason is None and self.max_option_steps is not None and self._k >= self.max_option_steps:
            reason = "timeout"
        if reason is not None:
            self._k = 0
        return reason
