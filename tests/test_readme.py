"""The README's example is real: its model and the printed output are checked here."""

from __future__ import annotations

import re
import shlex

from support import REPO, run_ptmc

README = (REPO / "README.md").read_text()


def test_readme_example_output_is_what_ptmc_prints(tmp_path):
    model = re.search(r"```ptm\n(model two_mass.*?)```", README, re.S).group(1)
    (tmp_path / "two_mass.ptm").write_text(model)
    console = re.search(r"```console\n(.*?)```", README, re.S).group(1)
    blocks = re.split(r"^\$ ", console, flags=re.M)[1:]
    assert len(blocks) == 2
    for block in blocks:
        command, _, expected = block.partition("\n")
        args = shlex.split(command)
        assert args[0] == "ptmc"
        result = run_ptmc(*args[1:], cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        assert result.stderr == ""  # no warnings either
        assert result.stdout == expected


def test_readme_starts_with_the_two_commands():
    first = README.split("```sh\n", 1)[1].split("```", 1)[0].splitlines()
    assert len(first) == 2
    assert "ptmc modes" in first[0] and "pytest" in first[1]
    ci = (REPO / ".ci" / "run").read_text()
    assert first[1] in ci
