"""A study says what it is in its own file's [study] header: the loader checks it, its hash leaves
the study as registered alone, and make's rules, the list of studies, the retested cells and the
studies a notebook reads all come from it."""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from oymb.experiments.studies import (
    KINDS,
    registered_bytes,
    registered_digest,
    rules,
    split_header,
    study_headers,
)
from oymb.experiments.study import StudyError, arm_variant, load_study, study_header

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
TARGETS = {"study", "confirm", "fidelity", "why-pilot", "why", "why-rule", "confirm-2", "zoo", "zoo-compare",
           "zoo-umaze", "zoo-maze-pilot", "zoo-task-pilot", "zoo-continuing-pilot"}
"""Every study target README documents."""
BODY = '[cells.a]\ntask = "bitflip-8"\nruns = 2\n'


def headed(tmp_path: Path, header: str, body: str = BODY) -> Path:
    """A study file in a copy of the repository's layout (studies/ beside notebooks/ and oymb/analysis/)."""
    for folder in ("notebooks", "oymb/analysis", "studies"):
        (tmp_path / folder).mkdir(parents=True, exist_ok=True)
    (tmp_path / "notebooks" / "study.ipynb").write_text((ROOT / "notebooks" / "study.ipynb").read_text())
    (tmp_path / "oymb" / "analysis" / "study_report.py").write_text(
        (ROOT / "oymb" / "analysis" / "study_report.py").read_text())
    path = tmp_path / "studies" / "new.toml"
    path.write_text(header + "\n" + body)
    return path


def test_every_documented_study_target_has_a_header_and_a_rule():
    headers = study_headers(STUDIES)
    assert TARGETS <= {h.target for h in headers}
    made = rules(STUDIES)
    for h in headers:
        assert h.kind in KINDS
        if h.target in TARGETS:
            assert f"\n{h.target}: | $(STAMP)\n" in made
            assert f"$(eval $(call job,data,{h.prefix},{h.notebook}," in made


def test_a_header_leaves_the_registered_study_and_its_hash_as_they_were(tmp_path):
    path = headed(tmp_path, '[study]  # a comment\nkind = "exploratory"\nrecord = "data/new"\n')
    assert registered_bytes(path) == BODY.encode()
    assert registered_digest(path) == hashlib.sha256(BODY.encode()).hexdigest()
    bare = tmp_path / "bare.toml"
    bare.write_text(BODY)
    assert registered_digest(bare) == hashlib.sha256(BODY.encode()).hexdigest()
    assert [c.name for c in load_study(path)] == [c.name for c in load_study(bare)] == ["a"]
    path.write_text(path.read_text().replace("runs = 2", "runs = 3"))
    assert registered_digest(path) != hashlib.sha256(BODY.encode()).hexdigest()


