"""colcon builds a workspace holding this package; the ament index then finds what `ros2 run` looks up."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ["setup.py", "setup.cfg", "package.xml", "resource", "gpg_core", "gpg_ros", "gpg_sim_node", "gpg_msgs_py",
           "launch", "config", "scenarios", "policies", "README.md"]


def test_colcon_build_installs_the_executables_where_ros2_run_finds_them(tmp_path):
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.skip("colcon is not installed (pip install -e .[test])")
    package = tmp_path / "ws" / "src" / "gpg_ros"
    package.mkdir(parents=True)
    for name in SOURCES:
        source = ROOT / name
        copy = shutil.copytree if source.is_dir() else shutil.copy2
        copy(source, package / name, **({"ignore": shutil.ignore_patterns("__pycache__")} if source.is_dir() else {}))
    build = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=tmp_path / "ws", capture_output=True,
                           text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    install = tmp_path / "ws" / "install"
    probe = ("from ament_index_python.packages import get_package_prefix, get_package_share_directory;"
             "print(get_package_prefix('gpg_ros')); print(get_package_share_directory('gpg_ros'))")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install / "gpg_ros"))
    found = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert found.returncode == 0, found.stderr
    prefix, share = found.stdout.split()
    for executable in ("robot_agent", "sim_node", "pose_aggregator", "goals_publisher", "fleet_markers", "gpg-swarm",
                       "gpg-analyze"):
        assert os.access(Path(prefix) / "lib" / "gpg_ros" / executable, os.X_OK), executable
    assert (Path(share) / "package.xml").is_file()
    assert (Path(share) / "launch" / "fleet.launch.py").is_file()
    assert (Path(share) / "config" / "robot_agent.example.yaml").is_file()
    assert (Path(share) / "config" / "gpg.rviz").is_file()
    assert (Path(share) / "scenarios" / "n100" / "F2-ring-100.json").is_file()  # each suite in a folder of its own
    for policy in ("single_integrator", "double_integrator"):
        assert (Path(share) / "policies" / policy / "policy.json").is_file()
        assert (Path(share) / "policies" / policy / "weights.npz").is_file()
