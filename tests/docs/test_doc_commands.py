"""Every command README.md and the user guide show runs, with the output
they show where it is deterministic (tests/docs/doccmd.py has the format)."""

import re
import subprocess
from pathlib import Path

import pytest

import doccmd

DOCS = doccmd.documents()


@pytest.mark.parametrize("doc", DOCS, ids=[str(p.relative_to(doccmd.REPO)) for p in DOCS])
def test_documented_commands_run(doc):
    blocks = doccmd.parse(doc.read_text())
    before = _untracked_outside_out()
    failures = doccmd.run_document(doc)
    assert not failures, "\n".join(failures)
    assert _untracked_outside_out() == before, "documented commands wrote files outside out/"


def _untracked_outside_out():
    r = subprocess.run(["git", "status", "--porcelain", "--ignored"], cwd=doccmd.REPO,
                       capture_output=True, text=True, check=True)
    return sorted(l for l in r.stdout.splitlines() if not l[3:].startswith(("out/", "target/", ".venv/"))
                  and "__pycache__" not in l)


def test_the_guide_is_listed_and_every_chapter_exists():
    summary = doccmd.REPO / "docs" / "SUMMARY.md"
    assert summary.exists()
    assert len(DOCS) >= 8, [str(d) for d in DOCS]


def test_parser_reads_commands_continuations_and_expected_output():
    text = """intro
```console
$ impactobs simulate --dt 1e-4 \\
    --steps 3 --out out/x.csv
$ echo hello
hello
...
```
<!-- doc-test: skip needs a rig -->
```console
$ impactobs-lcm --lcm-url udpm://real-rig
```
```python
print(1)
```
"""
    blocks = doccmd.parse(text)
    assert [b.kind for b in blocks] == ["console", "python"]
    c = blocks[0].commands
    assert c[0].text == "impactobs simulate --dt 1e-4 \\\n    --steps 3 --out out/x.csv"
    assert c[0].expected == [] and c[1].expected == ["hello", "..."]
    with pytest.raises(ValueError, match="reason"):
        doccmd.parse("<!-- doc-test: skip -->\n```console\n$ true\n```\n")


def test_matcher_wildcards():
    assert doccmd.matches(["a [..] c", "..."], "a bbb c\nmore\n") is None
    assert doccmd.matches(["a", "b"], "a\nx\n") is not None
    assert doccmd.matches(["...", "z"], "a\nb\nz\n") is None
    assert doccmd.matches(["a"], "a\nb\n") is not None


def test_a_renamed_flag_fails_the_harness(tmp_path):
    # The guarantee this file exists for: a documented flag that the CLI no
    # longer knows makes the document fail.
    good = "```console\n$ impactobs simulate --dt 1e-4 --steps 3 --out out/doccmd-flag.csv\n```\n"
    bad = good.replace("--steps", "--step-count")
    (tmp_path / "good.md").write_text(good)
    (tmp_path / "bad.md").write_text(bad)
    assert doccmd.run_document(tmp_path / "good.md") == []
    failures = doccmd.run_document(tmp_path / "bad.md")
    assert failures and "--step-count" in failures[0], failures


def test_wrong_expected_output_fails(tmp_path):
    doc = tmp_path / "out.md"
    doc.write_text("```console\n$ echo 0.114\n0.113\n```\n")
    assert doccmd.run_document(doc)


def test_file_blocks_are_written_before_the_commands_that_use_them(tmp_path):
    doc = tmp_path / "file.md"
    doc.write_text("<!-- doc-test: file out/doccmd-file.txt -->\n```toml\nx = 1\n```\n"
                   "```console\n$ cat out/doccmd-file.txt\nx = 1\n```\n")
    assert doccmd.run_document(doc) == []
    with pytest.raises(ValueError, match="under out/"):
        doccmd.parse("<!-- doc-test: file /etc/passwd -->\n```toml\nx\n```\n")


@pytest.mark.parametrize("doc", DOCS, ids=[str(p.relative_to(doccmd.REPO)) for p in DOCS])
def test_flags_of_the_long_runs_exist(doc):
    problems = doccmd.check_flags(doc.read_text())
    assert not problems, "\n".join(problems)


def test_flag_check_catches_a_renamed_flag():
    ok = "```sh\nB=target/release/impactobs\n$B compare --dt6 1e-4 --model-error 0.03   # comment\n```\n"
    assert doccmd.check_flags(ok) == []
    bad = ok.replace("--dt6", "--dt-six")
    assert any("--dt-six" in p for p in doccmd.check_flags(bad))
    assert doccmd.check_flags("```sh\nimpactobs frobnicate --x 1\n```\n")


def _first_flag_command(text: str) -> tuple[str, str]:
    """The document up to the end of its first console block that runs
    impactobs with a flag, and that flag."""
    lines = text.splitlines(keepends=True)
    end = 0
    for b in doccmd.parse(text):
        if b.kind != "console":
            continue
        for c in b.commands:
            if "||" in c.text:  # a command that is expected to fail
                continue
            m = re.search(r"\bimpactobs(?:-lcm)?\b.*?\s(--[a-z][a-z0-9-]*)", c.text, re.S)
            if m:
                # the block's closing fence: the first fence line after the command
                end = next(i for i in range(c.line, len(lines)) if lines[i].lstrip().startswith("```"))
                return "".join(lines[: end + 1]), m.group(1)
    raise AssertionError("no console command with an impactobs flag")


@pytest.mark.parametrize("name", ["README.md", "docs/own-rig.md"])
def test_a_flag_renamed_in_a_copy_of_a_real_document_fails(tmp_path, name):
    # Not a toy document: the real README and guide chapter, cut after
    # their first impactobs command with a flag. The copy passes as it is
    # and fails, naming the flag and the line, once that flag is renamed.
    head, flag = _first_flag_command((doccmd.REPO / name).read_text())
    good, bad = tmp_path / "good.md", tmp_path / "bad.md"
    good.write_text(head)
    renamed = flag + "-renamed"
    bad.write_text(head.replace(flag + " ", renamed + " ", 1).replace(flag + "=", renamed + "=", 1))
    assert renamed in bad.read_text()
    assert doccmd.run_document(good) == []
    failures = doccmd.run_document(bad)
    assert len(failures) == 1 and renamed in failures[0], failures
    assert "bad.md:" in failures[0], failures


def test_the_flag_check_of_the_long_runs_catches_a_renamed_flag_in_a_real_document():
    # The sh blocks (long runs, not executed) of the guide: the first one
    # with an impactobs flag, renamed in a copy, must be reported.
    found = None
    for d in DOCS:
        text = d.read_text()
        for line, cmd in doccmd.sh_commands(text):
            m = re.search(r"(?:impactobs\S*|\$B)\s.*?\s(--[a-z][a-z0-9-]*)", cmd)
            if m:
                found = (d, text, line, m.group(1))
                break
        if found:
            break
    assert found, "some document should show long impactobs runs in sh blocks"
    doc, text, line, flag = found
    assert doccmd.check_flags(text) == [], doc
    lines = text.splitlines(keepends=True)
    at = next(i for i in range(line - 1, len(lines)) if flag in lines[i])  # on the command or its continuation
    lines[at] = lines[at].replace(flag, flag + "-renamed", 1)
    problems = doccmd.check_flags("".join(lines))
    assert any(f"line {line}:" in p and flag + "-renamed" in p for p in problems), (doc, problems)
