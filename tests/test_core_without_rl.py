"""The core (envs, rule policies, benchmark) works without the [rl] extra."""

import subprocess
import sys

SCRIPT = """
import sys

class BlockRl:  # torch and stable_baselines3 unimportable, as without the [rl] extra
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'stable_baselines3'):
            raise ImportError(f'{name} is blocked for this test')
        return None

sys.meta_path.insert(0, BlockRl())
import gymnasium as gym
import hri_env
from hri_env.policies import load
from hri_env.bench import runner  # noqa: F401
env = gym.make('hri_env/IiwaCell-v3', cycles=1, operator='none', sensor='perfect')
policy = load('scenario4')
obs, _ = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(int(policy.act(obs)))
assert 'cost' in info
assert not any(m.split('.')[0] in ('torch', 'stable_baselines3') for m in sys.modules)
print('ok')
"""


def test_envs_and_rule_policies_run_without_torch_and_sb3():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
