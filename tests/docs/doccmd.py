"""Runs the commands that README.md and the user guide show, so a renamed
flag breaks the build instead of the reader.

Format (what the documents use):

- a fenced block whose info string is ``console`` holds commands: lines
  starting with ``$ `` (a trailing backslash continues a command on the
  next line); the lines after a command, up to the next ``$ `` line, are
  its expected output. Expected lines are matched in order against the
  command's stdout + stderr: ``...`` alone on a line skips any number of
  lines, ``[..]`` inside a line matches any text. No expected lines: only
  the exit status is checked (0).
- a fenced block whose info string is ``python`` runs as a script with
  the venv's Python (its exit status must be 0).
- a fenced block whose info string is ``sh`` (the long runs behind the
  results tables) is not run: every ``impactobs``/``impactobs-lcm``
  command in it must name a subcommand that exists and only flags that
  subcommand's ``--help`` lists (`check_flags`), so a renamed flag still
  fails the build;
- ``<!-- doc-test: file PATH -->`` right before a block of any language
  writes the block's text to PATH (relative to the repository root, under
  out/), so a model file the text shows is the one the commands use;
- ``<!-- doc-test: skip REASON -->`` right before a block leaves it out
  (the reason is required); ``<!-- doc-test: timeout S -->`` lets each
  command of the block run S seconds and counts being stopped at S as
  success (for servers such as the LCM node).

Each command runs in its own bash at the repository root (files that
earlier commands wrote carry over, shell variables do not), with target/release and
the venv's bin first on PATH and inside a private network namespace when
the process may create one (the LCM examples use multicast on loopback).
"""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_TIMEOUT = 600


@dataclasses.dataclass
class Command:
    text: str
    expected: list[str]
    line: int
    timeout: float | None = None  # run this long, being stopped then is success


@dataclasses.dataclass
class Block:
    kind: str  # "console", "python" or "file"
    line: int
    commands: list[Command]
    source: str = ""
    timeout: float | None = None
    path: str = ""  # for "file" blocks


_FENCE = re.compile(r"^(\s*)(```+|~~~+)\s*([A-Za-z0-9_+-]*)")
_MARK = re.compile(r"<!--\s*doc-test:\s*(\w+)\s*(.*?)\s*-->")


def parse(text: str) -> list[Block]:
    """The runnable blocks of a Markdown document, in order."""
    lines = text.splitlines()
    blocks: list[Block] = []
    i = 0
    mark: tuple[str, str] | None = None
    while i < len(lines):
        m = _MARK.search(lines[i])
        if m:
            mark = (m.group(1), m.group(2))
            if mark[0] == "skip" and not mark[1]:
                raise ValueError(f"line {i + 1}: doc-test skip needs a reason")
            if mark[0] == "file" and not mark[1].startswith("out/"):
                raise ValueError(f"line {i + 1}: doc-test file must write under out/")
            if mark[0] not in ("skip", "timeout", "file"):
                raise ValueError(f"line {i + 1}: unknown doc-test marker {mark[0]!r}")
            i += 1
            continue
        f = _FENCE.match(lines[i])
        if not f:
            if lines[i].strip():
                mark = None
            i += 1
            continue
        fence, lang, start = f.group(2), f.group(3), i + 1
        body: list[str] = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i])
            i += 1
        i += 1
        this_mark, mark = mark, None
        if this_mark and this_mark[0] == "file":
            blocks.append(Block("file", start, [], "\n".join(body) + "\n", path=this_mark[1]))
            continue
        if lang not in ("console", "python") or (this_mark and this_mark[0] == "skip"):
            continue
        timeout = float(this_mark[1]) if this_mark and this_mark[0] == "timeout" else None
        if lang == "python":
            blocks.append(Block("python", start, [], "\n".join(body) + "\n", timeout))
        else:
            blocks.append(Block("console", start, _commands(body, start, timeout), timeout=timeout))
    return blocks


def _commands(body: list[str], start: int, timeout: float | None) -> list[Command]:
    cmds: list[Command] = []
    j = 0
    while j < len(body):
        line = body[j]
        if not line.startswith("$ "):
            if cmds:
                cmds[-1].expected.append(line)
                j += 1
                continue
            raise ValueError(f"line {start + j + 1}: console block text before any '$ ' command")
        text, at = line[2:], start + j + 1
        while text.endswith("\\") and j + 1 < len(body):
            j += 1
            text = text + "\n" + body[j]  # bash reads the continuation itself
        cmds.append(Command(text, [], at, timeout))
        j += 1
    for c in cmds:
        while c.expected and not c.expected[-1].strip():
            c.expected.pop()
    return cmds


def matches(expected: list[str], output: str) -> str | None:
    """None when `output` has the expected lines in order, else why not."""
    got = output.splitlines()
    pos = 0
    skipping = False
    for e in expected:
        if e.strip() == "...":
            skipping = True
            continue
        pat = re.compile("^" + ".*".join(re.escape(p) for p in e.rstrip().split("[..]")) + r"\s*$")
        if skipping:
            while pos < len(got) and not pat.match(got[pos]):
                pos += 1
        if pos >= len(got) or not pat.match(got[pos]):
            near = got[pos] if pos < len(got) else "<end of output>"
            return f"expected {e!r}, got {near!r}"
        pos += 1
        skipping = False
    if not skipping and pos < len(got):
        return f"unexpected extra output {got[pos]!r} (end the expected lines with '...')"
    return None


