"""The C fuzzer (tests/tools/fuzz.c): random legal and illegal FMI call sequences (NaN,
Inf, huge and tiny values, odd times and step sizes, calls in the wrong state) against
every FMU binary, FMI 2 and 3: no crash, no hang, 0 calls over 1 s, 0 Float64 getter
calls returning a non-finite value with OK or Warning (issue 11).

Environment:

* ``STEWARTSIM_FUZZ_CALLS``: calls per binary and seed (two seeds; default 10^4, the CI
  subset; 10^6 for the long run of ``make fuzz``);
* ``STEWARTSIM_FUZZ_CFLAGS``: extra compiler flags for the fuzzer, e.g.
  ``-fsanitize=address,undefined -fno-omit-frame-pointer``; with ``-fsanitize`` the
  fuzzer runs with ``ASAN_OPTIONS`` / ``UBSAN_OPTIONS`` that end the process at the first
  report (``halt_on_error=1``, leaks detected), and any sanitizer report fails the test;
* ``STEWARTSIM_FUZZ_FMUS``: a folder with ``fmi2/`` and ``fmi3/`` FMUs to fuzz instead of
  fmus/, e.g. the sanitizer build of ``make fuzz``
  (``python -m stewartsim.build.fmubuild --cflags ... --out-dir DIR``); an instrumented
  FMU needs an instrumented fuzzer (the sanitizer runtime must load first).
"""

import os
import re
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import fmpy
import pytest

from stewartsim.build.fmubuild import component_names
from stewartsim.fmi.model_description import model_description
from stewartsim.paths import fmu_path

HERE = Path(__file__).parent
CALLS = int(os.environ.get("STEWARTSIM_FUZZ_CALLS", "10000"))
CFLAGS = shlex.split(os.environ.get("STEWARTSIM_FUZZ_CFLAGS", ""))
SANITIZED = any(f.startswith("-fsanitize") for f in CFLAGS)
FMU_DIR = os.environ.get("STEWARTSIM_FUZZ_FMUS", "").strip()
TYPES = {"Float64": "r", "Int32": "i", "Boolean": "b"}
#: every component (and variant) of components/, FMI 2 and 3: 22 binaries
FMUS = component_names()
#: a report of AddressSanitizer, LeakSanitizer or UBSan on stderr
SANITIZER_REPORT = re.compile(r"ERROR: (Address|Leak)Sanitizer|runtime error:|"
                              r"SUMMARY: \w+Sanitizer")
_SUMMARY = re.compile(r"calls (\d+) slow (\d+) nonfinite (\d+)")


def _environment() -> dict:
    env = dict(os.environ)
    if SANITIZED:
        env["ASAN_OPTIONS"] = "halt_on_error=1:detect_leaks=1:abort_on_error=0:exitcode=86"
        env["UBSAN_OPTIONS"] = "halt_on_error=1:print_stacktrace=1:exitcode=87"
    return env


def _compile(source: Path, out: Path, *extra: str) -> Path:
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler for the fuzzer", pytrace=False)
    subprocess.run([cc, "-O1", "-g", "-std=c99", "-Wall", "-Wextra", "-Werror", *CFLAGS,
                    *extra, "-o", str(out), str(source), "-ldl", "-lm"], check=True)
    return out


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory):
    return _compile(HERE / "fuzz.c", tmp_path_factory.mktemp("fuzz") / "fuzz")


def fuzz(fuzzer: Path, lib: Path, version: int, token: str, seed: int, calls: int,
         refs: list[str]) -> tuple[subprocess.CompletedProcess, dict[str, int]]:
    """Run the fuzzer once: (the process, {"calls", "slow", "nonfinite"} from its summary)."""
    run = subprocess.run([str(fuzzer), str(lib), str(version), token, str(seed), str(calls),
                          *refs], capture_output=True, text=True,
                         timeout=max(60, calls // (100 if SANITIZED else 1000)),
                         env=_environment())
    found = _SUMMARY.search(run.stdout)
    counts = dict(zip(("calls", "slow", "nonfinite"), map(int, found.groups()))) if found else {}
    return run, counts


def _fmu(name: str, version: int) -> Path:
    return Path(FMU_DIR) / f"fmi{version}" / f"{name}.fmu" if FMU_DIR else fmu_path(name, version)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", FMUS)
def test_random_call_sequences_never_crash_hang_or_return_nan_with_ok(fuzzer, name, version):
    fmu = _fmu(name, version)
    assert fmu.exists(), f"{fmu} is missing (build it)"
    md = model_description(fmu)
    folder = Path(fmpy.extract(str(fmu), tempfile.mkdtemp()))
    lib = folder / "binaries" / ("linux64" if version == 2 else "x86_64-linux") / f"{name}.so"
    refs = [f"{v.vr}:{TYPES[v.type]}" for v in md.variables.values() if v.type in TYPES]
    try:
        for seed in (1, 2):
            run, counts = fuzz(fuzzer, lib, version, md.token, seed, CALLS, refs)
            report = SANITIZER_REPORT.search(run.stderr)
            assert report is None, f"seed {seed}: sanitizer report:\n{run.stderr[-4000:]}"
            assert counts, f"seed {seed}: exit {run.returncode}, no summary: {run.stderr[-2000:]}"
            assert counts["slow"] == 0, f"seed {seed}: calls over 1 s: {run.stderr[-2000:]}"
            assert counts["nonfinite"] == 0, \
                f"seed {seed}: non-finite values with OK: {run.stderr[-2000:]}"
            assert run.returncode == 0, f"seed {seed}: exit {run.returncode}: {run.stderr[-2000:]}"
            assert counts["calls"] >= CALLS
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_the_fuzzer_counts_slow_calls_and_nan_with_ok_and_fails(fuzzer, tmp_path):
    # a library whose first DoStep takes 1.2 s and whose getter returns NaN with OK
    lib = _compile(HERE / "fuzz_selftest.c", tmp_path / "bad.so", "-shared", "-fPIC")
    run, counts = fuzz(fuzzer, lib, 2, "{token}", 1, 200, ["1:r"])
    assert run.returncode == 1, run.stderr
    assert counts["calls"] >= 200 and counts["slow"] == 1, run.stdout
    assert counts["nonfinite"] > 10, run.stdout
    assert "took 1." in run.stderr and "get returned nan for value reference 1" in run.stderr


@pytest.mark.skipif(not SANITIZED, reason="STEWARTSIM_FUZZ_CFLAGS has no -fsanitize")
def test_a_sanitizer_report_ends_the_run_and_fails(fuzzer, tmp_path):
    lib = _compile(HERE / "fuzz_selftest.c", tmp_path / "freed.so", "-shared", "-fPIC",
                   "-DUSE_AFTER_FREE")
    run, counts = fuzz(fuzzer, lib, 2, "{token}", 1, 200, ["1:r"])
    assert run.returncode == 86 and not counts, run.stdout     # ASAN_OPTIONS exitcode
    assert SANITIZER_REPORT.search(run.stderr) and "heap-use-after-free" in run.stderr


def test_an_instrumented_fmu_build_needs_its_own_folders(tmp_path):
    # the sanitizer build of `make fuzz` must not reuse build/'s CMake cache nor replace fmus/
    from stewartsim.build import fmubuild
    with pytest.raises(ValueError, match="needs its own build_dir and out_dir"):
        fmubuild.build(["Trajectory"], cflags="-fsanitize=address", out_dir=tmp_path)
    with pytest.raises(SystemExit) as exit_:
        fmubuild.main(["--cflags", "-fsanitize=address", "--build-dir", str(tmp_path),
                       "Trajectory"])
    assert exit_.value.code == 2