@pytest.mark.parametrize("name", ["confirm", "confirm-2"])
def test_the_registered_files_hold_what_was_registered_byte_for_byte(name):
    study = f"studies/{name}.toml"
    added = subprocess.run(["git", "log", "--diff-filter=A", "--format=%H", "--", study], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.split()
    assert len(added) == 1
    registered = subprocess.run(["git", "show", f"{added[0]}:{study}"], cwd=ROOT, capture_output=True,
                                check=True).stdout
    assert split_header(registered.decode())[0] == ""  # registered before headers existed
    assert registered_bytes(ROOT / study) == registered
    assert study_header(ROOT / study).kind == "confirmatory"


def test_every_cell_records_the_hash_of_its_study_as_made():
    for h in study_headers(STUDIES):
        recorded = {json.loads(p.read_text())["study_file"]["sha256"]
                    for p in (ROOT / h.record).glob("*/*.json")}
        assert recorded, h.name
        if h.kind == "pilot":  # a pilot's file may grow while it runs: its latest cells are the file's
            assert registered_digest(h.path) in recorded, h.name
        else:
            assert recorded == {registered_digest(h.path)}, h.name


def test_every_retested_cell_is_a_cell_of_the_study_it_names():
    for h in study_headers(STUDIES):
        for cell, earlier in h.retests.items():
            study, name = earlier.split("/")
            assert name in {c.name for c in load_study(STUDIES / f"{study}.toml")}, (h.name, cell)
    assert study_header(STUDIES / "confirm.toml").retests == {
        "R-lunarlander-gentle": "beyond/A-lunarlander-gentle",
        "R-robo-medium-lam-0.75": "beyond/C-robo-medium-lam-0.75",
        "R-robo-hard-lam-0.05": "beyond/C-robo-hard-lam-0.05"}


def test_confirm_2_retests_the_cells_its_plan_came_from():
    from oymb.analysis.confirm2 import PLANNED

    assert study_header(STUDIES / "confirm-2.toml").retests == {
        cell: f"{source.study}/{source.cell}" for cell, source in PLANNED.items()}


def test_the_why_study_reads_the_studies_it_orders():
    from oymb.analysis import why

    reads = set(study_header(STUDIES / "why.toml").reads)
    assert reads == {*why.STUDIES} - {"why"} | {"results"}
    assert {study_header(STUDIES / f"{r}.toml").record for r in reads - {"results"}} == {
        f"data/{folder}" for name, (_, folder) in why.STUDIES.items() if name != "why"}


def test_a_new_study_on_the_generic_notebook_gets_its_rule_and_the_standard_tables(tmp_path):
    path = headed(tmp_path, '[study]\nkind = "exploratory"\nrecord = "data/new"\n')
    h = study_header(path)
    assert (h.target, h.prefix, h.notebook) == ("new", "new", "notebooks/study.ipynb")
    assert h.writes == ["figures/new_forest.png", *(f"tables/new_{t}.{s}" for t in
                        ("verdicts", "epsilon_horizon", "lambda", "future", "time") for s in ("csv", "md"))]
    made = rules(path.parent)
    assert "\nnew: | $(STAMP)\n\t$(PY) -m oymb study studies/new.toml --out data/new $(STUDY_ARGS)\n" in made
    job = next(line for line in made.splitlines() if line.startswith("$(eval $(call job,data,new,"))
    assert "$(call study_data,data/new)" in job and "oymb/analysis/study_report.py" in job
    assert job.endswith(",-p root data -p study studies/new.toml -p out data/new -p prefix new))")


def test_the_rules_derive_each_jobs_reads_and_writes_from_its_header():
    made = rules(STUDIES)
    job = next(line for line in made.splitlines() if line.startswith("$(eval $(call job,data,confirm_2,"))
    for folder in ("confirm", "why", "why-rule", "zoo", "confirm-2"):
        assert f"$(call study_data,data/{folder})" in job
    for study in ("confirm-2", "confirm", "why", "why-rule", "zoo"):
        assert f"studies/{study}.toml" in job
    for path in study_header(STUDIES / "confirm-2.toml").writes:
        assert path in job
    assert "\tpython" not in made and "--record\n\t$(MAKE) data/notebooks/confirm_2.ipynb" in made
    fidelity = next(line for line in made.splitlines() if line.startswith("$(eval $(call job,data,fidelity,"))
    assert fidelity.endswith("-p prefix fidelity))")  # the notebook's default prefix is "study"
    study = next(line for line in made.splitlines() if line.startswith("$(eval $(call job,data,study,"))
    assert study.endswith("-p out data/study))") and "$(PAPER_RESULTS)" in study


P = 'kind = "pilot"\nrecord = "data/new"\n'
"""A header's first two lines, good."""


@pytest.mark.parametrize("header, message", [
    ('kind = "confirmed"\nrecord = "data/new"', "kind 'confirmed' is not one of confirmatory, exploratory"),
    ('kind = "pilot"', "needs record"),
    ('kind = "pilot"\nrecord = "results/new"', "record 'results/new' is not a folder data/NAME"),
    (P + 'owner = "me"', "unknown key 'owner'"),
    (P + 'notebook = "notebooks/none.ipynb"', "'notebooks/none.ipynb' does not exist; the notebooks are"),
    (P + 'analyses = ["study_report.no_such"]', "study_report has no function 'no_such'; it has "),
    (P + 'analyses = ["nowhere.f"]', "no module oymb.analysis.nowhere"),
    (P + 'reads = ["elsewhere"]', "'elsewhere', which is no study beside it; expected 'results' or"),
    (P + 'tables = ["other_runs"]', "'other_runs' is not 'new' or a name new_"),
    (P + '[study.retests]\nb = "beyond/A-mountaincar"', "'b', which is not one of its cells; expected"),
    (P + '[study.retests]\na = "A-mountaincar"', "expected 'study/cell'"),
])
def test_a_bad_header_is_refused_in_one_line_naming_the_value(tmp_path, header, message):
    path = headed(tmp_path, f"[study]\n{header}\n")
    with pytest.raises(StudyError) as refused:
        load_study(path)
    assert message in str(refused.value) and "\n" not in str(refused.value)


def test_the_header_must_open_the_file_and_end_at_a_blank_line(tmp_path):
    path = headed(tmp_path, "")
    path.write_text(BODY + '\n[study]\nkind = "pilot"\nrecord = "data/new"\n')
    with pytest.raises(StudyError, match="the .study. table must open the file"):
        load_study(path)
    path.write_text('[study]\nkind = "pilot"\nrecord = "data/new"\n' + BODY)  # no blank line: cells in it
    with pytest.raises(StudyError, match="holds 'cells' beside"):
        load_study(path)
    with pytest.raises(StudyError, match="no .study. header"):
        study_header(headed(tmp_path, ""))


def test_the_studies_command_lists_each_target_kind_and_record():
    listed = subprocess.run([sys.executable, "-m", "oymb", "studies"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout
    for h in study_headers(STUDIES):
        assert f"| `{h.target}` | {h.kind} | `{h.record}/` | `studies/{h.name}.toml` |" in listed
    refused = subprocess.run([sys.executable, "-m", "oymb", "studies", "--folder", "nowhere"], cwd=ROOT,
                             capture_output=True, text=True)
    assert refused.returncode == 2 and "study folder 'nowhere' is not a directory" in refused.stderr


def test_an_arm_folder_names_its_variant_the_longest_that_ends_it():
    assert arm_variant("bitflip-12-oymb-her-0123456789", ["her", "oymb", "oymb-her"]) == "oymb-her"
    assert arm_variant("bitflip-12-her-0123456789", ["her", "oymb", "oymb-her"]) == "her"
    assert arm_variant("bitflip-12-per-0123456789", ["her", "oymb"]) is None


def test_against_an_unknown_reference_cell_says_which_cells_there_are():
    import pandas as pd

    from oymb.analysis.why import against

    rows = pd.DataFrame({"cell": ["x"], "variant": ["oymb"], "baseline": ["her"]})
    with pytest.raises(ValueError, match=r"unknown reference cell 'nope'; expected one of x, y$"):
        against(rows, {"x": (None, None), "y": (None, None)}, "nope")


def test_each_committed_notebook_record_is_the_job_its_header_derives():
    """The freshness record of every study's notebook lists what its header makes the job read and
    write: a header edit that would make the committed notebook stale fails here, not in a clone."""
    from oymb.experiments.studies import PIPELINE, notebook_job

    headers = {h.name: h for h in study_headers(STUDIES)}
    for h in headers.values():
        if h.target == PIPELINE:
            continue
        job = notebook_job(h, headers)
        record = json.loads((ROOT / "data" / ".make" / f"{job.name}.json").read_text())
        assert record["parameters"] == list(job.parameters), h.name
        writes = {f"data/notebooks/{job.name}.ipynb", *(f"data/{p}" for p in job.outputs)}
        assert set(record["outputs"]) == writes, h.name
        read = set(record["inputs"])
        named = {job.notebook, *job.sources, f"build/code/{job.code_file}.txt"}
        assert named <= read, (h.name, named - read)
        folders = [*job.data, *(["data/results"] * job.results)]
        rest = read - named
        assert all(any(p.startswith(f"{f}/") for f in folders) for p in rest), (h.name, rest)
        assert all(any(p.startswith(f"{f}/") for p in rest) for f in folders), h.name


def test_a_new_study_with_hypotheses_on_the_generic_notebook_judges_them(tmp_path):
    body = BODY + '[cells.b]\ntask = "bitflip-8"\nruns = 2\nlam = 0.5\nlam_limit = 0.5\n' \
        '[hypotheses.h]\nfamily = "f"\ntext = "t"\ncells = ["a", "b"]\ncompare = [["oymb", "her"]]\n'
    path = headed(tmp_path, '[study]\nkind = "exploratory"\nrecord = "data/new"\n', body)
    (tmp_path / "oymb" / "analysis" / "confirm_report.py").write_text(
        (ROOT / "oymb" / "analysis" / "confirm_report.py").read_text())
    h = study_header(path)
    assert "tables/new_hypotheses.csv" in h.writes and "confirm_report.hypothesis_table" in h.analyses
    bare = headed(tmp_path / "bare", '[study]\nkind = "pilot"\nrecord = "data/new"\n')
    assert "confirm_report.hypothesis_table" not in study_header(bare).analyses
    assert "tables/new_hypotheses.csv" not in study_header(bare).writes


@pytest.mark.parametrize("header, message", [
    ('[study]\nkind = "pilot"\nrecord = "data/study"\n', "record 'data/study' is "),
    ('[study]\nkind = "pilot"\nrecord = "data/x"\ntarget = "zoo"\n', "target 'zoo' is "),
    ('[study]\nkind = "pilot"\nrecord = "data/x"\ntarget = "test"\n', "target 'test' is one of the Makefile"),
    ('[study]\nkind = "pilot"\nrecord = "data/x"\nprefix = "report"\n', "prefix 'report' is one of the"),
])
def test_a_study_that_would_take_another_ones_target_job_or_record_gets_no_rules(tmp_path, header, message):
    import shutil

    folder = tmp_path / "studies"
    shutil.copytree(STUDIES, folder)
    (tmp_path / "notebooks").symlink_to(ROOT / "notebooks")
    (tmp_path / "oymb").symlink_to(ROOT / "oymb")
    (folder / "extra.toml").write_text(header + "\n" + BODY)
    with pytest.raises(ValueError, match=message):
        rules(folder)


def test_a_study_naming_an_unknown_variant_gets_one_line_and_no_rules(tmp_path):
    """make's rules and code files come from one run of studies.py: a cell naming a variant the
    registry lacks stops it with one line naming the study, before any rule is written."""
    folder = tmp_path / "studies"
    folder.mkdir()
    (folder / "new.toml").write_text('[study]\nkind = "pilot"\nrecord = "data/new"\n\n'
                                     '[cells.a]\ntask = "bitflip-8"\nvariants = ["her", "nope"]\n')
    made = tmp_path / "build" / "studies.mk"
    script = ROOT / "oymb" / "experiments" / "studies.py"
    done = subprocess.run([sys.executable, str(script), "rules", str(made)], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 2 and not made.exists()
    assert done.stderr.count("\n") == 1
    assert "new.toml: unknown variant 'nope'; expected one of:" in done.stderr


def test_readme_lists_every_study_as_the_studies_command_writes_it():
    listed = subprocess.run([sys.executable, "-m", "oymb", "studies"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout
    readme = (ROOT / "README.md").read_text()
    start, end = readme.index("<!-- studies -->\n"), readme.index("<!-- /studies -->")
    assert readme[start + len("<!-- studies -->\n"):end] == listed, "paste python -m oymb studies in README"
    for h in study_headers(STUDIES):
        assert (ROOT / "docs" / "studies" / f"{h.name}.md").exists(), h.name
