"""The classical reference controller: regulated pure pursuit along the CD-GRP plan.

What it knows. The plan polyline the environment holds (``env.plan_xy``, replaced on
every replan), the robot's true pose and velocity (``env.robot_pose``,
``env.robot_velocity``), the map it was planned on (obstacle cells, slope-lethal cells
and the map's edge, from ``env.spec_.costmap``), the vessels' positions and velocities
(``env.vessel_states``, as an AIS feed would give them) and the observation (forward
speed, lidar, domain under the robot, next waypoints' domains, mode state, terrain
probes). A learned policy sees only the observation: this is a privileged, hand-tuned
baseline, meant to show that every benchmark is solvable and how far a classical
pipeline gets, not a competitor under the same information.

Per plan (at reset and after every replan):

0. **Clearance smoother.** Interior plan vertices closer than ``path_clearance`` to an
   obstacle cell are pushed away from its nearest point and lightly smoothed, a vertex
   moving only where its clearance grows (or stays at the target) and never into a
   forbidden cell, ``smooth_iterations`` times. The grid plan hugs obstacles at one cell
   (0.25 m from a pier at 0.5 m cells; the hull is 0.42 m wide), the smoothed path keeps
   off them where there is room and runs down the middle of gaps.

Per control step (20 Hz):

1. **Projection.** The robot's position is projected on the path inside a window around
   the previous projection (``search_behind`` .. ``search_ahead`` metres of arc), so a path
   that folds back near itself cannot make the projection jump.
2. **Look-ahead point.** At arc length ``s + L`` with
   ``L = clip(lookahead_min + lookahead_gain |u|, lookahead_min, lookahead_max)`` (``u``
   the measured forward speed), clipped to the end of the path; then shortened (down to
   ``chord_min_lookahead``) until the straight chord from the robot to it keeps
   ``min(chord_clearance, the path's own clearance there, the robot's clearance now)``
   from obstacle cells and crosses no forbidden cell, so pure pursuit's corner cutting
   cannot take the hull into a pier's corner or onto a lethal slope.
3. **Pure pursuit.** With the look-ahead point at ``(x_b, y_b)`` in the body frame and
   ``d`` its distance, the curvature of the arc through it is ``kappa = 2 y_b / d^2`` and
   the turn-rate command is ``omega = u_eff kappa``, ``u_eff = max(|u|, min_turn_speed)``,
   multiplied by ``water_turn_gain`` while the robot swims (the paddles' differential
   thrust turns the hull about a third as fast as the tracks on the ground); normalised
   by the robot's ``turn_rate_max``. If the look-ahead point lies more than
   ``rotate_angle`` off the heading the robot turns on the spot (``v = 0``,
   ``omega = +-rotate_rate``).
4. **Speed schedule** (regulated pure pursuit, Macenski et al. 2023).
   ``a_v = cruise(domain) * min(f_turn, f_preview, f_zone, f_goal, f_obstacle, f_prox)``:

   * ``f_turn``: lateral acceleration ``v^2 |kappa| <= lateral_accel`` (m/s^2), and
     ``cos`` of the heading error;
   * ``f_preview``: ``cos`` of the path's heading change over the next
     ``preview_distance`` metres (slows before a sharp corner), floored at
     ``preview_min``;
   * ``f_zone``: ``transition_speed`` in the transition zone, while the mode is
     reconfiguring, and within ``transition_slow_distance`` of a waypoint in another
     domain;
   * ``f_goal``: linear from ``goal_min_speed`` at the goal to 1 at ``goal_slow_radius``;
   * ``f_obstacle``: from the lidar sector of half-width ``obstacle_sector`` ahead:
     1 beyond ``obstacle_slow`` metres of clearance (range minus the hull's half
     length), ``obstacle_min_speed`` at ``obstacle_stop``, linear between (the same
     proximity adds ``obstacle_steer`` times a turn away from the nearer side; off by
     default);
   * ``f_prox``: linear from ``proximity_min_speed`` at zero clearance of the robot's
     centre to 1 at ``proximity_distance``.
5. **Footprint window** (on the ground, near obstacles). The hull rectangle is swept
   along the command's constant-(v, omega) arc for ``footprint_horizon`` seconds; if it
   would touch an obstacle cell, the nearest command of a small (v, omega) lattice whose
   sweep stays clear is used, or the robot stops (a one-step dynamic window).
6. **Vessels.** Closest-approach prediction against every vessel within
   ``vessel_range`` over ``vessel_horizon`` seconds (vessels on straight courses, the
   robot on its present velocity for 1 s, then on the command's); when the command would
   come within the vessel's radius + the robot's circumscribed radius +
   ``vessel_margin``, the cheapest safe candidate of course offsets (0, +-30, +-60,
   +-90 deg) x speeds (1, 0.5, 0, -0.5) replaces it (static obstacles and forbidden cells
   on its first 3 s exclude a candidate), keeping to the side chosen before.
7. **Mode.** ``mode_control="auto"``: the environment's threshold rule selects the mode
   (the action is the command only). ``mode_control="agent"``: the controller requests the
   mode itself by ``mode_rule``: ``"env"`` (default) requests the environment's rule
   (the observation's ``rule_mode`` one-hot), so both settings drive the robot
   identically; ``"domain"`` the mode that suits the domain under the robot (the
   observation's ``domain`` one-hot: the environment's ``mode_rule=0``); ``"depth"`` engages the
   transition (climbing) mode as soon as the depth probe 1 m ahead reads shallower than
   the float depth plus ``shallow_margin``, before the tracks bear on the slope, and
   keeps it over the shore band (no earlier out of it than the domain rule).

Deterministic: no random source; the same episode gives the same actions.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Controller

__all__ = ["ReferenceController", "ReferenceParams"]

_WATER, _TRANSITION, _LAND = 0, 1, 2


@dataclass
class ReferenceParams:
    """Parameters of :class:`ReferenceController` (lengths in m, speeds normalised to
    ``[0, 1]`` unless stated)."""

    lookahead_min: float = 0.8
    """Shortest look-ahead distance (m), at rest."""
    lookahead_gain: float = 1.0
    """Look-ahead growth with the forward speed (s): ``L = lookahead_min + gain |u|``."""
    lookahead_max: float = 2.5
    """Longest look-ahead distance (m)."""
    search_ahead: float = 5.0
    """Projection window ahead of the previous projection (m of arc)."""
    search_behind: float = 2.0
    """Projection window behind the previous projection (m of arc)."""
    cruise_land: float = 1.0
    """Cruise command on land (fraction of ``track_speed_max``)."""
    cruise_water: float = 1.0
    """Cruise command afloat (full paddle thrust: the swim speed is the physics' limit)."""
    transition_speed: float = 0.5
    """Speed factor in the transition zone, while reconfiguring and before a domain change."""
    transition_slow_distance: float = 1.5
    """Distance (m) to the next waypoint in another domain below which ``transition_speed`` applies."""
    lateral_accel: float = 1.2
    """Lateral acceleration bound (m/s^2) that sets the speed on a curve."""
    min_turn_speed: float = 0.3
    """Speed floor (m/s) in ``omega = u kappa``, so the robot steers from rest."""
    water_turn_gain: float = 2.5
    """Turn-command gain while afloat (the paddles' differential thrust turns weakly)."""
    rotate_angle: float = math.radians(75.0)
    """Heading error (rad) beyond which the robot turns on the spot."""
    rotate_rate: float = 1.0
    """Turn command of an on-the-spot turn (fraction of ``turn_rate_max``)."""
    preview_distance: float = 2.0
    """Plan length (m) after the look-ahead point whose heading change slows the robot."""
    preview_min: float = 0.35
    """Floor of the corner-preview speed factor."""
    goal_slow_radius: float = 2.0
    """Distance to the goal (m) below which the robot slows down."""
    goal_min_speed: float = 0.4
    """Speed factor at the goal."""
    obstacle_sector: float = math.radians(35.0)
    """Half-width (rad) of the lidar sector ahead used for the obstacle slow-down."""
    obstacle_slow: float = 1.2
    """Clearance (m) ahead below which the robot slows down."""
    obstacle_stop: float = 0.25
    """Clearance (m) ahead at which the speed reaches ``obstacle_min_speed``."""
    obstacle_min_speed: float = 0.25
    """Speed factor at ``obstacle_stop`` clearance."""
    obstacle_steer: float = 0.0
    """Gain of the turn away from the nearer side when an obstacle is close (0: off)."""
    chord_clearance: float = 0.40
    """Clearance (m) from obstacle cells that the straight chord to the look-ahead point
    must keep (or the plan's own clearance there, if smaller); the look-ahead shrinks
    until it does, so the robot does not cut corners into obstacles or lethal cells."""
    chord_step: float = 0.1
    """Sample spacing (m) along the chord for that check."""
    chord_min_lookahead: float = 0.3
    """Shortest look-ahead (m) the chord check may fall back to (below ``lookahead_min``):
    when the robot has drifted towards an obstacle it first steers back onto the path."""
    path_clearance: float = 0.45
    """Target clearance (m) of the followed path: plan vertices closer than this to an
    obstacle cell are pushed away from it where that increases their clearance (a simple
    clearance smoother, in the spirit of Nav2's constrained smoother), which centres the
    path in gaps narrower than twice this value."""
    smooth_iterations: int = 6
    """Iterations of the clearance push and (1, 2, 1) smoothing of the plan vertices."""
    proximity_distance: float = 0.6
    """Clearance (m) of the robot below which it slows down (regulated pure pursuit)."""
    proximity_min_speed: float = 0.5
    """Speed factor at zero clearance."""
    footprint_horizon: float = 1.0
    """Horizon (s) of the footprint check on the ground: the hull rectangle is swept along
    the arc of the command (constant v, omega); if it would touch an obstacle cell, the
    nearest command of a small (v, omega) lattice whose sweep stays clear replaces it (a
    one-step dynamic window). 0 disables it."""
    footprint_distance: float = 0.0
    """Least arc length (m) the footprint check sweeps, whatever the speed (0: the
    horizon alone decides; longer sweeps block more of the narrow BARN gaps)."""
    footprint_margin: float = 0.0
    """Margin (m) added to the hull's half length and half width in the footprint check."""
    vessel_horizon: float = 12.0
    """Prediction horizon (s) of the vessel check (0 disables vessel avoidance)."""
    vessel_range: float = 15.0
    """Vessels farther than this (m, edge to centre) are ignored."""
    vessel_margin: float = 0.6
    """Separation (m) kept beyond the vessel's radius plus the robot's circumscribed radius."""
    swim_speed: float = 0.46
    """Forward speed (m/s) afloat at full command (the preset's paddle equilibrium), used to
    predict the robot's motion in the vessel check."""
    heading_gain: float = 1.5
    """Turn command per radian of heading error during an avoidance manoeuvre."""
    mode_rule: str = "env"
    """Mode rule with ``mode_control="agent"``: ``"env"`` (the environment's rule, from the
    observation's ``rule_mode`` one-hot), ``"domain"`` (the mode that suits the domain
    under the robot: the environment's ``mode_rule=0``) or ``"depth"`` (transition as soon as
    the sensed depth 1 m ahead falls below the float depth plus ``shallow_margin``, back
    to water once both probes read deeper than that, land on dry ground with dry ground
    ahead beyond the shore band: the climbing gear is engaged before the tracks touch the
    slope and kept over the wet foreshore)."""
    shallow_margin: float = 0.1
    """Depth margin (m) of the ``"depth"`` mode rule."""

    def validate(self) -> None:
        """Raises ValueError naming the first bad field."""
        if self.mode_rule not in ("env", "domain", "depth"):
            raise ValueError(f"mode_rule: expected 'env', 'domain' or 'depth', got {self.mode_rule!r}")
        for f in dataclasses.fields(self):
            if f.name == "mode_rule":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"{f.name}: expected a finite number, got {v!r}")
            if v < 0:
                raise ValueError(f"{f.name}: must be >= 0, got {v!r}")
        if not 0 < self.lookahead_min <= self.lookahead_max:
            raise ValueError("lookahead_min: need 0 < lookahead_min <= lookahead_max")
        for name in ("cruise_land", "cruise_water", "transition_speed", "rotate_rate", "preview_min",
                     "goal_min_speed", "obstacle_min_speed"):
            if getattr(self, name) > 1:
                raise ValueError(f"{name}: a speed factor in [0, 1], got {getattr(self, name)!r}")
        if not 0 < self.rotate_angle <= math.pi:
            raise ValueError(f"rotate_angle: expected (0, pi], got {self.rotate_angle!r}")
        if self.obstacle_slow <= self.obstacle_stop:
            raise ValueError("obstacle_slow: must exceed obstacle_stop")
        if self.lateral_accel <= 0 or self.search_ahead <= 0:
            raise ValueError("lateral_accel and search_ahead: must be > 0")


