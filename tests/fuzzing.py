"""Running a fuzz case in a child process with a deadline and a memory limit.

Every case of the tests/test_fuzz_*.py suites runs in a fresh ``python`` whose address space is
capped with ``resource.setrlimit(RLIMIT_AS)`` (so a reader that tries to allocate gigabytes
fails there with MemoryError instead of taking the machine) and which is killed when it
outlives its deadline (``subprocess`` timeout: a hang fails the test, it never stalls the
suite). A child reports its results as one JSON line on stdout.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import textwrap
import time
from pathlib import Path

#: Address-space limit of a child: the package with numba, pandas and pyarrow loaded takes
#: ~0.9 GB of virtual memory; 2.5 GB leaves room for work, never for a multi-GB allocation.
CHILD_MEMORY = int(2.5 * 2**30)
#: Default deadline of a child, seconds of wall time (generous: the machine is shared).
CHILD_TIMEOUT = 120.0
ROOT = Path(__file__).resolve().parents[1]
#: A child that runs ``tissuestress.cli.main(argv)`` for each case of ``{cases}`` (a dict
#: name -> argv) in turn and prints ``{name: [exit code, the end of stderr]}`` as JSON.
CLI_LOOP = """
    import contextlib, io, json, sys
    from tissuestress import cli
    cases = {cases!r}
    out = {{}}
    for name, argv in cases.items():
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = cli.main(argv)
            except SystemExit as exc:  # argparse: a bad type or choice
                rc = exc.code
        out[name] = [rc, err.getvalue()[-600:]]
    print(json.dumps(out))
"""


def _limit(mem: int):
    def set_limits():
        resource.setrlimit(resource.RLIMIT_AS, (mem, mem))

    return set_limits


def run_child(code: str | None = None, argv: list[str] | None = None, *,
              timeout: float = CHILD_TIMEOUT, memory: int = CHILD_MEMORY, cwd=None,
              env: dict | None = None) -> dict:
    """Run ``python -c code`` (or ``python -m tissuestress argv``) limited in memory and time.

    Returns
    -------
    dict
        ``rc`` (exit code), ``out`` and ``err`` (text), ``seconds`` (wall time) and ``data``
        (the last stdout line parsed as JSON, or None).

    Raises
    ------
    AssertionError
        The child did not finish within ``timeout`` seconds (it is killed).
    """
    if (code is None) == (argv is None):
        raise ValueError("give code or argv")
    cmd = [sys.executable, "-c", textwrap.dedent(code)] if code is not None else \
        [sys.executable, "-m", "tissuestress", *map(str, argv)]
    full_env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), str(ROOT / "plugins"), os.environ.get("PYTHONPATH", "")]),
        "PYTHONFAULTHANDLER": "1", **(env or {})}
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd,
                              env=full_env, preexec_fn=_limit(memory))
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f"the child did not finish within {timeout:g} s: {cmd[2:][:3]}\n"
                             f"{(exc.stderr or b'')[-2000:]!r}") from None
    seconds = time.monotonic() - t0
    data = None
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if lines:
        try:
            data = json.loads(lines[-1])
        except ValueError:
            data = None
    return {"rc": proc.returncode, "out": proc.stdout, "err": proc.stderr,
            "seconds": seconds, "data": data}


def assert_clean(res: dict) -> None:
    """No Python traceback, no thread exception and no MemoryError in a child's output."""
    text = res["out"] + res["err"]
    for bad in ("Traceback", "Exception in thread", "MemoryError"):
        assert bad not in text, f"{bad} in the output:\n{text[-3000:]}"
