"""The repository stands alone: no path outside it, and every design-notes reference lands."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUTSIDE, OLD_CITATION = "../" + "shared", "SPEC" + " section"  # spelled so this file does not match
REFERENCE = re.compile(r'docs/design\.md, "([^"]+)"(?: and "([^"]+)")?')


def tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    files = [ROOT / n for n in names
             if not n.startswith("data/") and not n.endswith(".png") and n != "tests/test_docs.py"]
    return [f for f in files if f.is_file()]


def design_sections() -> set[str]:
    text = (ROOT / "docs" / "design.md").read_text()
    return {m.group(1).strip() for m in re.finditer(r"^## (.+)$", text, re.M)}


def test_no_file_points_outside_the_repository():
    for path in tracked_text_files():
        text = path.read_text(errors="replace")
        assert OUTSIDE not in text and OLD_CITATION not in text, path


def test_every_design_notes_reference_lands_on_a_section():
    sections, seen = design_sections(), 0
    for path in tracked_text_files():
        # references may wrap lines, inside comments too ("# " opens each line of a TOML comment)
        lines = (re.sub(r"^\s*#+\s?", "", line) for line in path.read_text(errors="replace").splitlines())
        text = " ".join(" ".join(lines).split())
        text = text.replace('\\"', '"')  # inside notebooks' JSON strings
        for match in REFERENCE.finditer(text):
            for name in filter(None, match.groups()):
                assert name in sections, f'{path.relative_to(ROOT)}: no section "{name}" in docs/design.md'
                seen += 1
    assert seen >= 10  # the code does point at the notes


def test_every_readme_and_report_reference_lands_on_a_heading():
    headings = {
        doc: {m.group(1).strip() for m in re.finditer(r"^#+ (.+)$", (ROOT / doc).read_text(), re.M)}
        for doc in ("README.md", "REPORT.md")
    }
    for path in tracked_text_files():
        text = " ".join(path.read_text(errors="replace").split()).replace('\\"', '"')
        for doc, name in re.findall(r'(README\.md|REPORT\.md), "([^"]+)"', text):
            assert name in headings[doc], f'{path.relative_to(ROOT)} cites {doc}, "{name}": no such heading'
