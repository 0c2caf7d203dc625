"""cdhssrl.scenarios.generator: seeded procedural coastal worlds."""

from __future__ import annotations

import numpy as np
import pytest

from cdhssrl.costmap import build_cost_map
from cdhssrl.materials import GRASS, MUD, ROCK, SAND, WET_ROCK, WET_SAND
from cdhssrl.morphology import border_components, component_sizes, label
from cdhssrl.scenarios import KINDS, Scene, generate, option_defaults
from cdhssrl.sim import RobotParams
from cdhssrl.world import LAND, WATER, Terrain, climbable_slope, material_table

SIZE = (120, 120)  # 60 x 60 m at 0.5 m


@pytest.fixture(scope="module")
def scenes() -> dict[str, Scene]:
    return {k: generate(k, size=SIZE, seed=0) for k in KINDS}


def _edges(mask: np.ndarray) -> dict[str, bool]:
    return {"south": bool(mask[0].any()), "north": bool(mask[-1].any()),
            "west": bool(mask[:, 0].any()), "east": bool(mask[:, -1].any())}


def _components(mask: np.ndarray, min_cells: int = 30) -> list[np.ndarray]:
    lab, n = label(mask, 4)
    sizes = component_sizes(lab, n)
    return [lab == k + 1 for k in np.flatnonzero(sizes >= min_cells)]


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_world_other_seed_differs(scenes, kind: str) -> None:
    a = scenes[kind].terrain
    b = generate(kind, size=SIZE, seed=0).terrain
    for attr in ("elevation", "materials", "obstacles"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    c = generate(kind, size=SIZE, seed=1).terrain
    assert not np.array_equal(a.elevation, c.elevation)
    assert not np.array_equal(a.obstacles, c.obstacles)


def test_scene_fields(scenes) -> None:
    s = scenes["lagoon"]
    assert s.kind == "lagoon" and s.seed == 0 and s.name == "lagoon-seed0"
    assert s.options == option_defaults("lagoon")
    assert isinstance(s.terrain, Terrain)
    assert s.terrain.shape == SIZE and s.terrain.resolution == 0.5
    assert s.terrain.origin == (0.0, 0.0)
    assert s.terrain.water_level == 0.0
    for name in ("shore_distance", "body", "rocky", "rocks", "piers"):
        assert s.layers[name].shape == SIZE
    assert np.isfinite(s.terrain.elevation).all()


def test_coast_sea_on_one_side() -> None:
    for side, sea_edge, land_edge in (("south", "south", "north"), ("east", "east", "west")):
        t = generate("coast", size=SIZE, seed=2, side=side).terrain
        water = t.depth > 0
        sea = max(_components(water), key=np.sum)
        assert _edges(sea)[sea_edge] and not _edges(sea)[land_edge]
        assert _edges(~water)[land_edge] and not _edges(~water)[sea_edge]


def test_lake_is_inland(scenes) -> None:
    t = scenes["lake"].terrain
    water = t.depth > 0
    lakes = _components(water)
    assert lakes and not any(any(_edges(c).values()) for c in lakes)
    assert all(_edges(~water).values())


def test_river_crosses_between_two_banks(scenes) -> None:
    t = scenes["river"].terrain
    water = t.depth > 0
    river = max(_components(water), key=np.sum)
    e = _edges(river)
    assert e["south"] and e["north"] and not e["west"] and not e["east"]
    banks = _components(~water, min_cells=200)
    assert len(banks) == 2
    sides = sorted((_edges(b)["west"], _edges(b)["east"]) for b in banks)
    assert sides == [(False, True), (True, False)]


def test_island_land_does_not_touch_the_edge(scenes) -> None:
    t = scenes["island"].terrain
    water = t.depth > 0
    land = _components(~water)
    assert any(not any(_edges(c).values()) for c in land)
    assert all(_edges(water).values())


def test_lagoon_is_water_land_water(scenes) -> None:
    s = scenes["lagoon"]
    cm = build_cost_map(s.terrain)
    lab, n = label(cm.domain == WATER, 8)
    sizes = component_sizes(lab, n)
    big = np.flatnonzero(sizes >= 50) + 1
    assert len(big) >= 2
    on_edge = set(border_components(lab).tolist())
    assert any(k in on_edge for k in big) and any(k not in on_edge for k in big)  # sea and lagoon
    # going north from the sea to the lagoon crosses land
    lagoon = next(k for k in big if k not in on_edge)
    iy, ix = np.argwhere(lab == lagoon).mean(axis=0).astype(int)
    column = cm.domain[:iy, ix]
    assert column[0] == WATER and (column == LAND).any()
    assert (s.terrain.materials[s.layers["body"] == 1] == MUD).any()  # muddy lagoon banks


def test_beach_slopes_in_range() -> None:
    for kind in ("coast", "island", "lake"):
        t = generate(kind, size=SIZE, seed=1, rocky_shore=0.0, beach_slope=(10.0, 20.0),
                     rock_density=0.0, piers=0).terrain
        h = t.elevation - t.water_level
        face = (h > 0.1) & (h < 0.9) & (t.materials == SAND)
        assert face.sum() > 200
        lo, hi = np.percentile(np.degrees(t.slope)[face], [5, 95])
        assert 8.0 <= lo and hi <= 23.0


def test_mud_banks_stay_climbable_in_the_right_mode() -> None:
    # bank_slope 3 deg. Under water (the shallows, where the mode rule selects transition)
    # the mud is wet soil: land and water mode keep 0.5 mu = 0.125 < f_r 0.18 and cannot
    # climb it at all; transition mode's fins give 0.85 x 1.48 mu: atan(0.3145 - 0.18) =
    # 7.7 deg. Above water (drained mud, land mode beyond the shore band) land mode climbs
    # atan(0.25 - 0.18) = 4.0 deg. The cost map's lethal slope is the best mode's, so the
    # banks must not be lethal.
    mud = material_table()[MUD]
    wet_limit = np.degrees(np.arctan(mud.friction * 0.85 * 1.48 - mud.rolling_resistance))
    dry_land_limit = np.degrees(np.arctan(mud.friction - mud.rolling_resistance))
    modes = RobotParams().modes
    assert modes[2].traction(mud.fin_gain, True) * mud.friction < mud.rolling_resistance  # land, wet mud
    assert np.degrees(climbable_slope(mud, 0.05, modes)) == pytest.approx(wet_limit, abs=1e-9)
    for seed in (0, 1):
        s = generate("lagoon", size=SIZE, seed=seed, rock_density=0.0, piers=0)
        t = s.terrain
        bank = (s.layers["body"] == 1) & (t.depth < 0.25) & (s.layers["shore_distance"] < 7.0)
        assert bank.sum() > 500 and (t.materials[bank] == MUD).mean() > 0.95
        slope = np.degrees(t.slope)
        wet, dry = bank & (t.depth > 0), bank & (t.depth <= 0)
        assert wet.sum() > 50 and dry.sum() > 300
        assert (slope[wet] >= wet_limit).mean() < 0.005
        assert (slope[dry] >= dry_land_limit).mean() < 0.005
        cm = build_cost_map(t)
        assert ((cm.lethal_reasons[bank] & 2) > 0).mean() < 0.005


def test_default_beaches_include_lethal_slopes(scenes) -> None:
    t = scenes["coast"].terrain
    cm = build_cost_map(t)
    sand = t.materials == SAND
    sand_limit = np.degrees(material_table()[SAND].max_slope)
    steep = sand & (np.degrees(t.slope) > sand_limit)
    assert steep.any() and ((cm.lethal_reasons[steep] & 2) > 0).all()
    assert (t.materials == GRASS).any() and (t.materials == WET_SAND).any()
    h = t.elevation - t.water_level
    swash = (h >= 0) & (h < 0.25) & (t.obstacles == 0) & ~scenes["coast"].layers["rocky"]
    assert (t.materials[swash] == WET_SAND).mean() > 0.9


def test_rocky_shore_materials() -> None:
    s = generate("coast", size=SIZE, seed=3, rocky_shore=1.0, rock_density=0.0, piers=0)
    t = s.terrain
    h = t.elevation - t.water_level
    near = s.layers["rocky"]
    assert near.any()
    assert set(np.unique(t.materials[near & (h < 0.25)])) <= {WET_ROCK}
    assert set(np.unique(t.materials[near & (h >= 0.25)])) <= {ROCK}


def test_piers_reach_from_shore_into_water() -> None:
    s = generate("coast", size=SIZE, seed=0, piers=3, rock_density=0.0, pier_length=(6.0, 10.0))
    t = s.terrain
    piers = s.layers["piers"]
    assert (t.obstacles[piers] == 1).all()
    comps = _components(piers, min_cells=1)
    assert 1 <= len(comps) <= 3 and len(s.info["piers"]) == len(comps)
    for c in comps:
        assert (t.depth[c] > 0).any() and (t.depth[c] <= 0).any()  # touches water and the shore
    none = generate("coast", size=SIZE, seed=0, piers=0, rock_density=0.0)
    assert not none.layers["piers"].any() and not none.terrain.obstacles.any()


def test_rocks_in_water_and_on_land() -> None:
    s = generate("island", size=SIZE, seed=4, rock_density=0.02, piers=0)
    t = s.terrain
    rocks = s.layers["rocks"]
    assert (t.obstacles[rocks] == 1).all()
    assert (rocks & (t.depth > 0)).any() and (rocks & (t.depth <= 0)).any()
    assert set(np.unique(t.materials[rocks])) <= {ROCK, WET_ROCK}
    dense = generate("island", size=SIZE, seed=4, rock_density=0.06, piers=0).layers["rocks"]
    assert dense.sum() > rocks.sum()


def test_water_level_option() -> None:
    base = generate("coast", size=SIZE, seed=5)
    high = generate("coast", size=SIZE, seed=5, water_level=2.0)
    assert high.terrain.water_level == 2.0
    np.testing.assert_allclose(high.terrain.elevation, base.terrain.elevation + 2.0)
    np.testing.assert_allclose(high.terrain.depth, base.terrain.depth)


def test_from_terrain() -> None:
    t = Terrain(np.zeros((8, 8)), 1.0)
    s = Scene.from_terrain(t, name="flat")
    assert s.terrain is t and s.kind == "custom" and s.seed is None and s.name == "flat"
    with pytest.raises(TypeError, match="terrain"):
        Scene.from_terrain(np.zeros((8, 8)))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "desert"}, "kind"),
        ({"kind": "coast", "wave_height": 1.0}, "wave_height"),
        ({"kind": "coast", "lake_radius": 0.2}, "lake_radius"),
        ({"kind": "coast", "beach_slope": (30.0, 10.0)}, "beach_slope"),
        ({"kind": "coast", "beach_slope": float("nan")}, "beach_slope"),
        ({"kind": "coast", "beach_slope": "steep"}, "beach_slope"),
        ({"kind": "coast", "rocky_shore": 1.5}, "rocky_shore"),
        ({"kind": "coast", "piers": 1.5}, "piers"),
        ({"kind": "coast", "piers": -1}, "piers"),
        ({"kind": "coast", "side": "up"}, "side"),
        ({"kind": "coast", "water_level": True}, "water_level"),
        ({"kind": "river", "direction": "diagonal"}, "direction"),
        ({"kind": "river", "river_width": 100.0}, "river_width"),
        ({"kind": "lagoon", "strip_width": 2.0}, "strip_width"),
        ({"kind": "lagoon", "lagoon_size": (0.9, 0.9)}, "lagoon"),
        ({"kind": "coast", "size": (8, 100)}, "size"),
        ({"kind": "coast", "size": (100.5, 100)}, "size"),
        ({"kind": "coast", "size": 100}, "size"),
        ({"kind": "coast", "resolution": 0.0}, "resolution"),
        ({"kind": "coast", "resolution": -1.0}, "resolution"),
        ({"kind": "coast", "resolution": float("inf")}, "resolution"),
        ({"kind": "coast", "seed": -1}, "seed"),
        ({"kind": "coast", "seed": 1.5}, "seed"),
    ],
)
def test_bad_input(kwargs: dict, match: str) -> None:
    kw = {"size": SIZE, **kwargs}
    kind = kw.pop("kind")
    with pytest.raises(ValueError, match=match):
        generate(kind, **kw)
