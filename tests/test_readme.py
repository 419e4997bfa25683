"""The README's code works: its Python blocks run, its commands name real modules and flags.

Also the documentation's bars: the README and the benchmarks page stay short, the changelog
and the license exist, and no Markdown file speaks of how the work was organised.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
COMMAND_PAGES = (
    README,
    ROOT / "docs" / "TRAINING.md",
    ROOT / "docs" / "SCALE_OUT.md",
    ROOT / "docs" / "TARGETS.md",
)
"""The pages whose python commands are checked against the programs' --help."""
BLOCK_TIMEOUT_S = 120
HELP_TIMEOUT_S = 120
SIZE_LIMITS_BYTES = {"README.md": 12_000, "benchmarks/README.md": 6_000}
# History wording the documentation must not use (matched case-insensitively).
BANNED_WORDS = ("session", "earlier build")

_FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def code_blocks(text: str, language: str) -> list[str]:
    """The bodies of the fenced blocks of ``language`` in Markdown ``text``, in order."""
    return [body for lang, body in _FENCE.findall(text) if lang == language]


def shell_commands(block: str) -> list[str]:
    """The commands of a bash block: continuation lines joined, comments and blanks dropped."""
    joined = re.sub(r"\\\n", " ", block)
    commands = []
    for line in joined.splitlines():
        tokens = shlex.split(line, comments=True)
        if tokens:
            commands.append(shlex.join(tokens))
    return commands


def python_invocation(command: str) -> tuple[list[str], list[str]] | None:
    """For a ``python -m MODULE ...`` or ``python SCRIPT.py ...`` command: the arguments that
    start the program (``["-m", MODULE]`` or ``[SCRIPT]``) and the ``--flags`` it uses
    (without their ``=value``); None for any other command.

    Raises:
        ValueError: a python command that is neither form.
    """
    tokens = shlex.split(command)
    if not tokens or tokens[0] not in ("python", "python3"):
        return None
    if len(tokens) >= 3 and tokens[1] == "-m":
        program, rest = tokens[1:3], tokens[3:]
        if rest[:1] == ["--engine"] and len(rest) >= 2:  # its flags are the engine's
            program, rest = program + rest[:2], rest[2:]
    elif len(tokens) >= 2 and tokens[1].endswith(".py"):
        program, rest = tokens[1:2], tokens[2:]
    else:
        raise ValueError(f"README command {command!r}: expected python -m MODULE or SCRIPT.py")
    flags = [t.split("=", 1)[0] for t in rest if t.startswith("--")]
    return program, flags


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env.setdefault("OMP_NUM_THREADS", "1")
    env["MPLBACKEND"] = "Agg"
    return env


def _readme_text() -> str:
    return README.read_text(encoding="utf-8")


# ------------------------------------------------------------------- helpers' own tests
def test_code_blocks_and_commands_are_parsed():
    text = "x\n```python\nprint(1)\n```\n```bash\npython -m a.b --x 1 \\\n    --y=2  # c\n\n```\n"
    assert code_blocks(text, "python") == ["print(1)\n"]
    (bash,) = code_blocks(text, "bash")
    assert shell_commands(bash) == ["python -m a.b --x 1 --y=2"]
    assert python_invocation("python -m a.b --x 1 --y=2") == (["-m", "a.b"], ["--x", "--y"])
    assert python_invocation("python tools/s.py --steps 3") == (["tools/s.py"], ["--steps"])
    assert python_invocation("make test") is None
    assert python_invocation("python -m a.t --engine r --x 1") == (
        ["-m", "a.t", "--engine", "r"],
        ["--x"],
    )
    with pytest.raises(ValueError, match="python -c 1"):
        python_invocation("python -c 1")


# ------------------------------------------------------------------------ the README
PYTHON_BLOCKS = code_blocks(_readme_text(), "python")


def test_readme_has_python_blocks():
    assert PYTHON_BLOCKS, "README.md has no ```python block to run"


@pytest.mark.parametrize("index", range(len(PYTHON_BLOCKS)), ids=lambda i: f"block{i + 1}")
def test_readme_python_block_runs(index):
    block = PYTHON_BLOCKS[index]
    try:
        done = subprocess.run(
            [sys.executable, "-c", block],
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=BLOCK_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"README python block {index + 1} ran over {BLOCK_TIMEOUT_S} s:\n{block}")
    if done.returncode != 0:
        pytest.fail(
            f"README python block {index + 1} failed (exit {done.returncode}):\n{block}\n"
            f"--- stderr (end) ---\n{done.stderr[-3000:]}"
        )


def _readme_python_commands() -> dict[tuple[str, ...], list[tuple[str, list[str]]]]:
    """Every python command of the bash blocks of :data:`COMMAND_PAGES`, grouped by the
    program it runs."""
    by_program: dict[tuple[str, ...], list[tuple[str, list[str]]]] = {}
    blocks = [b for page in COMMAND_PAGES for b in code_blocks(page.read_text("utf-8"), "bash")]
    for block in blocks:
        for command in shell_commands(block):
            found = python_invocation(command)
            if found is not None:
                program, flags = found
                by_program.setdefault(tuple(program), []).append((command, flags))
    return by_program


def test_readme_commands_name_real_programs_and_flags():
    by_program = _readme_python_commands()
    assert by_program, "README.md's bash blocks hold no python command"
    problems = []
    for program, uses in sorted(by_program.items()):
        name = " ".join(program)
        done = subprocess.run(
            [sys.executable, *program, "--help"],
            cwd=ROOT,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=HELP_TIMEOUT_S,
        )
        if done.returncode != 0:
            problems.append(f"python {name} --help exits {done.returncode}: {done.stderr[-500:]}")
            continue
        for command, flags in uses:
            missing = [
                f
                for f in flags
                if not re.search(rf"(?<![\w-]){re.escape(f)}(?![\w-])", done.stdout)
            ]
            if missing:
                problems.append(f"{command!r}: python {name} --help does not list {missing}")
    assert not problems, "\n".join(problems)


def test_readme_make_targets_exist():
    targets = set(re.findall(r"^([\w-]+):", (ROOT / "Makefile").read_text(), re.MULTILINE))
    used = [
        c.split()[1]
        for block in code_blocks(_readme_text(), "bash")
        for c in shell_commands(block)
        if c.startswith("make ")
    ]
    assert used, "README.md names no make target"
    assert set(used) <= targets, f"make targets not in the Makefile: {sorted(set(used) - targets)}"


# ------------------------------------------------------------------------ the docs' bars
@pytest.mark.parametrize("name", sorted(SIZE_LIMITS_BYTES))
def test_page_size(name):
    size = (ROOT / name).stat().st_size
    assert size <= SIZE_LIMITS_BYTES[name], f"{name}: {size} bytes > {SIZE_LIMITS_BYTES[name]}"


def test_changelog_and_license_exist():
    assert (ROOT / "CHANGELOG.md").read_text(encoding="utf-8").startswith("# Changelog")
    assert "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")


def _markdown_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: the tracked Markdown files are unknown")
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "*.md"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return [ROOT / p for p in listed if (ROOT / p).exists()]


def test_no_history_wording_in_markdown():
    files = _markdown_files()
    assert README in files
    hits = []
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for word in BANNED_WORDS:
                if word in line.lower():
                    hits.append(f"{path.relative_to(ROOT)}:{number}: {word!r}: {line.strip()}")
    assert not hits, "history wording in Markdown files:\n" + "\n".join(hits)
