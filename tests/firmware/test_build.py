"""Firmware builds and C quality (issue 3, items 6 and 8).

Both compilers with the full warning set and -Werror, the C unit tests under ASan + UBSan, cppcheck,
the ctypes layouts against the compiled C, no heap in the STM32F405 image, and the `mrseat fw size`
contract and budget (core + generated <= 16 KB flash, <= 2 KB RAM). Everything builds into a temporary
directory, never into firmware/build. A test skips only when a tool is missing, naming the apt package.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from mrseat import fw
from mrseat.control import cimpl, core

FIRMWARE = fw.FIRMWARE_DIR

APT = {
    "make": "make",
    "gcc": "gcc",
    "arm-none-eabi-gcc": "gcc-arm-none-eabi libnewlib-arm-none-eabi",
    "arm-none-eabi-nm": "binutils-arm-none-eabi",
    "cppcheck": "cppcheck",
}


def need(*tools: str) -> None:
    for tool in tools:
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed (apt-get install {APT[tool]})")


def make(build: Path, *targets: str, **variables: str) -> subprocess.CompletedProcess:
    args = ["make", "-C", str(FIRMWARE), f"BUILD={build}", *(f"{k}={v}" for k, v in variables.items()), *targets]
    return subprocess.run(args, capture_output=True, text=True)


def no_warnings(proc: subprocess.CompletedProcess) -> None:
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    diagnostics = [line for line in output.splitlines() if re.search(r"\b(warning|error):", line)]
    assert not diagnostics, "\n".join(diagnostics)


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fw-build")


@pytest.fixture(scope="module")
def arm_build(build_dir):
    need("make", "arm-none-eabi-gcc", "arm-none-eabi-nm")
    return make(build_dir, "stm32f405")


def test_host_build_has_no_warning(host_build):
    """host_build (tests/conftest.py) is the run's one host build: its make output is the compile's."""
    no_warnings(host_build.proc)
    for flag in ("-std=c99", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wdouble-promotion", "-Wshadow",
                 "-pedantic", "-ffp-contract=off", "-fPIC"):
        assert flag in host_build.proc.stdout, f"{flag} missing from the host compile line"
    assert host_build.library.is_file()


def test_cross_build_has_no_warning(arm_build, build_dir):
    no_warnings(arm_build)
    for flag in ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Werror",
                 "-Wconversion", "-Wdouble-promotion", "-ffp-contract=off", "-ffunction-sections"):
        assert flag in arm_build.stdout, f"{flag} missing from the cross compile line"
    assert (build_dir / "stm32f405" / "mrseat.elf").is_file()
    assert (build_dir / "stm32f405" / "mrseat.bin").stat().st_size > 0


def test_c_unit_tests_pass_under_asan_and_ubsan(build_dir):
    need("make", "gcc")
    proc = make(build_dir, "host-tests")
    output = proc.stdout + proc.stderr
    assert "-fsanitize=address,undefined" in proc.stdout and "-fno-sanitize-recover=all" in proc.stdout
    summaries = re.findall(r"^(\d+) passed, (\d+) failed$", proc.stdout, re.MULTILINE)
    assert summaries, output
    for passed, failed in summaries:
        assert int(failed) == 0, output
        assert int(passed) > 0, output
    assert proc.returncode == 0, output
    assert "runtime error" not in output and "AddressSanitizer" not in output, output


def test_cppcheck_is_clean(build_dir):
    need("make", "cppcheck")
    proc = make(build_dir, "cppcheck")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "--enable=warning,style,performance,portability" in proc.stdout


def test_ctypes_layouts_match_the_compiled_c(host_build):
    lib = cimpl.load_library(host_build.library)  # raises LayoutError on a mismatch
    assert cimpl.layout_mismatches(lib) == []
    layout = cimpl.c_layout(lib)
    # every field of every mirrored struct is in the table, with sizeof
    assert set(layout["mrs_inputs_t"]) - {None} == {n for n, _ in cimpl.MrsInputs._fields_}
    assert set(layout["mrs_outputs_t"]) - {None} == {n for n, _ in cimpl.MrsOutputs._fields_}
    assert set(layout["mrs_params_t"]) - {None} == {n for n, _ in cimpl.MrsParams._fields_}
    assert layout["mrs_state_t"][None][1] == lib.mrs_state_size() > 0


def test_c_controller_steps_through_ctypes(host_build):
    ctl = cimpl.CController(None, library=host_build.library)
    rest = core.Inputs(load_N=1068.0, stroke_m=0.0, seat_accel_ms2=9.81, coil_current_A=0.0,
                       fresh=core.FRESH_SENSORS | core.FRESH_AUX, bus_voltage_V=70.0)
    out = ctl.step(rest)
    assert isinstance(out, core.Outputs)
    assert (out.mode, out.faults) == (core.MODE_ARMED, 0)
    bad = cimpl.CController(None, library=host_build.library, params_crc=ctl.params_crc ^ 1)
    out = bad.step(rest)
    assert out.mode == core.MODE_FAULT and out.faults == core.FAULT_PARAM


def test_stm32_image_has_no_heap(arm_build, build_dir):
    no_warnings(arm_build)
    elf = build_dir / "stm32f405" / "mrseat.elf"
    symbols = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    names = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    heap = {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk", "_sbrk_r", "__malloc_av_"}
    assert not names & heap, f"heap symbols in the image: {sorted(names & heap)}"
    assert {"Reset_Handler", "mrs_step", "mrs_init", "MRS_LUT", "MRS_PARAM_META"} <= names


def test_stm32_link_fails_when_malloc_is_pulled_in(tmp_path):
    """The guard itself: an image that needs malloc does not link."""
    need("make", "arm-none-eabi-gcc")
    port = tmp_path / "port"
    shutil.copytree(FIRMWARE / "port" / "stm32f405", port)
    (port / "heap_user.c").write_text(
        "#include <stdlib.h>\nvoid *mrs_heap_user(size_t n);\nvoid *mrs_heap_user(size_t n) { return malloc(n); }\n")
    # --undefined keeps mrs_heap_user (and its call to malloc) through --gc-sections
    proc = make(tmp_path / "build", "stm32f405", STM32_PORT=str(port), ARM_LDEXTRA="-Wl,--undefined=mrs_heap_user")
    assert proc.returncode != 0
    assert "undefined reference to `__wrap_malloc'" in proc.stderr, proc.stdout + proc.stderr


def _fw(argv: list[str]) -> int:
    from mrseat.cli import main

    return main(argv)


def test_fw_size_json_contract_and_budget(build_dir, capsys):
    need("make", "arm-none-eabi-gcc")
    assert _fw(["fw", "size", "--target", "stm32f405", "--json", "--build-dir", str(build_dir)]) == 0
    record = json.loads(capsys.readouterr().out)
    for key in ("text", "data", "bss", "flash_bytes", "ram_bytes"):
        assert isinstance(record[key], int) and record[key] >= 0, key
        assert record[key] == record["core_and_generated"][key]
    for part in ("core_and_generated", "image"):
        fig = record[part]
        assert fig["flash_bytes"] == fig["text"] + fig["data"]
        assert fig["ram_bytes"] == fig["data"] + fig["bss"]
    assert {"mrs_core.o", "mrs_params_gen.o", "mrs_lut_gen.o"} <= set(record["core_and_generated"]["objects"])
    state = record["controller_state_bytes"]
    figures = (f"core+gen: flash {record['flash_bytes']} B (text {record['text']}, data {record['data']}), "
               f"RAM {record['ram_bytes']} B static + {state} B state; image: flash "
               f"{record['image']['flash_bytes']} B, RAM {record['image']['ram_bytes']} B")
    print(figures)
    assert record["flash_bytes"] <= 16 * 1024, figures
    assert record["ram_bytes"] + state <= 2 * 1024, figures
    assert record["within_budget"] is True


def test_fw_build_host_through_the_cli(host_build, capsys):
    # into the run's host build: make has nothing to compile, the CLI still runs it and prints the library
    assert _fw(["fw", "build", "--target", "host", "--build-dir", str(host_build.build_dir)]) == 0
    assert capsys.readouterr().out.strip().endswith("libmrseat.so")


def test_missing_toolchain_exits_2_naming_the_package(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))  # nothing on PATH
    assert _fw(["fw", "build", "--target", "stm32f405"]) == 2
    assert "gcc-arm-none-eabi" in capsys.readouterr().err
    assert _fw(["fw", "size", "--target", "stm32f405", "--json"]) == 2
    assert _fw(["fw", "build", "--target", "host"]) == 2
    assert "apt-get install" in capsys.readouterr().err
