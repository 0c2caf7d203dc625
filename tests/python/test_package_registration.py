"""`import cdhssrl` alone registers the gymnasium ids (issue #10, item 5)."""

from __future__ import annotations

import subprocess
import sys


def test_import_cdhssrl_is_enough_for_gym_make():
    code = (
        "import gymnasium as gym, cdhssrl, sys\n"
        "assert 'cdhssrl.envs' not in sys.modules\n"
        "env = gym.make('cdhssrl/WaterNav-v0', dynamics='planar')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape[0] > 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["NavigationEnv", "True"]


def test_package_ids_match_the_envs_module():
    import cdhssrl
    import cdhssrl.envs

    assert cdhssrl._GYM_IDS == cdhssrl.envs.IDS
    cdhssrl.register_envs()  # idempotent
