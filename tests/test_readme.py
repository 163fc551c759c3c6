"""The README's ecosystem snippets (robosuite, TorchRL, robomimic, LeRobot, Hydra, torch.export)
run as written, from a clean install (the built wheel in a fresh venv, an empty working folder).
A block whose first line is `# needs: MODULE` runs where MODULE is installed, else it is skipped."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
SECTION = "## Ecosystem: robosuite, TorchRL, robomimic, LeRobot, Hydra, torch.export"
ECOSYSTEMS = ["robosuite", "TorchRL", "robomimic", "LeRobot", "Hydra and the command line",
              "A policy on a control PC (torch.export)"]


def snippets() -> dict[str, list[str]]:
    """{subsection title: its python blocks} of the ecosystem section."""
    text = README.read_text()
    body = text[text.index(SECTION):]
    body = body[: body.find("\n## ", len(SECTION))] if "\n## " in body[len(SECTION):] else body
    out = {}
    for part in re.split(r"\n### ", body)[1:]:
        title, rest = part.split("\n", 1)
        out[title.strip()] = re.findall(r"```python\n(.*?)```", rest, flags=re.S)
    return out


def test_every_ecosystem_has_a_snippet():
    found = snippets()
    assert list(found) == ECOSYSTEMS
    assert all(found[name] for name in ECOSYSTEMS)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One working folder for all snippets (the robomimic and LeRobot loaders read the exports)."""
    return tmp_path_factory.mktemp("readme")


@pytest.mark.parametrize("name", ECOSYSTEMS)
def test_snippet_runs_from_a_clean_install(name, installed, workdir):
    env = {"SSM_IMITATION_DATA": str(workdir / "demos")}
    ran = 0
    for i, code in enumerate(snippets()[name]):
        need = re.match(r"# needs: (\S+)", code)
        if need and importlib.util.find_spec(need.group(1)) is None:
            continue
        path = workdir / f"{re.sub(r'[^a-z]+', '_', name.lower())}_{i}.py"
        path.write_text(code)
        out = installed.run(["-", str(path)], cwd=workdir, env=env, timeout=600)
        assert out.stdout.strip(), f"{name} block {i} printed nothing"
        ran += 1
    if not ran:
        pytest.skip(f"no {name} block can run here")
