"""Test-session setup that must happen before any test module imports mujoco (torchrl does), and
the `installed` fixture: this repository built and installed as a user would install it."""

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (stills, videos)

REPO = Path(__file__).resolve().parent.parent
NOT_SOURCE = (".git", "build", "dist", "*.egg-info", "__pycache__", "outputs", "multirun", ".pytest_cache", ".venv")


@dataclass
class Installed:
    """A virtual environment holding the wheel built from this repository."""

    python: Path
    bin: Path

    def run(self, args, cwd, timeout=300, env=None, check=True):
        """Run a command of the environment (a console script name, or python's arguments after "-")."""
        cmd = [str(self.python), *args[1:]] if args[0] == "-" else [str(self.bin / args[0]), *args[1:]]
        out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                             env={**os.environ, "PYTHONPATH": "", **(env or {})})
        if check and out.returncode != 0:
            raise AssertionError(f"{' '.join(map(str, args))} failed ({out.returncode}):\n{out.stderr[-4000:]}")
        return out


@pytest.fixture(scope="session")
def installed(tmp_path_factory) -> Installed:
    """A fresh venv with the wheel of this repository installed (`pip install --no-deps`): the
    package comes from the wheel, not the source tree (no editable install, the repo not on
    sys.path); its dependencies are those of the running interpreter (its site-packages are added
    to the venv's path, without their .pth hooks, so an editable install there stays out)."""
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                    str(root / "wheel"), str(src)], check=True, capture_output=True, timeout=300)
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    env_python = venv / "bin" / "python"
    site = subprocess.run([str(env_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    parent = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]  # also a venv's base
    (Path(site) / "_parent_site_packages.pth").write_text("\n".join(parent) + "\n")
    wheel = next((root / "wheel").glob("ssm_imitation-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(env_python), "install", "-q", "--no-deps",
                    "--no-index", str(wheel)], check=True, capture_output=True, timeout=300)
    return Installed(python=env_python, bin=venv / "bin")


# The longest modules, longest first (the paper study is a quarter of the default run)
LONGEST = ("test_paper_study.py", "test_app.py", "test_docs.py", "test_config_schema.py", "test_collect.py",
           "test_install.py", "test_serve.py", "test_configs.py")


def pytest_collection_modifyitems(items):
    """The longest modules first, so that the workers (pytest-xdist, a module each, taken in this
    order: --no-loadscope-reorder) finish together."""
    rank = {name: i for i, name in enumerate(LONGEST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
