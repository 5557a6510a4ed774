"""MkDocs hooks of the documentation site (``mkdocs.yml``: ``hooks``): pages built from the code.

* **Env cards** ``envs/<name>.md``: the thesis task and each named task of
  :data:`fleet_env.presets.TASKS`. The observation table is the env's own layout
  (``ObservationLayout.fields()`` for the rows, the env's observation space for the bounds, the
  meanings from the table of the :mod:`fleet_env.tasks` docstring), the action table the env's
  action space, the reward and infos tables ``REWARD_KEYS``/``TABLE_COLUMNS`` with the config's
  weights; description, starting state, episode end and version history are the sections of
  ``FleetParallelEnv``'s docstring (thesis task) or the task's own fields.
* **Results** ``results/...``: the committed ``benchmarks/results/*.md`` with their images.
* **Nav**: the Environments and Results sections are filled in from the same lists, and
  ``data.md`` gets an entry when it exists.

A mismatch between the code and what a card knows how to describe raises, so the build fails.
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THESIS_PAGE = "envs/leader_follower.md"
THESIS_GIF = "fleet_s2.gif"
ACTION_NAMES = (("tau_right", "right wheel torque"), ("tau_left", "left wheel torque"))
#: (nav section, ((title, file under benchmarks/results), ...))
RESULTS = (
    ("Reproduction", (("Thesis reproduction", "thesis_reproduction.md"),
                      ("Metrics per cell", "metrics.md"), ("C2 variants", "variants.md"),
                      ("Bandwidth rule", "bandwidth.md"))),
    ("SLAM", (("Leader SLAM in the loop", "slam.md"), ("Simulated SLAM episode", "slam_episode.md"),
              ("SLAM overhead", "slam_overhead.md"), ("Victoria Park", "victoria_park.md"),
              ("SLAM speed", "slam_speed.md"))),
    ("Speed", (("Throughput", "throughput.md"), ("Cold start", "cold_start.md"),
               ("Soak", "soak.md"), ("RLlib sampling on 2 nodes", "rllib_scaling.md"))),
    ("Learning", (("Learned policies", "learning/README.md"),
                  ("Policy evaluation", "learning/evaluation.md"))),
    ("Fleet management", (("Reference controllers on the tasks", "fleet_management.md"),)),
    ("Leader", (("Leader on any path", "leader_paths.md"),
                ("Reference controllers, truth vs estimate", "leader.md"))),
    ("Reactive leader", (("Completion and cost", "reactive_leader.md"),)),
)
_ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|obj|exc):`~?([^`]+)`")
_RST_TABLE = re.compile(r"^(=+(?: +=+)+)\n(?:.*\n)*?\1\n(?:.*\n)*?\1$", re.MULTILINE)
_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def rst_roles_to_code(text: str) -> str:
    """``:class:`~a.B` `` and the other Sphinx roles of the docstrings as code spans."""
    return _ROLE.sub(lambda m: f"`{m.group(1)}`", text)


def rst_tables_to_code(text: str) -> str:
    """The docstrings' reST simple tables (three ``====  ====`` rules) as preformatted text."""
    return _RST_TABLE.sub(lambda m: f"```text\n{m.group(0)}\n```", text)


def _escape(text: str) -> str:
    """Markdown text with underscores outside code spans escaped (``p_i - x_c_hat``)."""
    parts = re.split(r"(``[^`]+``|`[^`]+`)", rst_roles_to_code(text))
    return "".join(p if p.startswith("`") else p.replace("_", r"\_").replace("*", r"\*")
                   for p in parts)


def observation_meanings() -> dict[str, str]:
    """``{name: meaning}`` from the observation table of the fleet_env.tasks docstring."""
    import fleet_env.tasks

    lines = fleet_env.tasks.__doc__.splitlines()
    rules = [i for i, line in enumerate(lines) if line.startswith("=====")]
    name_col, meaning_col = [m.start() for m in re.finditer(r"=+", lines[rules[0]])][1:3]
    meanings: dict[str, list[str]] = {}
    current = None
    for line in lines[rules[1] + 1:rules[2]]:
        name = line[name_col:meaning_col].strip()
        if line[:name_col].strip() and re.fullmatch(r"[a-z_]+", name):   # index, name, meaning
            current = name
            meanings[current] = [line[meaning_col:].strip()]
        elif current and line[:meaning_col].strip() == "" and line.strip():
            meanings[current].append(line.strip())
    return {name: " ".join(parts) for name, parts in meanings.items()}