def environment() -> dict[str, str]:
    env = dict(os.environ)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    env["PATH"] = f"{target / 'release'}:{REPO / '.venv' / 'bin'}:{env.get('PATH', '')}"
    env.setdefault("MPLBACKEND", "Agg")
    return env


def netns_prefix() -> list[str]:
    """Run inside a private network namespace with multicast on loopback
    when we may (root, unshare present); else on the host's network."""
    if os.geteuid() != 0 or subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode != 0:
        return []
    setup = "ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; "
    return ["unshare", "-n", "bash", "-c", setup + 'exec bash "$0"']


def run_document(path: Path) -> list[str]:
    """Runs every block of `path`; returns the failures (empty: all passed)."""
    blocks = parse(path.read_text())
    failures: list[str] = []
    with tempfile.TemporaryDirectory(prefix="doccmd-") as tmp:
        for b in blocks:
            if b.kind == "file":
                dest = REPO / b.path
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_text(b.source)
                continue
            cmds = b.commands if b.kind == "console" else [Command("", [], b.line, b.timeout)]
            for c in cmds:
                if b.kind == "python":
                    script = Path(tmp) / f"block_{b.line}.py"
                    script.write_text(b.source)
                    text = f"python {script}"
                else:
                    text = c.text
                why = _run_one(path, c, text, Path(tmp))
                if why:
                    failures.append(f"{path.name}:{c.line}: {why}")
                    return failures  # later commands usually depend on this one
    return failures


def _run_one(path: Path, c: Command, text: str, tmp: Path) -> str | None:
    script = tmp / "cmd.sh"
    limit = c.timeout if c.timeout is not None else DEFAULT_TIMEOUT
    script.write_text(f"set -e\ncd {sh_quote(str(REPO))}\n{text}\n")
    pre = netns_prefix()
    argv = pre + [str(script)] if pre else ["bash", str(script)]
    # Own process group, so a server the command starts is stopped with it.
    p = subprocess.Popen(argv, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, start_new_session=True)
    try:
        out, _ = p.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            out, _ = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, _ = p.communicate()
        if c.timeout is not None:
            return None
        return f"`{text}` did not finish within {limit} s"
    if p.returncode != 0:
        tail = "\n".join(out.splitlines()[-15:])
        return f"`{text}` exited {p.returncode}:\n{tail}"
    if c.expected:
        why = matches(c.expected, out)
        if why:
            return f"`{text}`: {why}"
    return None


def sh_quote(s: str) -> str:
    return "'" + s.replace("'", "'\\''") + "'"


def documents() -> list[Path]:
    """README.md and every chapter of the guide."""
    docs = [REPO / "README.md"]
    summary = REPO / "docs" / "SUMMARY.md"
    if summary.exists():
        for m in re.finditer(r"\]\(([^)]+\.md)\)", summary.read_text()):
            p = REPO / "docs" / m.group(1)
            if p.exists() and p not in docs:
                docs.append(p)
    return docs


_BINARIES = ("impactobs", "impactobs-lcm")


def sh_commands(text: str) -> list[tuple[int, str]]:
    """(line, command) of every ``sh`` block of a document, continuations
    joined, comments dropped."""
    out: list[tuple[int, str]] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        f = _FENCE.match(lines[i])
        if not f:
            i += 1
            continue
        fence, lang = f.group(2), f.group(3)
        i += 1
        start = i
        body: list[str] = []
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i])
            i += 1
        i += 1
        if lang != "sh":
            continue
        j = 0
        while j < len(body):
            line, at = body[j], start + j + 1
            while line.rstrip().endswith("\\") and j + 1 < len(body):
                j += 1
                line = line.rstrip()[:-1] + " " + body[j]
            out.append((at, line.split(" #")[0] if not line.lstrip().startswith("#") else ""))
            j += 1
    return [(a, c) for a, c in out if c.strip()]


def _help(binary: str, sub: str | None, cache: dict) -> str | None:
    key = (binary, sub)
    if key not in cache:
        target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release" / binary
        argv = [str(target)] + ([sub] if sub else []) + ["--help"]
        p = subprocess.run(argv, capture_output=True, text=True)
        cache[key] = p.stdout if p.returncode == 0 else None
    return cache[key]


def check_flags(text: str) -> list[str]:
    """Every impactobs command of the ``sh`` blocks: subcommand and flags exist."""
    problems: list[str] = []
    cache: dict = {}
    for line, cmd in sh_commands(text):
        for part in re.split(r"\s*(?:&&|\|\||;|\|)\s*", cmd):
            words = part.split()
            for k, w in enumerate(words):
                base = w.rsplit("/", 1)[-1]
                if base in _BINARIES or w in ("$B", "${B}"):
                    binary = base if base in _BINARIES else "impactobs"
                    rest = words[k + 1:]
                    top = _help(binary, None, cache) or ""
                    sub = rest[0] if rest and not rest[0].startswith("-") and re.search(rf"^\s+{re.escape(rest[0])}\b", top, re.M) else None
                    h = _help(binary, sub, cache)
                    if h is None:
                        problems.append(f"line {line}: `{binary} {sub or ''} --help` fails")
                        break
                    for flag in (x.split("=")[0] for x in rest if x.startswith("--")):
                        if not re.search(rf"(^|[\s,]){re.escape(flag)}\b", h):
                            problems.append(f"line {line}: `{binary} {sub or ''}` has no flag {flag}")
                    break
    return problems
