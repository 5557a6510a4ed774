"""The README's code runs: its "Train a policy" Python example, shrunk to a few steps."""

import re
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3", reason="needs the 'rl' extra (stable-baselines3)")

README = Path(__file__).resolve().parents[1] / "README.md"


def section_code(title: str, language: str = "python") -> str:
    """The first ``language`` code block under the README's ``## title``."""
    text = README.read_text()
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    blocks = re.findall(rf"```{language}\n(.*?)```", text[start:end], flags=re.DOTALL)
    assert blocks, f"no {language} block under '## {title}'"
    return blocks[0]


def test_the_readme_training_example_runs(tmp_path, capsys):
    code = section_code("Train a policy")
    tiny = code.replace("total_timesteps=500_000",
                        "total_timesteps=1_000, tensorboard=False, progress_bar=False, "
                        "ppo=PPOSettings(n_fleets=2, n_steps=64, batch_size=128, n_epochs=1), "
                        "eval_task=(('scenario', 'thesis_s2'), ('max_cycles', 40))")
    tiny = tiny.replace('"out/ppo"', repr(str(tmp_path / "ppo")))
    assert tiny.count("total_timesteps=1_000") == 1 and str(tmp_path) in tiny, code
    program = "from baselines.training.stable_baselines import PPOSettings\n" + tiny
    exec(compile(program, str(README), "exec"), {})  # noqa: S102 (the README's own example)
    printed = capsys.readouterr().out.split()
    assert printed[0] == "1152"                   # 3 whole rollouts of 2 x 3 x 64 steps
    assert (tmp_path / "ppo" / "final" / "model.zip").is_file()
    assert (tmp_path / "ppo" / "learning_curve.png").is_file()


def test_the_readme_training_command_matches_the_options():
    import argparse

    from baselines.training.stable_baselines import JOB

    command = section_code("Train a policy", "bash").split()
    assert command[:2] == ["fleet-env", "train"]
    args = JOB.configure(argparse.ArgumentParser()).parse_args(command[2:])
    assert args.timesteps == 500_000 and args.eval_freq == 100_000