def _number(x: float) -> str:
    return f"{x:g}"


def _bounds(values) -> str:
    values = [float(v) for v in values]
    return _number(values[0]) if len(set(values)) == 1 else ", ".join(map(_number, values))


def _index(s: slice) -> str:
    return str(s.start) if s.stop == s.start + 1 else f"{s.start}:{s.stop}"


def observation_table(env) -> str:
    """The follower observation, one row per block of the env's layout."""
    from fleet_env.tasks import observation_layout

    layout = observation_layout(env.config)
    space = env.observation_space(env.possible_agents[0])
    meanings = observation_meanings()
    rows, covered = [], 0
    for name, block in layout.fields():
        if block.start != covered or name not in meanings:
            raise ValueError(f"observation block {name!r} at {block}: not contiguous or not in "
                             f"the fleet_env.tasks docstring table")
        covered = block.stop
        rows.append(f"| {_index(block)} | `{name}` | {_escape(meanings[name])} | "
                    f"{_bounds(space.low[block])} | {_bounds(space.high[block])} |")
    if covered != space.shape[0]:
        raise ValueError(f"the layout's blocks cover {covered} of {space.shape[0]} entries")
    return (f"`Box({space.shape[0]},)` float32 per follower "
            f"(`ObservationLayout`, `n_neighbors` k = {layout.n_neighbors}):\n\n"
            "| index | name | meaning [unit] | low | high |\n|---|---|---|---|---|\n"
            + "\n".join(rows) + "\n")


def action_table(env) -> str:
    space = env.action_space(env.possible_agents[0])
    if space.shape != (len(ACTION_NAMES),):
        raise ValueError(f"the action space {space} no longer matches {ACTION_NAMES}")
    rows = "\n".join(f"| {i} | `{name}` | {meaning} [N m] | {_number(space.low[i])} | "
                     f"{_number(space.high[i])} |" for i, (name, meaning) in enumerate(ACTION_NAMES))
    return (f"`Box(2,)` float32 per follower; finite values outside the bounds are clipped and "
            f"counted in `infos[\"clipped_torques\"]`.\n\n"
            f"| index | name | meaning | low | high |\n|---|---|---|---|---|\n{rows}\n")


def reward_table(config) -> str:
    from fleet_env.tasks import REWARD_KEYS

    gains = config.potential
    terms = {
        "reward_potential": ("`-potential_weight * (V_c(d_ci) + 1/2 sum_j V_a(d_ij))`: the follower's "
                             f"share of the formation potential U (SPEC §3.1), `center_gain` = "
                             f"{_number(gains.center_gain)}, `agent_gain` = "
                             f"{_number(gains.agent_gain)}",
                             f"`potential_weight` = {_number(config.potential_weight)}"),
        "reward_effort": ("`-effort_weight * ||tau||^2`", f"`effort_weight` = {_number(config.effort_weight)}"),
        "reward_collision": ("`-collision_penalty * collisions` (followers or the true leader "
                             f"closer than `collision_distance` = "
                             f"{_number(config.collision_distance)} m)",
                             f"`collision_penalty` = {_number(config.collision_penalty)}"),
    }
    if tuple(terms) != REWARD_KEYS[:len(terms)]:
        raise ValueError(f"reward terms {REWARD_KEYS} no longer match {tuple(terms)}")
    rows = "\n".join(f"| `{key}` | {term} | {weight} |" for key, (term, weight) in terms.items())
    return ("Per follower, every step: `reward` = the sum of the terms (each also in `infos`).\n\n"
            f"| term | value | weight |\n|---|---|---|\n{rows}\n")


