"""The documentation site: its tutorials run as written, its env cards follow the code, and
the strict MkDocs build passes (docs/site_hooks.py, mkdocs.yml).

Each tutorial of docs/tutorials runs its ```python blocks in order, in one fresh namespace, in
an empty working folder. A tutorial opens with ``<!-- tutorial-test: slow; needs=a,b -->``
when it is long (marked slow) or needs optional modules (skipped without them).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
#: the tutorial whose commands need a Ray cluster: shown, and only their options checked
RAY_TUTORIAL = ROOT / "docs" / "tutorials" / "ray_cluster.md"


def code_blocks(path: Path, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", path.read_text(), re.DOTALL | re.MULTILINE)


def tutorial_marks(path: Path) -> tuple[bool, list[str]]:
    """(slow, modules it needs) from its ``<!-- tutorial-test: ... -->`` line."""
    match = re.search(r"<!-- tutorial-test: (.*?) -->", path.read_text())
    options = [part.strip() for part in match.group(1).split(";")] if match else []
    needs = [name for part in options if part.startswith("needs=")
             for name in part.removeprefix("needs=").split(",")]
    return "slow" in options, needs


def _tutorial_params():
    for path in TUTORIALS:
        if path == RAY_TUTORIAL:
            continue
        slow, _ = tutorial_marks(path)
        yield pytest.param(path, id=path.stem, marks=[pytest.mark.slow] if slow else [])


def load_hooks():
    spec = importlib.util.spec_from_file_location("site_hooks", ROOT / "docs" / "site_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("path", list(_tutorial_params()))
def test_the_tutorial_runs_as_written(path, tmp_path, monkeypatch):
    for module in tutorial_marks(path)[1]:
        pytest.importorskip(module, reason=f"{path.name} needs {module}")
    blocks = code_blocks(path, "python")
    assert blocks, f"{path.name} has no python block to run"
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__tutorial__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"{path.name} block {i + 1}", "exec"), namespace)  # noqa: S102


def test_every_tutorial_is_tested_and_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    assert RAY_TUTORIAL in TUTORIALS
    for path in TUTORIALS:
        assert f"tutorials/{path.name}" in nav, f"{path.name} is not in the mkdocs.yml nav"


def test_the_ray_commands_are_options_of_the_rllib_module():
    from baselines.training.rllib_ppo import build_parser

    commands = [shlex.split(line) for block in code_blocks(RAY_TUTORIAL, "bash")
                for line in block.splitlines() if "baselines.training.rllib_ppo" in line]
    assert len(commands) >= 2, commands
    parser = build_parser()
    addresses = []
    for command in commands:
        assert command[:3] == ["python", "-m", "baselines.training.rllib_ppo"], command
        args = parser.parse_args(command[3:command.index("#")] if "#" in command else command[3:])
        addresses.append(args.address)
    assert {"auto", "ray://HEAD:10001", None} <= set(addresses)
    with pytest.raises(SystemExit):              # argparse refuses an unknown option
        parser.parse_args(["--adress", "auto"])


def test_the_env_cards_have_a_row_per_observation_block_and_the_env_bounds():
    import fleet_env
    from fleet_env.presets import TASKS
    from fleet_env.tasks import observation_layout

    hooks = load_hooks()
    pages = hooks.env_pages()
    assert set(pages) == {hooks.THESIS_PAGE} | {f"envs/{name}.md" for name in TASKS}
    for name in (None, *TASKS):
        env = fleet_env.parallel_env(task=name)
        page = hooks.THESIS_PAGE if name is None else f"envs/{name}.md"
        text = pages[page][1]
        space = env.observation_space("follower_0")
        for block_name, block in observation_layout(env.config).fields():
            row = re.search(rf"^\| [0-9:]+ \| `{block_name}` \|.*\| ([^|]+) \| ([^|]+) \|$", text,
                            re.MULTILINE)
            assert row, f"{page}: no row for {block_name}"
            assert float(row.group(2).split(",")[-1]) == space.high[block][-1]
        assert f"`Box({space.shape[0]},)`" in text
        for key in ("reward_potential", "reward_effort", "reward_collision", "clipped_torques"):
            assert f"`{key}`" in text
    assert "![The thesis scenario" in pages[hooks.THESIS_PAGE][1]
    assert "LeaderFollower-v0`` (fleet_env 0.1.0): initial release" in pages[hooks.THESIS_PAGE][1]


def test_a_card_refuses_an_observation_block_it_cannot_describe(monkeypatch):
    import fleet_env

    hooks = load_hooks()
    meanings = hooks.observation_meanings()
    assert "broadcast_age" in meanings and "slot" in meanings
    del meanings["broadcast_age"]
    monkeypatch.setattr(hooks, "observation_meanings", lambda: meanings)
    with pytest.raises(ValueError, match="broadcast_age"):
        hooks.observation_table(fleet_env.parallel_env(task="lossy_link"))


def test_the_results_pages_are_the_committed_results():
    hooks = load_hooks()
    pages = hooks.results_pages()
    assert "results/learning/index.md" in pages
    for page, (source, images) in pages.items():
        assert source.is_file() and source.is_relative_to(ROOT / "benchmarks" / "results"), page
        assert all(image.is_file() for image in images), (page, images)


def test_the_strict_build_passes_and_every_image_is_in_the_site(tmp_path):
    for module in ("mkdocs", "material", "mkdocstrings_handlers.python"):
        pytest.importorskip(module, reason="needs the 'docs' extra (mkdocs, Material, mkdocstrings)")
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stdout + done.stderr
    assert "WARNING" not in done.stderr, done.stderr
    pages = list(site.rglob("*.html"))
    assert site / "envs" / "shape_switching" / "index.html" in pages
    images = 0
    for page in pages:
        for src in re.findall(r'<img [^>]*src="([^"]+)"', page.read_text()):
            if "://" not in src and not src.startswith("data:"):
                assert (page.parent / src).resolve().is_file(), f"{page}: missing image {src}"
                images += 1
    assert images >= 3   # the animation (home and thesis card) and the results' figures
