#!/usr/bin/env python3
"""What-if diagnostics for the reference controller: the benchmark with one physics or
cost-map assumption changed. These are NOT benchmark numbers: they size the effect of the
mismatches reported in docs/benchmarks.md ("Reference controller", "Why episodes fail").

Each option patches how the episodes are built, in this process only:

- ``--transition-traction X``: the transition (climbing) mode's traction efficiency on
  firm ground (preset 0.85; land mode has 1.0; on soil it is multiplied by the material's
  fin gain, docs/architecture.md "Commands and modes"), through the environment's
  ``robot`` argument (the cost map keeps the preset modes).
- ``--mud-to ID``: every mud cell (material 2) of the procedural worlds becomes material ID
  (1 = wet sand) before the cost map is built.
- ``--inscribed-radius R``: the cost map's lethal obstacle radius (preset 0.215 m, measured
  between cell centres).
- ``--close-gaps``: one-cell gaps between obstacle cells (and between obstacles and the map
  edge) are filled in the procedural worlds (a 3 x 3 morphological closing).
- ``--mode-rule depth``: the controller requests the mode itself (``mode_control="agent"``)
  with its depth look-ahead rule instead of the environment's domain rule.
- ``--mode-rule water_land``: the depth rule without the transition mode: water mode
  while afloat, land mode as soon as the depth rule would engage transition (the "water
  straight to land" rule).

Example:
    python benchmarks/reference_whatif.py --benchmark crossdomain --transition-traction 1.0
"""

from __future__ import annotations

import argparse
import collections
import sys

import numpy as np

import cdhssrl.envs.episodes as episodes_mod
from cdhssrl import scenarios
from cdhssrl.controllers import ReferenceController
from cdhssrl.envs.episodes import BENCHMARKS
from cdhssrl.evaluation import EVAL_SPLITS, episode_ids, evaluate
from cdhssrl.metrics import compute_metrics
from cdhssrl.morphology import dilate
from cdhssrl.sim import RobotParams
from cdhssrl.world import Terrain


def _patch_generate(mud_to: int | None, close_gaps: bool) -> None:
    original = scenarios.generate

    def generate(*args, **kwargs):
        scene = original(*args, **kwargs)
        t = scene.terrain
        mats = np.array(t.materials)
        obs = np.asarray(t.obstacles) != 0
        if close_gaps:
            padded = np.pad(obs, 1, constant_values=True)
            obs = (~dilate(~dilate(padded, 1), 1))[1:-1, 1:-1] | obs
        if mud_to is not None:
            mats[mats == 2] = mud_to
        scene.terrain = Terrain(np.ascontiguousarray(t.elevation), t.resolution, origin=tuple(t.origin),
                                water_level=float(t.water_level), materials=mats, obstacles=obs.astype(np.uint8))
        return scene

    scenarios.generate = generate


def _patch_costmap(inscribed_radius: float) -> None:
    original = episodes_mod.build_cost_map

    def build(terrain, **kwargs):
        kwargs.setdefault("inscribed_radius", inscribed_radius)
        kwargs.setdefault("inflation_radius", max(0.55, inscribed_radius + 0.1))
        return original(terrain, **kwargs)

    episodes_mod.build_cost_map = build


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--benchmark", default="crossdomain", choices=BENCHMARKS)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--split", default="test", choices=EVAL_SPLITS)
    ap.add_argument("--dynamics", default="ode", choices=("ode", "planar"))
    ap.add_argument("--transition-traction", type=float, default=None)
    ap.add_argument("--mud-to", type=int, default=None)
    ap.add_argument("--inscribed-radius", type=float, default=None)
    ap.add_argument("--close-gaps", action="store_true")
    ap.add_argument("--mode-rule", default=None, choices=("domain", "depth", "water_land"))
    args = ap.parse_args(argv)
    if args.mud_to is not None or args.close_gaps:
        _patch_generate(args.mud_to, args.close_gaps)
    if args.inscribed_radius is not None:
        _patch_costmap(args.inscribed_radius)
    env_kwargs = {}
    if args.transition_traction is not None:
        rp = RobotParams()
        modes = rp.modes
        modes[1].traction_efficiency = args.transition_traction
        rp.modes = modes
        env_kwargs["robot"] = rp
    ctrl_kwargs = {}
    if args.mode_rule is not None:
        env_kwargs["mode_control"] = "agent"
        ctrl_kwargs["mode_rule"] = "depth" if args.mode_rule == "water_land" else args.mode_rule
        if args.mode_rule == "water_land":
            depth_rule = ReferenceController._mode_request

            def water_land(self, o, domain):
                m = depth_rule(self, o, domain)
                return 2 if m == 1 else m  # transition -> land

            ReferenceController._mode_request = water_land
    n = min(args.episodes, len(episode_ids(args.benchmark, args.split)))
    logs = evaluate(lambda: ReferenceController(**ctrl_kwargs), args.benchmark, split=args.split, episodes=n,
                    dynamics=args.dynamics, **env_kwargs)
    m = compute_metrics(logs)
    terms = collections.Counter(g.termination for g in logs)
    print(f"{args.benchmark} ({' '.join(sys.argv[1:]) or 'no change'}): n {n}, SR {m['SR']:.2f}, CR {m['CR']:.2f}, "
          f"CTS {m['CTS']:.2f}, SSI {m['SSI']:.4f}; {dict(terms)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