def infos_table() -> str:
    from fleet_env.tasks import METRIC_KEYS, REWARD_KEYS, TABLE_COLUMNS

    if TABLE_COLUMNS != METRIC_KEYS + REWARD_KEYS + ("reward",):
        raise ValueError(f"infos keys {TABLE_COLUMNS} are not the metrics and reward keys")

    def keys(names):
        return ", ".join(f"`{name}`" for name in names)

    return ("Python floats per agent, the same keys after `reset` and `step` (their meanings: "
            "[`FleetParallelEnv`][fleet_env.envs.FleetParallelEnv]):\n\n"
            "| keys | what |\n|---|---|\n"
            f"| {keys(METRIC_KEYS)} | metrics (SPEC §7.3, fleet management) |\n"
            f"| {keys(REWARD_KEYS)} | reward terms and action bookkeeping |\n")


def docstring_sections(obj) -> dict[str, str]:
    """The ``## Title`` sections of a Gymnasium-style docstring."""
    import inspect

    text = inspect.getdoc(obj)
    parts = re.split(r"^## (.+)$", text, flags=re.MULTILINE)
    return {title.strip(): rst_roles_to_code(body.strip()) for title, body in
            zip(parts[1::2], parts[2::2])}


def arguments_table(config) -> str:
    """Every keyword argument of the views: the FleetConfig fields (the fleet block flat)."""
    rows = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name == "fleet":
            rows += [f"| `{g.name}` | `{getattr(value, g.name)!r}` |" for g in dataclasses.fields(value)]
        elif dataclasses.is_dataclass(value):
            rows.append(f"| `{f.name}` | `{type(value).__name__}(...)` |")
        else:
            rows.append(f"| `{f.name}` | `{value!r}` |")
    return ("Every field of [`FleetConfig`][fleet_env.config.FleetConfig] is a keyword argument "
            "of every view (the fleet-management fields flat, e.g. `formation=\"wedge\"`), or "
            "`config=FleetConfig(...)`; `render_mode` and `render_config` as in "
            "[`FleetParallelEnv`][fleet_env.envs.FleetParallelEnv]. Defaults:\n\n"
            "| argument | default |\n|---|---|\n" + "\n".join(rows) + "\n")


def _card(title: str, intro: str, env, history: str, arguments: str) -> str:
    return "\n\n".join((
        f"# `{title}`", intro,
        "## Observation space", observation_table(env),
        "## Action space", action_table(env),
        "## Rewards", reward_table(env.config),
        "## Infos", infos_table(),
        "## Arguments", arguments,
        "## Version history", history)) + "\n"


def thesis_card() -> str:
    import fleet_env
    from fleet_env.envs.registration import THESIS_ID

    env = fleet_env.parallel_env()
    doc = docstring_sections(fleet_env.FleetParallelEnv)
    intro = "\n\n".join((
        f"![The thesis scenario S2, three followers, C1-FF](../{THESIS_GIF})",
        doc["Description"],
        "**What it tests.** Formation keeping around a leader whose pose is an EKF-SLAM "
        "estimate, on the thesis's scenarios, with known or unknown robot dynamics "
        "(SPEC §7): the task the thesis's controllers C1 and C2 were designed for.",
        "```python\nimport gymnasium as gym\nimport fleet_env\n\n"
        "env = fleet_env.parallel_env(n_followers=3)      # PettingZoo ParallelEnv\n"
        "aec = fleet_env.env(n_followers=3)               # PettingZoo AEC\n"
        f'single = gym.make("{THESIS_ID}")   # centralized Gymnasium view\n'
        "vec = fleet_env.vector_env(num_envs=64)          # batched Gymnasium VectorEnv\n```",
        "## Agents", doc["Agents"],
        "## Starting state", doc["Starting state"],
        "## Episode end", doc["Episode end"]))
    return _card(THESIS_ID, intro, env, doc["Version history"], arguments_table(env.config))


