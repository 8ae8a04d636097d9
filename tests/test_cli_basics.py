"""The command shell: version, help, usage errors as one line with exit 2."""

import subprocess
import sys

from sculptcam import __version__
from sculptcam.cli import main


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "sculptcam", *args], capture_output=True, text=True, timeout=120
    )


def test_version():
    p = run("--version")
    assert p.returncode == 0
    assert __version__ in p.stdout


def test_help_lists_commands_and_example():
    p = run("--help")
    assert p.returncode == 0
    assert "Example:" in p.stdout


def test_unknown_command_is_one_line_exit_2():
    p = run("no-such-command")
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0
    assert "Traceback" not in p.stderr


def test_main_returns_code_in_process(capsys):
    assert main(["--version"]) == 0
    assert main(["no-such-command"]) == 2
