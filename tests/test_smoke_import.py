import subprocess
import sys


def test_core_import_has_no_heavy_dependencies():
    code = (
        "import sys, usv_formation_env, usv_formation_env.simulation, usv_formation_env.rollout;"
        "bad = [m for m in ('pettingzoo', 'gymnasium', 'torch', 'matplotlib', 'pygame') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