class ReferenceController(Controller):
    """Pure pursuit along the CD-GRP plan with speed scheduling (module docstring).

    Args:
        params: a :class:`ReferenceParams` (default: its documented defaults).
        **overrides: any :class:`ReferenceParams` field, e.g. ``lookahead_max=3.0``.

    Example:
        >>> import gymnasium as gym, cdhssrl.envs
        >>> env = gym.make("cdhssrl/LandNav-v0", dynamics="planar")
        >>> ctrl = ReferenceController()
        >>> obs, _ = env.reset(options={"episode": 9})
        >>> ctrl.reset(env)
        >>> ctrl.act(obs).shape
        (2,)
    """

    def __init__(self, params: ReferenceParams | None = None, **overrides: Any) -> None:
        super().__init__()
        if params is not None and not isinstance(params, ReferenceParams):
            raise TypeError(f"params: expected ReferenceParams, got {type(params).__name__}")
        p = dataclasses.replace(params) if params is not None else ReferenceParams()
        names = {f.name for f in dataclasses.fields(ReferenceParams)}
        for key, value in overrides.items():
            if key not in names:
                raise TypeError(f"unknown ReferenceParams field {key!r}")
            setattr(p, key, value)
        p.validate()
        self.params = p
        self._plan: np.ndarray | None = None
        self._plan_src: np.ndarray | None = None
        self._cum = np.zeros(1)
        self._s = 0.0
        self._layout: dict[str, slice] = {}
        self._beam_angle = np.zeros(0)
        self.last: dict[str, float] = {}

    # ------------------------------------------------------------------ episode
    def reset(self, env: Any) -> None:
        super().reset(env)
        self._layout = self.env.obs_layout
        n = self._layout["lidar"].stop - self._layout["lidar"].start
        # Lidar beams over 360 deg counter-clockwise from the tail (sensors.hpp).
        ang = -math.pi + 2.0 * math.pi * np.arange(n) / n
        self._beam_angle = np.arctan2(np.sin(ang), np.cos(ang))
        rp = self.env.robot_params
        self._v_max = float(rp.track_speed_max)
        self._w_max = float(rp.turn_rate_max)
        self._half_length = 0.5 * float(rp.hull_length)
        self._hull_l, self._hull_w = float(rp.hull_length), float(rp.hull_width)
        self._circ_radius = math.hypot(0.5 * float(rp.hull_length), 0.5 * float(rp.hull_width))
        # Map knowledge for the chord check: obstacle cell centres and slope-lethal cells.
        spec = self.env.spec_
        g = spec.costmap.geometry
        self._res, self._x0, self._y0 = float(g.resolution), float(g.x0), float(g.y0)
        self._nx, self._ny = g.nx, g.ny
        # The map's obstacles, except the ring of border cells the environment's cost map
        # walls off: that is the map's edge, which only the robot's centre must not cross
        # (a forbidden cell, not a wall). World obstacles on the border stay obstacles.
        ring = np.zeros((g.ny, g.nx), dtype=bool)
        ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
        world = np.asarray(spec.terrain.obstacles) != 0
        obs_cells = np.argwhere((np.asarray(spec.costmap.terrain.obstacles) != 0) & ~(ring & ~world))
        self._obs_xy = np.column_stack([self._x0 + (obs_cells[:, 1] + 0.5) * self._res,
                                        self._y0 + (obs_cells[:, 0] + 0.5) * self._res])
        self._forbidden = ((np.asarray(spec.costmap.lethal_reasons) & 2) != 0) | ring
        self._plan = None
        self._plan_src = None
        self._avoid_side = 0.0
        self._float_depth = float(rp.float_depth())
        self._mode_target: int | None = None
        self._sync_plan()

    def _sync_plan(self) -> None:
        plan = self.env.plan_xy
        if plan is self._plan_src:
            return
        self._plan = plan
        if plan is None or len(plan) == 0:
            self._cum = np.zeros(1)
        else:
            seg = np.hypot(*np.diff(plan, axis=0).T) if len(plan) > 1 else np.zeros(0)
            self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self._s = 0.0  # a (re)plan starts at the robot: project from its beginning
        if plan is not None and len(plan) > 2 and len(self._obs_xy):
            self._plan = self._smooth(np.array(plan, dtype=np.float64))
            seg = np.hypot(*np.diff(self._plan, axis=0).T)
            self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self._plan_src = plan
        has_plan = self._plan is not None and len(self._plan) > 0
        self._plan_clear = self._clearance(self._plan) if has_plan else np.zeros(0)

    def _nearest_obstacle(self, pts: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clearance and nearest obstacle-square point of each point (obs non-empty)."""
        h = 0.5 * self._res
        q = np.clip(pts[:, None, :], obs[None, :, :] - h, obs[None, :, :] + h)
        d = np.hypot(*(pts[:, None, :] - q).transpose(2, 0, 1))
        k = d.argmin(axis=1)
        i = np.arange(len(pts))
        return d[i, k], q[i, k]

    def _smooth(self, path: np.ndarray) -> np.ndarray:
        """Pushes vertices away from obstacles up to ``path_clearance`` and smooths lightly;
        a vertex only moves where its clearance grows (or stays at the target) and it does
        not enter a slope-lethal cell. First and last vertices stay."""
        p = self.params
        lo, hi = path.min(axis=0) - 2.0, path.max(axis=0) + 2.0
        obs = self._obs_xy
        obs = obs[(obs[:, 0] > lo[0]) & (obs[:, 0] < hi[0]) & (obs[:, 1] > lo[1]) & (obs[:, 1] < hi[1])]
        if len(obs) == 0:
            return path
        target = p.path_clearance
        inner = slice(1, len(path) - 1)
        for _ in range(int(p.smooth_iterations)):
            c, q = self._nearest_obstacle(path[inner], obs)
            away = path[inner] - q
            norm = np.hypot(away[:, 0], away[:, 1])
            push = np.where((c < target) & (norm > 1e-9), np.minimum(target - c, 0.5 * self._res), 0.0)
            cand = path[inner] + away / np.maximum(norm, 1e-9)[:, None] * push[:, None]
            # (1, 2, 1) smoothing of the pushed vertices.
            full = path.copy()
            full[inner] = cand
            smooth = full.copy()
            smooth[inner] = 0.25 * full[:-2] + 0.5 * full[inner] + 0.25 * full[2:]
            keep = np.minimum(c, target) - 1e-9
            c_s, _ = self._nearest_obstacle(smooth[inner], obs)
            c_c, _ = self._nearest_obstacle(cand, obs)
            ok_s = (c_s >= keep) & ~self._in_forbidden(smooth[inner])
            ok_c = (c_c >= keep) & ~self._in_forbidden(cand)
            path[inner] = np.where(ok_s[:, None], smooth[inner], np.where(ok_c[:, None], cand, path[inner]))
        return path

    def _clearance(self, pts: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Distance (m) from points to the nearest point of an obstacle cell (inf: none)."""
        obs = self._obs_xy if near is None else near
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if len(obs) == 0:
            return np.full(len(pts), np.inf)
        h = 0.5 * self._res
        out = np.empty(len(pts))
        for k in range(0, len(pts), 256):  # bounded memory on long plans
            p = pts[k:k + 256]
            dx = np.maximum(np.abs(p[:, None, 0] - obs[None, :, 0]) - h, 0.0)
            dy = np.maximum(np.abs(p[:, None, 1] - obs[None, :, 1]) - h, 0.0)
            out[k:k + 256] = np.sqrt(dx * dx + dy * dy).min(axis=1)
        return out

    def _in_forbidden(self, pts: np.ndarray) -> np.ndarray:
        ix = np.clip(((pts[:, 0] - self._x0) // self._res).astype(int), 0, self._nx - 1)
        iy = np.clip(((pts[:, 1] - self._y0) // self._res).astype(int), 0, self._ny - 1)
        return self._forbidden[iy, ix]

    def _lookahead(self, x: float, y: float, look: float) -> tuple[float, float]:
        """The longest look-ahead <= ``look`` whose chord keeps clear; and the robot's clearance."""
        p = self.params
        reach = look + 1.0
        obs = self._obs_xy
        if len(obs):
            near = obs[(np.abs(obs[:, 0] - x) < reach) & (np.abs(obs[:, 1] - y) < reach)]
        else:
            near = obs
        robot_clear = float(self._clearance(np.array([[x, y]]), near)[0]) if len(near) else math.inf
        cands = np.arange(look, min(p.chord_min_lookahead, look) - 1e-9, -max(p.chord_step * 2, 0.1))
        if len(cands) == 0:
            cands = np.array([look])
        cum = self._cum
        best_L, best_c = float(cands[-1]), -math.inf
        for L in cands:
            target = self._point_at(self._s + L)
            n = max(int(math.hypot(target[0] - x, target[1] - y) / p.chord_step), 1)
            t = np.linspace(0.0, 1.0, n + 1)[1:]
            pts = np.column_stack([x + t * (target[0] - x), y + t * (target[1] - y)])
            if self._forbidden.any() and self._in_forbidden(pts).any():
                continue
            if len(near):
                # The plan's own clearance over the same arc: the chord may come no closer.
                i0 = int(np.searchsorted(cum, self._s, side="right")) - 1
                i1 = int(np.searchsorted(cum, self._s + L, side="right"))
                plan_clear = float(self._plan_clear[max(i0, 0):max(i1 + 1, i0 + 2)].min())
                # Nor closer than the robot already is (it may be squeezed in a gap).
                need = min(p.chord_clearance, plan_clear, robot_clear) - 1e-6
                c = float(self._clearance(pts, near).min())
                if c < need:
                    if c > best_c:
                        best_L, best_c = float(L), c
                    continue
            return float(L), robot_clear
        return best_L, robot_clear

    def _project(self, x: float, y: float) -> None:
        plan, cum, p = self._plan, self._cum, self.params
        if plan is None or len(plan) < 2:
            return
        lo, hi = self._s - p.search_behind, self._s + p.search_ahead
        i0 = max(int(np.searchsorted(cum, lo, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(cum, hi, side="right")), len(plan) - 1)
        a, b = plan[i0:i1], plan[i0 + 1:i1 + 1]
        d = b - a
        L2 = np.maximum((d * d).sum(axis=1), 1e-12)
        t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / L2, 0.0, 1.0)
        q = a + t[:, None] * d
        dist2 = (q[:, 0] - x) ** 2 + (q[:, 1] - y) ** 2
        s = cum[i0:i1] + t * np.sqrt(L2)
        dist2 = np.where((s >= lo) & (s <= hi), dist2, np.inf)
        k = int(np.argmin(dist2))
        if math.isfinite(dist2[k]):
            self._s = float(s[k])

    def _point_at(self, s: float) -> np.ndarray:
        plan, cum = self._plan, self._cum
        assert plan is not None
        s = min(max(s, 0.0), float(cum[-1]))
        return np.array([np.interp(s, cum, plan[:, 0]), np.interp(s, cum, plan[:, 1])])

    # ------------------------------------------------------------------ footprint
    def _footprint_hits(self, poses: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """For each pose (m, 3), whether the hull rectangle overlaps an obstacle square
        (separating axes: the two body axes and the two grid axes)."""
        p = self.params
        hl = 0.5 * self._hull_l + p.footprint_margin
        hw = 0.5 * self._hull_w + p.footprint_margin
        h = 0.5 * self._res
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        dx = obs[None, :, 0] - poses[:, 0:1]
        dy = obs[None, :, 1] - poses[:, 1:2]
        ac, as_ = np.abs(c), np.abs(s)
        # grid axes
        hit = (np.abs(dx) < h + hl * ac + hw * as_) & (np.abs(dy) < h + hl * as_ + hw * ac)
        # body axes: the square's half-extent on them is h (|cos| + |sin|)
        xb, yb = c * dx + s * dy, -s * dx + c * dy
        he = h * (ac + as_)
        hit &= (np.abs(xb) < hl + he) & (np.abs(yb) < hw + he)
        return hit.any(axis=1)

    def _sweep(self, x: float, y: float, yaw: float, a_v: np.ndarray, a_w: np.ndarray,
               obs: np.ndarray) -> np.ndarray:
        """Whether each command's constant-(v, omega) sweep hits an obstacle (k,).

        The sweep covers ``footprint_horizon`` seconds of the command, but at least
        ``footprint_distance`` metres of its arc (a slow command must not look safe just
        because it goes nowhere in the horizon); a turn on the spot sweeps its rotation
        over the horizon."""
        p = self.params
        v = (a_v * self._v_max)[:, None]
        w = (a_w * self._w_max)[:, None]
        speed = np.abs(v)
        reach = np.maximum(speed * p.footprint_horizon, 1e-9)
        stretch = np.where(speed > 1e-6, np.maximum(1.0, p.footprint_distance / reach), 1.0)
        t = np.linspace(0.1, 1.0, int(round(p.footprint_horizon / 0.1)))[None, :] * p.footprint_horizon * stretch
        th = yaw + w * t
        small = np.abs(w) < 1e-6
        wsafe = np.where(small, 1.0, w)
        px = np.where(small, x + v * t * math.cos(yaw), x + v / wsafe * (np.sin(th) - math.sin(yaw)))
        py = np.where(small, y + v * t * math.sin(yaw), y - v / wsafe * (np.cos(th) - math.cos(yaw)))
        poses = np.stack([px, py, th], axis=-1).reshape(-1, 3)
        return self._footprint_hits(poses, obs).reshape(len(a_v), -1).any(axis=1)

    def _footprint_window(self, x: float, y: float, yaw: float, a_v: float, a_w: float) -> tuple[float, float]:
        obs = self._obs_xy
        reach = self.params.footprint_horizon * self._v_max + 1.0
        obs = obs[(np.abs(obs[:, 0] - x) < reach) & (np.abs(obs[:, 1] - y) < reach)]
        if len(obs) == 0:
            return a_v, a_w
        if not self._sweep(x, y, yaw, np.array([a_v]), np.array([a_w]), obs)[0]:
            return a_v, a_w
        vs = np.array([a_v, 0.75 * a_v, 0.5 * a_v, 0.0])
        ws = np.clip(a_w + np.array([0.0, 0.15, -0.15, 0.3, -0.3, 0.6, -0.6, 1.0, -1.0]), -1.0, 1.0)
        V, W = (g.ravel() for g in np.meshgrid(vs, ws, indexing="ij"))
        hits = self._sweep(x, y, yaw, V, W, obs)
        cost = np.abs(W - a_w) + 1.5 * np.abs(V - a_v)
        if (~hits).any():
            k = int(np.argmin(np.where(hits, np.inf, cost)))
            return float(V[k]), float(W[k])
        return 0.0, a_w  # nothing clear: stop, keep turning towards the path

    # ------------------------------------------------------------------ vessels
    _HEADINGS = np.radians([0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0])
    _SPEEDS = np.array([1.0, 0.5, 0.0, -0.5])

    def _avoid_vessels(self, vs: np.ndarray, x: float, y: float, yaw: float, course: float, a_v: float,
                       a_w: float, swimming: bool) -> tuple[float, float, bool]:
        """Velocity-obstacle style check against vessels on straight courses.

        The robot's motion under a candidate (course offset, speed) is predicted as its
        present velocity for ``tau`` seconds, then the candidate velocity; each vessel as
        its present velocity. The nominal command stands if its closest approach keeps
        the separation; otherwise the cheapest safe candidate (least course change and
        slow-down, static obstacles checked along its first 3 s) replaces it, or, if none
        is safe, the one with the largest worst-case separation.
        """
        p = self.params
        rel = vs[:, :2] - np.array([x, y])
        near = np.hypot(rel[:, 0], rel[:, 1]) - vs[:, 5] < p.vessel_range
        if not near.any():
            return a_v, a_w, False
        vs = vs[near]
        u_full = p.swim_speed if swimming else self._v_max
        v_now = np.array(self.env.robot_velocity)
        tau = 1.0
        t = np.arange(0.0, p.vessel_horizon + 1e-9, 0.25)
        need = vs[:, 5] + self._circ_radius + p.vessel_margin  # (k,)
        q = vs[None, :, :2] + t[:, None, None] * vs[None, :, 2:4]  # (T, k, 2)

        def separation(vel: np.ndarray) -> np.ndarray:
            """Worst (least) separation minus the need, per candidate velocity (m, 2)."""
            tt = t[:, None, None]
            pos = (np.array([x, y])[None, None, :] + np.minimum(tt, tau) * v_now[None, None, :]
                   + np.maximum(tt - tau, 0.0) * vel[None, :, :])  # (T, m, 2)
            d = np.hypot(*(pos[:, :, None, :] - q[:, None, :, :]).transpose(3, 0, 1, 2))  # (T, m, k)
            return (d - need[None, None, :]).min(axis=(0, 2))

        nominal_speed = max(a_v, 0.0) * u_full
        nominal = np.array([[nominal_speed * math.cos(yaw), nominal_speed * math.sin(yaw)]])
        if separation(nominal)[0] >= 0.0:
            self._avoid_side = 0.0
            return a_v, a_w, False
        H, S = np.meshgrid(self._HEADINGS, self._SPEEDS, indexing="ij")
        H, S = H.ravel(), S.ravel()
        heading = course + H
        vel = np.column_stack([S * u_full * np.cos(heading), S * u_full * np.sin(heading)])
        sep = separation(vel)
        cost = np.abs(H) + 0.8 * (1.0 - S)
        # Hysteresis: keep to the side chosen on the previous step (no S-shaped dithering).
        if self._avoid_side != 0.0:
            cost += 0.6 * (np.sign(H) == -self._avoid_side)
        # Static obstacles and forbidden cells (the map's edge included) along the first
        # 3 s of each candidate: a hard constraint unless every candidate violates it.
        blocked = np.zeros(len(H), dtype=bool)
        for j in range(len(H)):
            if S[j] == 0.0:
                continue
            end = np.array([x, y]) + vel[j] * 3.0
            pts = np.linspace([x, y], end, 8)[1:]
            blocked[j] = bool(self._in_forbidden(pts).any()) or bool(
                len(self._obs_xy) and self._clearance(pts).min() < self._circ_radius)
        if blocked.all():
            blocked[:] = False
        safe = (sep >= 0.0) & ~blocked
        if safe.any():
            j = int(np.argmin(np.where(safe, cost, np.inf)))
        else:
            j = int(np.argmax(np.where(blocked, -np.inf, sep - 0.1 * cost)))
        if H[j] != 0.0:
            self._avoid_side = float(np.sign(H[j]))
        err = math.remainder(heading[j] - yaw, 2.0 * math.pi)
        gain = p.heading_gain * (p.water_turn_gain if swimming else 1.0)
        new_w = min(max(gain * err, -1.0), 1.0)
        cruise = p.cruise_water if swimming else p.cruise_land
        return float(S[j] * cruise), float(new_w), True

    # ------------------------------------------------------------------ control law
    def act(self, obs: np.ndarray) -> Any:
        o = self._check_bound(obs)
        p, L = self.params, self._layout
        self._sync_plan()
        x, y, yaw = self.env.robot_pose
        u = float(o[L["body_velocity"]][0]) * self._v_max
        domain = int(np.argmax(o[L["domain"]]))
        mode_state = o[L["mode"]]
        reconfiguring = float(mode_state[3]) > 0.0
        swimming = domain == _WATER
        goal_xy = self.env.spec_.goal

        if self._plan is None or len(self._plan) < 2:
            target = np.asarray(goal_xy, dtype=np.float64)
            preview = 0.0
            robot_clear = math.inf
        else:
            self._project(x, y)
            look = min(max(p.lookahead_min + p.lookahead_gain * abs(u), p.lookahead_min), p.lookahead_max)
            look, robot_clear = self._lookahead(x, y, look)
            target = self._point_at(self._s + look)
            # Heading change of the plan after the look-ahead point (corner preview).
            far = self._point_at(self._s + look + p.preview_distance)
            h1 = math.atan2(target[1] - y, target[0] - x)
            h2 = math.atan2(far[1] - target[1], far[0] - target[0]) if np.hypot(*(far - target)) > 1e-6 else h1
            preview = abs(math.remainder(h2 - h1, 2.0 * math.pi))
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = target[0] - x, target[1] - y
        xb, yb = c * dx + s * dy, -s * dx + c * dy
        d2 = max(xb * xb + yb * yb, 1e-9)
        alpha = math.atan2(yb, xb)
        kappa = 2.0 * yb / d2

        # Lidar: clearance ahead and the nearer side.
        ranges = o[L["lidar"]] * self.env._params.lidar_range
        ahead = np.abs(self._beam_angle) <= p.obstacle_sector
        clear = float(ranges[ahead].min()) - self._half_length if ahead.any() else math.inf
        if clear < p.obstacle_slow:
            f_obs = p.obstacle_min_speed + (1.0 - p.obstacle_min_speed) * min(
                max((clear - p.obstacle_stop) / (p.obstacle_slow - p.obstacle_stop), 0.0), 1.0)
        else:
            f_obs = 1.0

        if abs(alpha) > p.rotate_angle:
            a_v = 0.0
            a_w = math.copysign(p.rotate_rate, alpha)
        else:
            cruise = p.cruise_water if swimming else p.cruise_land
            f_turn = max(math.cos(alpha), 0.0)
            if abs(kappa) > 1e-9:
                f_turn = min(f_turn, math.sqrt(p.lateral_accel / abs(kappa)) / self._v_max)
            f_prev = max(math.cos(min(preview, math.pi / 2)), p.preview_min)
            f_zone = 1.0
            wps = o[L["waypoints"]].reshape(-1, 5)
            nxt = wps[0]
            next_dom = int(np.argmax(nxt[2:5]))
            next_dist = math.hypot(nxt[0], nxt[1]) * self.env._params.waypoint_scale
            if (domain == _TRANSITION or reconfiguring
                    or (next_dom != domain and next_dist < p.transition_slow_distance)):
                f_zone = p.transition_speed
            gdist = math.hypot(goal_xy[0] - x, goal_xy[1] - y)
            f_goal = min(1.0, p.goal_min_speed + (1.0 - p.goal_min_speed) * gdist / p.goal_slow_radius)
            f_prox = 1.0
            if robot_clear < p.proximity_distance:
                f_prox = p.proximity_min_speed + (1.0 - p.proximity_min_speed) * robot_clear / p.proximity_distance
            a_v = cruise * min(f_turn, f_prev, f_zone, f_goal, f_obs, f_prox)
            u_eff = max(abs(u), p.min_turn_speed)
            omega = u_eff * kappa * (p.water_turn_gain if swimming else 1.0)
            a_w = omega / self._w_max
            if p.obstacle_steer > 0.0 and clear < p.obstacle_slow:
                left = ranges[(self._beam_angle > 0) & (self._beam_angle <= 2 * p.obstacle_sector)].min()
                right = ranges[(self._beam_angle < 0) & (self._beam_angle >= -2 * p.obstacle_sector)].min()
                push = p.obstacle_steer * (1.0 - max(clear, 0.0) / p.obstacle_slow)
                a_w += push if left > right else -push
        if p.footprint_horizon > 0 and not swimming and len(self._obs_xy) and robot_clear < 1.0:
            a_v, a_w = self._footprint_window(x, y, yaw, a_v, a_w)
        avoiding = False
        if p.vessel_horizon > 0:
            vs = self.env.vessel_states
            if len(vs):
                a_v, a_w, avoiding = self._avoid_vessels(vs, x, y, yaw, yaw + alpha, a_v, a_w, swimming)
        a_w = min(max(a_w, -1.0), 1.0)
        a_v = min(max(a_v, -1.0), 1.0)
        # Diagnostics of the last step (not part of the interface).
        self.last = {"avoiding": float(avoiding), "s": self._s, "look": float(math.hypot(dx, dy)),
                     "robot_clearance": robot_clear, "alpha": alpha, "kappa": kappa, "clearance": clear,
                     "a_v": a_v, "a_w": a_w}
        command = np.array([a_v, a_w], dtype=np.float32)
        if self.mode_control == "agent":
            return {"mode": self._mode_request(o, domain), "command": command}
        return command

    def _mode_request(self, o: np.ndarray, domain: int) -> int:
        """The mode to request with ``mode_control="agent"`` (see ``mode_rule``)."""
        if self.params.mode_rule == "env" and "rule_mode" in self._layout:
            return int(np.argmax(o[self._layout["rule_mode"]]))
        if self.params.mode_rule in ("env", "domain"):  # an observation without rule_mode: the domain
            return domain
        # "depth": from the sensed depth here and 1 m ahead (the observation's terrain probes).
        terr = o[self._layout["terrain"]] * self.env._params.depth_scale
        here, ahead = float(terr[0]), float(terr[2])
        fd = self._float_depth
        target = self._mode_target
        if target is None:
            target = int(np.argmax(o[self._layout["mode"]][:3]))
        if here >= fd:  # afloat (or about to be)
            if ahead < fd + self.params.shallow_margin:
                target = _TRANSITION  # the bottom comes up within the probe: climbing gear now
            elif here > fd + self.params.shallow_margin and ahead > fd + self.params.shallow_margin:
                target = _WATER
        elif here > 0.0:
            target = _TRANSITION  # the shallows
        else:  # dry ground: keep the climbing mode over the shore band (the domain rule's
            # transition zone: wet sand above the water line is wet soil, where land mode
            # keeps only half its traction) and while water lies ahead
            target = _TRANSITION if ahead > 0.0 or domain == _TRANSITION else _LAND
        self._mode_target = target
        return target
