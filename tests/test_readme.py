"""The README as executable documentation: every fenced block in it is a shipped file, a
command this test runs, or a command checked structurally, so the docs cannot drift.

Each block carries a marker on the line right above its fence (an HTML comment, invisible
when the README is rendered):

- ``<!-- file: PATH -->``: a YAML block that is the shipped file PATH, byte for byte;
  ``<!-- excerpt: PATH -->``: a contiguous run of PATH's lines.
- ``<!-- run -->`` or ``<!-- run: exit N -->``: a shell block run as written (``bash -e``) in
  a real subprocess, in a temporary copy of the checkout, with the installed ``cps`` first
  on PATH; it must exit 0 (or N) within ``RUN_TIMEOUT``.
- ``<!-- checked: NAME -->``: a block this file checks structurally (``CHECKS`` below):
  the README's two main commands (running the test command here would run this test
  inside itself) and a configuration shown for another repository.
- ``<!-- not run: REASON -->``: a block no test runs, with the reason; kept to what needs
  the rig's hardware (none today).

A block without a marker fails the test, so a new example is checked from the start.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from helpers.emulated_runs import late_step_saturation

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BIN = Path(sys.executable).parent              # the installation under test: its cps, its pytest
RUN_TIMEOUT = 900                               # s: a first daq run compiles the emulated rig

FENCE = re.compile(r"^(?P<indent> *)```(?P<lang>[A-Za-z0-9_-]*)\s*$")
MARKER = re.compile(r"^\s*<!--\s*(?P<kind>file|excerpt|run|checked|not run)\s*(?::\s*(?P<arg>.*?))?\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    line: int            # 1-based line of the opening fence
    lang: str
    text: str            # the content, dedented by the fence's indentation
    kind: str            # the marker's kind, "" when the block has none
    arg: str

    @property
    def id(self) -> str:
        return f"line{self.line}-{self.kind or 'unmarked'}"


def blocks(text: str) -> list[Block]:
    """The README's fenced code blocks with the marker on the line above each."""
    lines = text.splitlines()
    found, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m or not m["lang"]:
            i += 1
            continue
        indent, start = len(m["indent"]), i
        body = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        assert i < len(lines), f"README.md:{start + 1}: the code block is not closed"
        mark = MARKER.match(lines[start - 1]) if start else None
        found.append(Block(start + 1, m["lang"], "\n".join(body) + "\n",
                           mark["kind"] if mark else "", (mark["arg"] or "") if mark else ""))
        i += 1
    return found


BLOCKS = blocks(README.read_text(encoding="utf-8"))


def test_every_block_is_accounted_for():
    assert len(BLOCKS) >= 7, [b.id for b in BLOCKS]
    unmarked = [b.line for b in BLOCKS if not b.kind]
    assert not unmarked, (f"README.md lines {unmarked}: a code block without a marker "
                          "(<!-- file: ... -->, <!-- run -->, ...; see tests/test_readme.py)")
    for b in BLOCKS:
        if b.kind in ("file", "excerpt"):
            assert b.lang == "yaml", b
        if b.kind == "run":
            assert b.lang == "bash", b
            assert b.arg == "" or re.fullmatch(r"exit \d+(\|3)?", b.arg), b
        if b.kind == "checked":
            assert b.arg in CHECKS, f"README.md:{b.line}: no structural check named {b.arg!r}"
        if b.kind == "not run":
            assert len(b.arg) > 10, f"README.md:{b.line}: say why the block is not run"
    # the list of blocks no test runs stays short and honest
    assert sum(b.kind == "not run" for b in BLOCKS) <= 2
    # every shipped recipe the README shows by example is the file itself
    assert any(b.kind == "file" and b.arg.startswith("recipes/") for b in BLOCKS)


# --- shipped files --------------------------------------------------------------------------
@pytest.mark.parametrize("block", [b for b in BLOCKS if b.kind in ("file", "excerpt")],
                         ids=lambda b: b.id)
def test_shown_file_is_the_shipped_file(block):
    path = ROOT / block.arg
    assert path.is_file(), f"README.md:{block.line}: {block.arg} is not a file of the checkout"
    shipped = path.read_text(encoding="utf-8")
    if block.kind == "file":
        assert block.text == shipped, f"README.md:{block.line} differs from {block.arg}"
    else:
        shown, lines = block.text.splitlines(), shipped.splitlines()
        starts = [k for k in range(len(lines) - len(shown) + 1) if lines[k:k + len(shown)] == shown]
        assert starts, f"README.md:{block.line} is not a contiguous excerpt of {block.arg}"
    yaml.safe_load(block.text)                  # and what is shown parses


# --- commands run as written ----------------------------------------------------------------
def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
    except (OSError, subprocess.CalledProcessError):
        return []
    return [p for p in out.split("\0") if p]


@pytest.fixture(scope="module")
def checkout(tmp_path_factory) -> Path:
    """A temporary copy of the checkout (its tracked files, as they are in the work tree,
    or the whole tree less results and virtualenvs outside git), itself a git repository."""
    copy = tmp_path_factory.mktemp("readme") / "cps"
    tracked = _tracked_files()
    if tracked:
        for rel in tracked:
            src = ROOT / rel
            if src.is_file():
                (copy / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, copy / rel)
    else:
        shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(
            ".git", "results", ".venv", ".ci-venv", "__pycache__", "*.egg-info"))
    subprocess.run(["git", "init", "-q"], cwd=copy, check=True)
    return copy


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env.pop("CPS_UPDATE_BAD_INPUTS", None)
    return env


