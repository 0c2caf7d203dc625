#!/usr/bin/env python3
"""Each mode on the canonical patches: the table of docs/architecture.md ("Commands and modes").

Drives the preset robot at full forward command in one fixed mode (no switching) on each
patch, the same geometry as ``tests/cpp/test_dynamics.cpp`` (``CanonicalPatches``), and
prints a Markdown table per backend: progress along the patch (m), final speed (m/s),
final height of the centre of mass (m), whether a grounding event occurred and the track
energy per metre of progress (J/m).

Patches (water level 0):
    deep water      2 m deep, 30 s from rest
    foreshore 15/20 bed at -0.6 m, then wet sand (below the 0.25 m swash height) and
                    sand rising at 15 or 20 deg to a 1.0 m berm; 25 s from afloat 2 m
                    off the toe
    mud bank 3      bed at -0.6 m, then mud rising at 3 deg to 0.4 m (the generator's
                    river and lagoon banks); 50 s from afloat 2 m off the toe
    grass flat      flat dry grass, 10 s from rest
    grass 12        a 12 deg dry grass slope, 10 s from rest at its foot

Example:
    python benchmarks/mode_patches.py                 # both backends
    python benchmarks/mode_patches.py --backends planar
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from cdhssrl.materials import GRASS, MUD, SAND, WET_SAND
from cdhssrl.sim import Mode, SimConfig, Simulator
from cdhssrl.world import Terrain


def _shore(deg: float, lower: int, upper: int, top: float, res: float, nx: int) -> Terrain:
    x = (np.arange(nx) + 0.5) * res
    z = np.minimum(top, -0.6 + math.tan(math.radians(deg)) * np.maximum(0.0, x - 8.0))
    mats = np.where(z < 0.25, lower, upper).astype(np.uint8)
    return Terrain(np.tile(z, (40, 1)), res, materials=np.tile(mats, (40, 1)))


def _flat(z: float, n: int, mat: int = GRASS) -> Terrain:
    return Terrain(np.full((n, n), z), 0.25, materials=np.full((n, n), mat, np.uint8))


def _ramp(deg: float, mat: int) -> Terrain:
    x = (np.arange(300) + 0.5) * 0.1
    z = 0.5 + math.tan(math.radians(deg)) * np.maximum(0.0, x - 4.0)
    return Terrain(np.tile(z, (40, 1)), 0.1, materials=np.full((40, 300), mat, np.uint8))


def patches() -> list[tuple[str, Terrain, float, float, int]]:
    """(name, terrain, start x, start y, control steps) of each canonical patch."""
    return [
        ("deep water", _flat(-2.0, 100, SAND), 3.0, 7.5, 600),
        ("wet-sand foreshore 15 deg", _shore(15.0, WET_SAND, SAND, 1.0, 0.1, 300), 6.0, 2.0, 500),
        ("wet-sand foreshore 20 deg", _shore(20.0, WET_SAND, SAND, 1.0, 0.1, 300), 6.0, 2.0, 500),
        ("mud bank 3 deg", _shore(3.0, MUD, MUD, 0.4, 0.2, 250), 6.0, 4.0, 1000),
        ("dry grass, flat", _flat(0.5, 80), 3.0, 10.0, 200),
        ("dry grass, 12 deg slope", _ramp(12.0, GRASS), 3.0, 2.0, 200),
    ]


def drive(terrain: Terrain, x0: float, y0: float, mode: Mode, steps: int, backend: str) -> dict:
    sim = Simulator(terrain, config=SimConfig(backend=backend))
    sim.reset(x0, y0, 0.0, mode)
    grounded = False
    for _ in range(steps):
        grounded = sim.step(1.0, 0.0).grounding or grounded
    st = sim.state()
    dx = st.body.x - x0
    return {
        "dx": dx,
        "speed": math.hypot(st.body.vx, st.body.vy),
        "z": st.body.z,
        "grounded": grounded,
        "energy_per_m": st.energy / dx if dx > 0.05 else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=["planar", "ode"], choices=("planar", "ode"))
    args = ap.parse_args()
    for be in args.backends:
        print(f"\nbackend {be}\n")
        print("| patch | mode | progress (m) | final speed (m/s) | final z (m) | grounded | energy (J/m) |")
        print("|---|---|---|---|---|---|---|")
        for name, terrain, x0, y0, steps in patches():
            for mode in (Mode.WATER, Mode.TRANSITION, Mode.LAND):
                r = drive(terrain, x0, y0, mode, steps, be)
                e = "n/a" if math.isnan(r["energy_per_m"]) else f"{r['energy_per_m']:.1f}"
                print(f"| {name} | {mode.name.lower()} | {r['dx']:.2f} | {r['speed']:.2f} | {r['z']:.2f} | "
                      f"{'yes' if r['grounded'] else 'no'} | {e} |")


if __name__ == "__main__":
    main()
