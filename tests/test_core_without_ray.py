"""Without the [ray] extra the core runs, and --backend ray says which extra it needs."""

import subprocess
import sys

SCRIPT = """
import sys

class BlockRay:  # ray unimportable, as without the [ray] extra
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] == 'ray':
            raise ImportError(f'{name} is blocked for this test')
        return None

sys.meta_path.insert(0, BlockRay())
from hri_env.bench import journal, ray_backend, records, runner, writers  # noqa: F401
from hri_env.cli import main
status = main(['benchmark', '--policies', 'full', '--episodes', '1', '--cycles', '1',
               '--backend', 'ray', '--out', sys.argv[1]])
assert 'ray' not in sys.modules
print(status)
"""


def test_the_core_imports_without_ray_and_the_ray_backend_names_its_extra(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "2"
    assert "the Ray backend needs the [ray] extra (pip install 'hri_env[ray]')" in out.stderr


def test_address_needs_the_ray_backend(tmp_path, capsys):
    from hri_env.commands import benchmark
    from tests.test_benchmark_cli import parse

    argv = ["--address", "127.0.0.1:6379", "--out", str(tmp_path / "out")]
    assert benchmark.run(parse(*argv)) == 2
    assert "--address needs --backend ray" in capsys.readouterr().err
