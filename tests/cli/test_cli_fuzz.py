"""A hypothesis-driven fuzz of the command line (issue 13): random flags, values and files over every verb. Whatever
the input, `mrseat` answers with an exit status of its error model (0 done, 1 environment, 2 bad input, 3
unavailable, 4 outcome not met), never a traceback, never an "internal error" (an exception nobody mapped: a bug),
never NaN or Infinity in its output, and within a bound (a SIGALRM guard far above any legal run here, so a hang
fails the test instead of stalling the suite). The values are the hostile-but-fair kind: edge numbers, garbage text,
binary, empty, truncated and foreign files, directories, paths under files, unknown names. The number of cases run
is printed (and quoted in the README)."""
from __future__ import annotations

import contextlib
import io
import re
import signal

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mrseat.cli import main

HANG_GUARD_S = 120
RUNS = {"cases": 0}
NUMBERS = ["nan", "inf", "-inf", "-1", "0", "-0", "1e300", "1e-300", "1e-9", "0.5", "1", "5", "9", "30", "31", "1e6",
           "abc", "", "1,2", "0x10", "9" * 40]
TEXTS = ["", "x", "NOPE", "\u00e9\u00e8", "a" * 300, "../../etc", "-", "--", "=", "FF_G1", "FF_G1=nan", "FF_G1=1e9",
         "CTL_SCHEME=2.5", "NOPE=1", "FF_G1=0.5"]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    """Files that are not what they claim, and places that cannot be written."""
    d = tmp_path_factory.mktemp("fuzz")
    (d / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (d / "latin1.toml").write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    (d / "broken.toml").write_text("[campaign\nname = 1\n")
    (d / "empty.toml").write_text("")
    (d / "empty.blf").write_bytes(b"")
    (d / "junk.blf").write_bytes(b"LOGG" + bytes(300))
    (d / "broken.json").write_text("{\"params\": ")
    (d / "binary.json").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    (d / "image.bin").write_bytes(bytes(1024))
    (d / "a_file").write_text("not a directory\n")
    (d / "dir.toml").mkdir()
    return {"binary": str(d / "binary.toml"), "latin1": str(d / "latin1.toml"), "broken": str(d / "broken.toml"),
            "empty": str(d / "empty.toml"), "empty_blf": str(d / "empty.blf"), "junk_blf": str(d / "junk.blf"),
            "broken_json": str(d / "broken.json"), "binary_json": str(d / "binary.json"),
            "image": str(d / "image.bin"), "dir": str(d / "dir.toml"), "missing": str(d / "no" / "such.toml"),
            "under_file": str(d / "a_file" / "x.png"), "plot_xyz": str(d / "out.xyz"), "plot_ok": str(d / "ok.png"),
            "csv_ok": str(d / "ok.csv"), "out_dir": str(d / "out"), "out_file": str(d / "a_file"),
            "root_dir": str(d)}


def _path(files: dict[str, str]):
    return st.sampled_from(sorted(files)).map(lambda key: files[key])


def _flags(pairs: dict[str, st.SearchStrategy]) -> st.SearchStrategy:
    """Any subset of the flags, each with a drawn value (None: a flag that takes none)."""
    def build(chosen):
        argv: list[str] = []
        for flag, value in chosen:
            argv.append(flag)
            if value is not None:
                argv.append(value)
        return argv
    items = st.sampled_from(sorted(pairs))
    return st.lists(items, max_size=5, unique=True).flatmap(
        lambda names: st.tuples(*(st.tuples(st.just(n), pairs[n]) for n in names)) if names else st.just(()))\
        .map(build)


def _argv(files: dict[str, str]) -> st.SearchStrategy:
    number = st.sampled_from(NUMBERS)
    text = st.sampled_from(TEXTS)
    path = _path(files)
    none = st.none()
    scenario = st.sampled_from(["drop-tower", "drop-tower", "sink-rate", "sled", "far-27-562", "moon"])
    sim = st.tuples(st.just(["sim", "--scenario"]), scenario.map(lambda s: [s]), _flags({
        "--v0": number, "--stroke": number, "--seat-mass": number, "--payload-mass": number,
        "--drop-height": number, "--pulse-g": number, "--pulse-dv": number, "--current": number,
        "--limit-load": number, "--controller": st.sampled_from(["cslc", "ttc", "oc-cubic", "nope", "ttc-rc"]),
        "--occupant": st.sampled_from(["50th-male-rigid", "nope", "../x"]), "--device": st.sampled_from(
            ["built", "study", "nope", "fluid_mrf132dg"]), "--plot": path, "--csv": path, "--config": path,
        "--set": text, "--impl": st.sampled_from(["c", "python", "rust"]), "--json": none}))
    grid = st.sampled_from(["5:10:3", "1:2:1", "1:2:2000000", "nan:1:3", "5,6", "-1,5", "x", "", "0", "30,31"])
    sweep = st.tuples(st.just(["sweep"]), st.just([]), _flags({
        "--v0": grid, "--mass": grid, "--yield": st.sampled_from(["closed-form", "0", "-5", "nan", "1e30", "x"]),
        "--target-fraction": number, "--seat-mass": number, "--stroke": number, "--workers": number,
        "--chunk": number, "--plot": path, "--csv": path, "--config": path,
        "--occupant": st.sampled_from(["50th-male", "liu-50th", "nope"]), "--json": none}))
    bingham = st.tuples(st.just(["tune", "bingham"]),
                        st.lists(number, min_size=4, max_size=4).map(
                            lambda v: ["--mass", v[0], "--stroke", v[1], "--damping", v[2], "--v0", v[3]]),
                        _flags({"--spring": number, "--json": none}))
    busload = st.tuples(st.just(["can", "busload"]), st.just([]), _flags({"--rate": number, "--config": path,
                                                                          "--json": none}))
    campaign = st.tuples(st.just(["campaign", "run"]), path.map(lambda p: [p]), _flags({
        "--impl": st.sampled_from(["c", "qemu", "x"]), "--bus": st.sampled_from(["virtual", "udp://x", "tcp:", ""]),
        "--workers": number, "--out": path, "--config": path}))
    replay = st.tuples(st.just(["campaign", "replay"]), path.map(lambda p: [p]), _flags({"--setup": path,
                                                                                         "--json": none}))
    link = st.sampled_from(["tcp:127.0.0.1:1", "tcp:127.0.0.1:99999", "tcp::", "nonsense", "udp:x:y", ""])
    params = st.tuples(st.one_of(st.sampled_from([["params", "list"], ["params", "get", "FF_G1"],
                                                  ["params", "set", "FF_G1", "nan"], ["params", "set", "X", "1"],
                                                  ["params", "get", "\u00e9" * 20]]),
                                 path.map(lambda p: ["params", "diff", p])),
                       st.just([]),
                       st.tuples(link, st.sampled_from(["0.05", "0", "-1", "nan", "1e9"])).map(
                           lambda lt: ["--link", lt[0], "--timeout", lt[1]]))
    image = st.tuples(st.sampled_from([["fw", "check"], ["flash", "--port", "/dev/nonexistent", "--dry-run"]]),
                      path.map(lambda p: [p]), _flags({"--json": none, "--baud": number}))
    codegen = st.tuples(st.just(["codegen", "--check"]), st.just([]), _flags({"--out": path, "--config": path}))
    b2b = st.tuples(st.just(["verify", "b2b", "--no-closed-loop"]), st.just([]), _flags({
        "--ticks": st.sampled_from(["-1", "0", "3", "x", "1e20", "99999999999"]), "--seed": number,
        "--config": path}))
    curves = st.tuples(st.just(["absorber", "curves"]), st.just([]), _flags({
        "--out": path, "--device": st.sampled_from(["built", "nope", "bpm_losses"]), "--config": path}))
    scheduler = st.sampled_from(["foo://x", "", "tcp:/x", "tcp://"])  # (a reachable-looking one waits 10 s)
    identify = st.tuples(st.sampled_from([["identify", "absorber", "--form", "empirical"],
                                          ["identify", "absorber", "--form", "cyclic"],
                                          ["identify", "occupant", "--maxiter", "1", "--popsize", "2"]]),
                         path.map(lambda p: ["--data", p]),
                         _flags({"--out": path, "--write-device": text, "--workers": number, "--scheduler": scheduler,
                                 "--start": st.sampled_from(["liu-50th", "nope", "50th-male"]), "--seed": number,
                                 "--config": path, "--json": none, "--plot": path}))
    design = st.tuples(st.sampled_from([["design", "evaluate", "--coils", "5", "--active-length", "0.03",
                                         "--coil-length", "0.01", "--gap", "0.0026", "--coil-gap", "0.0026",
                                         "--bore", "0.061"],
                                        ["design", "pareto", "--coils", "5", "--eps-min", "15000", "--eps-max",
                                         "15000", "--starts", "1"]]), st.just([]),
                       _flags({"--rod": number, "--turns": number, "--roughness": number, "--velocity": number,
                               "--yield-stress": number, "--current": number, "--current-limit": number,
                               "--workers": number, "--scheduler": scheduler, "--plot": path, "--csv": path,
                               "--json": none}))
    envelope = st.tuples(st.sampled_from([["envelope", "run"], ["tune", "robust", "--envelope"]]),
                         path.map(lambda p: [p]),
                         _flags({"--out": path, "--samples": number, "--seed": number, "--workers": number,
                                 "--scheduler": scheduler, "--impl": st.sampled_from(["c", "native", "x"]),
                                 "--generations": number, "--population": number}))
    verb = st.one_of(sim, sweep, bingham, busload, campaign, replay, params, image, codegen, b2b, curves, identify,
                     design, envelope)
    return verb.map(lambda parts: [*parts[0], *parts[1], *parts[2]])


class Hang(Exception):
    pass


def _on_alarm(signum, frame):
    raise Hang(f"no answer within {HANG_GUARD_S} s")


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(HANG_GUARD_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse: a bad flag or value, with its usage line
                code = int(exc.code) if isinstance(exc.code, int) else 2
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, out.getvalue(), err.getvalue()


NON_FINITE = re.compile(r"\b(NaN|-?Infinity)\b")


@pytest.fixture(scope="module", autouse=True)
def _report_count():
    yield
    print(f"\nCLI fuzz: {RUNS['cases']} cases run")


@pytest.mark.slow  # 400 cases, ~30 s
def test_no_traceback_no_nan_no_hang(files, monkeypatch):
    monkeypatch.delenv("MRSEAT_DEBUG", raising=False)

    @settings(max_examples=400, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
              deadline=None, derandomize=True)
    @given(argv=_argv(files))
    def case(argv):
        RUNS["cases"] += 1
        code, out, err = run(argv)
        assert code in (0, 1, 2, 3, 4), (argv, code, err)
        assert "Traceback" not in err and "Traceback" not in out, (argv, err)
        assert "internal error" not in err, (argv, err)
        assert not NON_FINITE.search(out), (argv, out[:2000])

    case()
