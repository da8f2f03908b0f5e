"""Start-up of the CLI: building the parser (what `mrseat --help`, `mrseat sim --help` and every other verb's --help
do before anything runs) must not import the heavy numerical and plotting packages; the verb handlers and the
lower layers import them where they are used. Checked in a fresh interpreter, without timing anything."""
from __future__ import annotations

import json
import subprocess
import sys

from mrseat.analysis.firmware import SCHEMES as FIRMWARE_SCHEMES
from mrseat.cli import sim

HEAVY = ("scipy", "matplotlib", "dask", "distributed", "pymoo")

# build the parser, format the help of every parser and sub-parser (plugins included), report what got imported
PROBE = """
import argparse, json, sys
import mrseat.cli

def walk(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from walk(sub)

parsers = list(walk(mrseat.cli.build_parser()))
helps = [p.format_help() for p in parsers]
heavy = %r
print(json.dumps({"parsers": len(parsers), "sim_help": any("--fault" in h for h in helps),
                  "loaded": sorted(name for name in sys.modules if name.split(".")[0] in heavy)}))
"""


def probe() -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE % (HEAVY,)], capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def test_building_the_parser_and_every_help_leaves_the_heavy_packages_unimported():
    report = probe()
    assert report["parsers"] > 20 and report["sim_help"]  # the probe did build the whole CLI
    assert report["loaded"] == [], f"imported while building the parser: {report['loaded'][:10]}"


def test_sim_names_the_firmware_schemes_of_analysis_firmware_in_its_order():
    """sim.py offers the names analysis.firmware.SCHEMES accepts, in its order (the order of --controller's help):
    the engine is cheap to import (its scipy is imported where fsolve is used)."""
    assert sim.SCHEMES == tuple(FIRMWARE_SCHEMES)
    assert sim.FIRMWARE_ONLY == ("ttc", "ttc-closed")
