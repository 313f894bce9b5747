"""Every command in the README's code blocks exists, with the flags it shows: make targets, scripts and their
options, the package's executables and launch files and the files they are given."""
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXTERNAL = ("mkdir", "cp", "cd", "git", "rosdep", "pip", "colcon", "source")  # other tools' commands: shown, not ours to check


def readme_commands() -> list[str]:
    """The command lines of the README's fenced code blocks (comments cut), but those of the layout block."""
    text = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            first = line.split(" ")[0] if line else ""
            if first in ("make", "ros2", ".venv/bin/python") or first.startswith("gpg-") or first in EXTERNAL:
                commands.extend(part.strip() for part in line.split("&&"))
    return commands


def console_scripts() -> set[str]:
    setup = (ROOT / "setup.py").read_text()
    return set(re.findall(r'"([\w-]+) = [\w.]+:main"', setup))


def flags(words: list[str]) -> list[str]:
    return [word.split("=")[0] for word in words if word.startswith("--") and word != "--ros-args"]


def help_text(argv: list[str]) -> str:
    result = subprocess.run([sys.executable, *argv, "--help"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


COMMANDS = readme_commands()


def test_the_readme_shows_commands():
    assert any(c.startswith("make demo") for c in COMMANDS) and any(c.startswith("make test") for c in COMMANDS)
    assert any(c.startswith("ros2 launch") for c in COMMANDS) and any(c.startswith(".venv/bin/python") for c in COMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_each_readme_command_exists_with_its_flags(command):
    words = shlex.split(command)
    if words[0] in EXTERNAL:
        return
    if words[0] == "make":
        targets = re.findall(r"^([\w.-]+):", (ROOT / "Makefile").read_text(), flags=re.M)
        assert all(target in targets for target in words[1:]), command
    elif words[0] == ".venv/bin/python":
        script = ROOT / words[1]
        assert script.is_file(), command
        shown = help_text([str(script)])
        assert all(flag in shown for flag in flags(words[2:])), (command, shown)
    elif words[:2] == ["ros2", "run"]:
        assert words[2] == "gpg_ros" and words[3] in console_scripts(), command
        files = [w for w in words[4:] if w.startswith("config/")]
        assert all((ROOT / f).is_file() for f in files), command
    elif words[:2] == ["ros2", "launch"]:
        launch = ROOT / "launch" / words[3]
        assert words[2] == "gpg_ros" and launch.is_file(), command
        text = launch.read_text()
        for argument in (w.split(":=")[0] for w in words[4:] if ":=" in w):
            assert f'DeclareLaunchArgument("{argument}"' in text, (command, argument)
        files = [w.split(":=")[1] for w in words[4:] if ":=" in w and w.split(":=")[1].startswith("config/")]
        assert all((ROOT / f).is_file() for f in files), command
    else:
        assert words[0] in console_scripts(), command
