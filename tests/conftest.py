"""Shared fixtures: one seeded generator, the lab-like rig, the shared real-data folder, the
command line run with every optional extra hidden, and the sample movie processed once."""

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

# The session runs the sample movie's `hullrec process` beside the other tests, one on each
# of two cores: BLAS threads of either (numpy's linear algebra here is small) would only
# take turns with the other. Set before numpy is loaded; subprocesses inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from calibration.synthetic import lab_rig  # noqa: E402

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def rng():
    """The one seeded random generator of a test."""
    return np.random.default_rng(20151215)


@pytest.fixture(scope="session")
def rig():
    """Three near-orthogonal 512x512 cameras, f ≈ 6000 px, ≈ 40 µm/px (like the lab's)."""
    return lab_rig(seed=7)


@pytest.fixture
def shared_data():
    """Optional real data in a ``shared/data`` folder beside the checkout (a Phantom .cine, a
    flydra calibration, real backgrounds); the test is skipped when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


#: Top-level modules that only the optional extras install.
OPTIONAL_MODULES = ("pims", "dask", "distributed", "pytest", "_pytest", "hypothesis")

_BLOCKER = f"""
import importlib.abc, sys
class _HideExtras(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {OPTIONAL_MODULES!r}:
            raise ImportError(f"No module named {{name!r}} (hidden: optional extra)")
for _m in [m for m in sys.modules if m.split(".")[0] in {OPTIONAL_MODULES!r}]:
    del sys.modules[_m]
sys.meta_path.insert(0, _HideExtras())
"""

_MAIN = _BLOCKER + """
sys.argv = ["hullrec", *sys.argv[1:]]
from pipeline.cli import main
main()
"""

_MANY = _BLOCKER + f"""
import json
from click.testing import CliRunner
from pipeline.cli import cli
hidden = []
for m in {OPTIONAL_MODULES!r}:
    try:
        __import__(m)
    except ImportError:
        hidden.append(m)
runs = []
for args in json.loads(sys.argv[1]):
    r = CliRunner().invoke(cli, args)
    runs.append({{"args": args, "exit_code": r.exit_code, "output": r.output,
                  "exception": None if r.exception is None or isinstance(r.exception, SystemExit)
                  else repr(r.exception)}})
print(json.dumps({{"hidden": hidden, "runs": runs}}))
"""


def _env() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # the package as installed, not a source tree by accident
    return env


def start_hullrec(args: list[str], cwd: Path) -> subprocess.Popen:
    """Start ``hullrec ARGS`` (the console script's entry point) with the extras hidden."""
    return subprocess.Popen([sys.executable, "-c", _MAIN, *map(str, args)], cwd=cwd,
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(proc: subprocess.Popen, timeout: float = 600) -> subprocess.CompletedProcess:
    """Wait for a started command; its exit status and output."""
    out, err = proc.communicate(timeout=timeout)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def invoke_many(commands: list[list[str]], cwd: Path) -> dict:
    """Several ``hullrec`` invocations in one subprocess with the extras hidden.

    Returns ``{"hidden": [modules that failed to import], "runs": [{"args", "exit_code",
    "output", "exception"}, ...]}``.
    """
    proc = subprocess.run([sys.executable, "-c", _MANY, json.dumps(commands)], cwd=cwd,
                          env=_env(), capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"the CLI subprocess failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "pitch-up"


@pytest.fixture(scope="session")
def without_extras():
    """The command line with pims, Dask and the test tools hidden: ``.invoke_many(commands,
    cwd)`` (many invocations in one subprocess; the sample's ``hullrec process`` runs through
    the console script's entry point in ``_sample_run``); ``.modules``, the hidden modules."""
    return SimpleNamespace(invoke_many=invoke_many, modules=OPTIONAL_MODULES)


@pytest.fixture(scope="session", autouse=True)
def _sample_run(request, tmp_path_factory):
    """``hullrec process sample_data/pitch-up -o OUT``, started when the session starts (if a
    selected test needs it) so that it runs beside the other tests on the second core. Both
    paths are given relative to the folder it runs in, as a user typing them would."""
    if not any("sample_outputs" in getattr(item, "fixturenames", ())
               for item in request.session.items):
        yield None
        return
    out = tmp_path_factory.mktemp("sample-run") / "out"
    proc = start_hullrec(["process", os.path.relpath(SAMPLE, out.parent), "-o", out.name],
                         cwd=out.parent)
    yield SimpleNamespace(out=out, proc=proc)
    if proc.poll() is None:  # the session ended first (interrupted, or nothing waited)
        proc.kill()
        proc.communicate()


@pytest.fixture(scope="session")
def sample_outputs(_sample_run):
    """``hullrec process sample_data/pitch-up -o OUT`` run once, as a user with a core install
    would (extras hidden): OUT, and the finished process."""
    done = finish(_sample_run.proc)
    return SimpleNamespace(out=_sample_run.out, movie=_sample_run.out / SAMPLE.name, proc=done)


def _corrupted(data: bytes):
    """A hypothesis strategy: ``data`` truncated, partly zero-filled or with bits flipped."""
    from hypothesis import strategies as st

    n = len(data)

    def zero(span):
        b = bytearray(data)
        b[span[0]:span[0] + span[1]] = bytes(len(b[span[0]:span[0] + span[1]]))
        return bytes(b)

    def flip(bits):
        b = bytearray(data)
        for i in bits:
            b[i // 8] ^= 1 << (i % 8)
        return bytes(b)

    return st.one_of(st.integers(0, n - 1).map(lambda k: data[:k]),
                     st.tuples(st.integers(0, n - 1), st.integers(1, max(1, n // 4))).map(zero),
                     st.lists(st.integers(0, 8 * n - 1), min_size=1, max_size=16).map(flip))


def _own_error_or_success(fn, errors) -> None:
    """Run ``fn``: it may succeed or raise one of ``errors`` with a one-line message, nothing
    else (no traceback of another kind reaches a user)."""
    try:
        fn()
    except errors as exc:
        assert "\n" not in str(exc) and str(exc), repr(exc)


@pytest.fixture(scope="session")
def fuzz():
    """Fuzzing helpers: ``.corrupted(data)`` (a strategy of damaged copies of ``data``),
    ``.check(fn, errors)`` and ``.run(test, examples)`` (a hypothesis test of one drawn value,
    seeded, no example database)."""
    return SimpleNamespace(corrupted=_corrupted, check=_own_error_or_success, run=_fuzz_run)


#: Fuzz examples per target: a few in the default suite, many under ``-m slow``.
FUZZ_EXAMPLES = [pytest.param(12, id="short"),
                 pytest.param(300, id="long", marks=pytest.mark.slow)]


def _fuzz_run(strategy, body, examples: int) -> None:
    import signal

    from hypothesis import HealthCheck, given, seed, settings

    def hang(signum, frame):  # not an Exception: no reader's error handling can swallow it
        raise FuzzHang(f"no answer within {FUZZ_HANG_S} s: a hang")

    @seed(20151215)
    @settings(max_examples=examples, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(strategy)
    def run(value):
        old = signal.signal(signal.SIGALRM, hang)
        signal.alarm(FUZZ_HANG_S)
        try:
            body(value)
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)

    run()


#: A damaged input that keeps a reader busy this long counts as a hang (a failure).
FUZZ_HANG_S = 20


class FuzzHang(BaseException):
    """A reader that did not answer in time (raised by the alarm of a fuzz example)."""


@pytest.fixture(params=FUZZ_EXAMPLES)
def fuzz_examples(request):
    """How many damaged inputs a fuzz test tries."""
    return request.param
