"""README.md's Python examples run as written and print what README.md says they print."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.M | re.S)


def examples() -> list[tuple[str, str | None]]:
    """Each Python block of README.md with the output README.md gives for it: the ``text`` block
    right after it when the line between says "prints", else None."""
    text = (ROOT / "README.md").read_text()
    blocks = [(m.group(1), m.group(2), m.start(), m.end()) for m in FENCE.finditer(text)]
    found = []
    for (lang, body, _, end), after in zip(blocks, [*blocks[1:], None]):
        if lang != "python":
            continue
        shown = None
        if after and after[0] == "text" and text[end:after[2]].strip() == "prints":
            shown = after[1]
        found.append((body, shown))
    return found


EXAMPLES = examples()


def test_the_readme_has_its_examples_and_each_that_prints_says_what():
    assert len(EXAMPLES) >= 4
    for body, shown in EXAMPLES:
        assert ("print(" in body) == (shown is not None), body.splitlines()[0]


@pytest.mark.parametrize("body, shown", EXAMPLES, ids=[b.splitlines()[-1][:40] for b, _ in EXAMPLES])
def test_an_example_runs_as_written_and_prints_what_the_readme_says(body, shown, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}  # one torch thread, as every job
    done = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout == (shown or "")
