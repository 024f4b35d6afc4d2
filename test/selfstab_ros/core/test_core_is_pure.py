import subprocess
import sys


def test_importing_the_core_loads_neither_rclpy_nor_pybullet():
    code = ('import sys, selfstab_ros.core; '
            'bad = [m for m in ("rclpy", "pybullet", "sim_bridge") if m in sys.modules]; '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