def run_shell(script: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=RUN_TIMEOUT,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.kind == "run"], ids=lambda b: b.id)
def test_command_runs_as_written(block, checkout):
    expected = int(block.arg.split()[1].split("|")[0]) if block.arg else 0
    done = run_shell(block.text, checkout)
    if block.arg.endswith("|3") and done.returncode == 3:
        # "exit 0|3": the emulated rig's real-time loop on a machine too busy for it
        assert late_step_saturation(done.stderr), done.stderr[-3000:]
        return
    assert done.returncode == expected, (
        f"README.md:{block.line}: exit {done.returncode}, the README says {expected}\n"
        f"{block.text}\nstderr:\n{done.stderr[-3000:]}")


# --- checked structurally -------------------------------------------------------------------
def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _setup_then(block: Block) -> list[str]:
    """The README's set-up (a venv, cps installed with its test extra), then what runs in
    it: the words of the last command, its program taken from the venv."""
    parts = [p.strip() for p in block.text.strip().split(" && ")]
    assert len(parts) == 3, block.text
    assert shlex.split(parts[0]) == ["python3", "-m", "venv", ".venv"]
    assert shlex.split(parts[1]) == [".venv/bin/pip", "install", "-q", ".[test]"]
    assert "pytest>=8" in _project()["project"]["optional-dependencies"]["test"]
    words = shlex.split(parts[2])
    assert words[0].startswith(".venv/bin/"), words
    return [words[0].removeprefix(".venv/bin/"), *words[1:]]


def check_main_job(block: Block, checkout: Path) -> None:
    """The first command: its run is run here with the installed cps (the install itself
    is .ci/run's), writes the file the README names, and ``cps show`` reads it."""
    words = _setup_then(block)
    assert words[0] == "cps" and "cps" in _project()["project"]["scripts"], words
    before = set((checkout / "results").glob("*.h5"))
    done = run_shell(shlex.join(words), checkout)
    assert done.returncode == 0, done.stderr[-3000:]
    stem = Path(words[2]).stem
    (made,) = set((checkout / "results").glob(f"{stem}-*.h5")) - before
    assert re.fullmatch(rf"{re.escape(stem)}-\d{{8}}T\d{{6}}Z\.h5", made.name), made.name
    shown = run_shell(f"cps show {shlex.quote(str(made.relative_to(checkout)))}", checkout)
    assert shown.returncode == 0 and stem in shown.stdout, shown.stderr[-2000:]


def check_test_command(block: Block, checkout: Path) -> None:
    """The second command is what CI runs: plain ``pytest`` in the venv, whose configuration
    collects this folder (so this test is part of it). Not run here: it would run itself."""
    assert _setup_then(block) == ["pytest"]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "\"$VENV/bin/pip\" install -q '.[test]'" in ci
    assert ci.rstrip().splitlines()[-1].strip() == '"$VENV/bin/pytest"'
    options = _project()["tool"]["pytest"]["ini_options"]
    assert options["testpaths"] == ["tests"] and Path(__file__).parent == ROOT / "tests"


def check_pre_commit_config(block: Block, checkout: Path) -> None:
    """Another repository's .pre-commit-config.yaml: the hooks it names are this one's."""
    config = yaml.safe_load(block.text)
    hooks = {h["id"] for h in yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())}
    (repo,) = config["repos"]
    assert {"repo", "rev", "hooks"} <= set(repo)
    assert {h["id"] for h in repo["hooks"]} <= hooks, (repo["hooks"], hooks)


CHECKS = {"main-job": check_main_job, "test-command": check_test_command,
          "pre-commit-config": check_pre_commit_config}


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.kind == "checked"], ids=lambda b: b.id)
def test_checked_block(block, checkout):
    CHECKS[block.arg](block, checkout)


# --- the parser itself ----------------------------------------------------------------------
def test_blocks_are_found_with_their_markers():
    text = ("intro\n<!-- file: recipes/a.yaml -->\n```yaml\na: 1\n```\n"
            "  <!-- run: exit 3 -->\n  ```bash\n  cps run x\n  ```\n"
            "```bash\necho unmarked\n```\n")
    got = blocks(text)
    assert [(b.line, b.lang, b.kind, b.arg, b.text) for b in got] == [
        (3, "yaml", "file", "recipes/a.yaml", "a: 1\n"),
        (7, "bash", "run", "exit 3", "cps run x\n"),
        (10, "bash", "", "", "echo unmarked\n")]


def test_a_drifted_recipe_is_caught():
    shown = (ROOT / "recipes" / "active-pitch-validation.yaml").read_text().replace(
        "skip_cycles: 8", "skip_cycles: 5")
    block = Block(1, "yaml", shown, "file", "recipes/active-pitch-validation.yaml")
    with pytest.raises(AssertionError, match="differs"):
        test_shown_file_is_the_shipped_file(block)