def task_card(task) -> str:
    import fleet_env

    env = fleet_env.parallel_env(task=task.name)
    gif = ROOT / "docs" / f"{task.name}.gif"
    settings = "\n".join(f"| `{key}` | `{value!r}` |" for key, value in task.overrides.items())
    single = (f'single = gym.make("{task.env_id}")\n```' if task.gym
              else "# ParallelEnv and AEC only: no Gymnasium id\n```")
    leader = ("" if task.gym else " This task adds the `\"leader\"` agent, last in "
              "`possible_agents` ([The leader as an agent](../leader.md)).")
    intro = "\n\n".join(filter(None, (
        f"![{task.name}](../{gif.name})" if gif.is_file() else "",
        _escape(task.summary), f"**What it tests.** {task.tests}",
        f'```python\nimport gymnasium as gym\nimport fleet_env\n\n'
        f'env = fleet_env.parallel_env(task="{task.name}")   # PettingZoo ParallelEnv\n'
        + single,
        "Agents, starting state and episode end are the thesis task's "
        f"([`LeaderFollower-v0`](leader_follower.md)); fleet events are described in "
        "[Fleet management](../fleet_management.md)." + leader)))
    arguments = ("The task's settings, on top of the thesis task's defaults (keyword arguments "
                 "given alongside override them, e.g. `parallel_env(task=\"lossy_link\", "
                 "broadcast_dropout=0.5)`; every argument is listed on the "
                 "[thesis task's card](leader_follower.md#arguments)):\n\n"
                 f"| setting | value |\n|---|---|\n{settings}\n")
    history = "\n".join(f"* {entry}" for entry in task.history_entries())
    return _card(task.env_id, intro, env, history, arguments)


def env_pages() -> dict[str, tuple[str, str]]:
    """``{page: (nav title, markdown)}`` of every env card, the thesis task first."""
    from fleet_env.envs.registration import THESIS_ID
    from fleet_env.presets import TASKS

    pages = {THESIS_PAGE: (THESIS_ID.split("/")[1], thesis_card())}
    for task in TASKS.values():
        pages[f"envs/{task.name}.md"] = (task.env_id.split("/")[1], task_card(task))
    return pages


def results_pages() -> dict[str, tuple[Path, list[Path]]]:
    """``{page: (results file, [its images])}``; a README becomes its folder's index page."""
    pages = {}
    for _, entries in RESULTS:
        for _, name in entries:
            source = ROOT / "benchmarks" / "results" / name
            page = "results/" + re.sub(r"README\.md$", "index.md", name)
            images = [source.parent / ref for ref in _IMAGE.findall(source.read_text())
                      if "://" not in ref]
            pages[page] = (source, images)
    return pages


def _results_nav() -> list:
    return [{section: [{title: "results/" + re.sub(r"README\.md$", "index.md", name)}
                       for title, name in entries]} for section, entries in RESULTS]


# -- the MkDocs hooks ---------------------------------------------------------------------------

def on_config(config):
    """Fill in the generated parts of the nav (sections named in mkdocs.yml)."""
    from fleet_env.presets import TASKS

    nav = config["nav"]
    for item in nav:
        if "Environments" in item:
            item["Environments"] = [{"LeaderFollower-v0": THESIS_PAGE}, {"Named tasks": "tasks.md"}] + [
                {task.env_id.split("/")[1]: f"envs/{task.name}.md"} for task in TASKS.values()]
        if "Results" in item:
            item["Results"] = _results_nav()
    if (Path(config["docs_dir"]) / "data.md").is_file() and not any(
            "data.md" in str(item) for item in nav):
        nav.insert(3, {"Data sets": "data.md"})
    return config


def on_files(files, config):
    from mkdocs.structure.files import File

    for page, (_, text) in env_pages().items():
        files.append(File.generated(config, page, content=text))
    for page, (source, images) in results_pages().items():
        files.append(File.generated(config, page, content=source.read_text()))
        for image in images:
            uri = str(Path(page).parent / image.relative_to(source.parent))
            files.append(File.generated(config, uri, abs_src_path=str(image)))
    return files


try:
    import griffe
except ImportError:   # the hook module is imported by the tests without the docs extra
    griffe = None
else:
    class RstRoles(griffe.Extension):
        """Griffe extension: the docstrings' Sphinx roles (``:class:`x` ``) as code spans."""

        def on_instance(self, *, obj, **kwargs):
            if obj.docstring is not None:
                obj.docstring.value = rst_tables_to_code(rst_roles_to_code(obj.docstring.value))
