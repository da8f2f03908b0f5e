"""config/mavlink/mrseat.xml -> firmware/gen/mavlink/: the MAVLink C library of the mrseat dialect.

pymavlink's mavgen (wire protocol 2.0, language C) on the dialect, which includes minimal.xml (the copy next to
it, not the installed pymavlink's; see mrseat.link.dialect). mavgen writes header-only C: the protocol headers
at the top (protocol.h, mavlink_helpers.h, checksum.h, ...) and one directory per dialect (mrseat/, minimal/),
each with mavlink.h, <dialect>.h, version.h and one mavlink_msg_*.h per message. The firmware includes
"mrseat/mavlink.h" (firmware/port/common/mrs_mavlink.h, with -I firmware/gen/mavlink).

Kept as mavgen writes it except for three deterministic edits, so a regeneration diffs clean (and
tests/codegen/test_generators_pinned.py proves each one applied):
  - every file starts with the mrseat codegen banner, which names the pymavlink version;
  - MAVLINK_BUILD_DATE (mavgen stamps the day of the run) is the pymavlink version instead;
  - the testsuite.h files (mavgen's self-tests) are left out.
"""
from __future__ import annotations

import re
import tempfile
from pathlib import Path

from ..link.dialect import INCLUDES, WIRE_PROTOCOL, XML_FILE, pymavlink_version, run_mavgen, sources

OUT_SUBDIR = "mavlink"
SKIP = ("testsuite.h",)
_BUILD_DATE = re.compile(r'^#define MAVLINK_BUILD_DATE "[^"\n]*"$', re.MULTILINE)


def build_date_line(version: str) -> str:
    """What MAVLINK_BUILD_DATE becomes in every version.h."""
    return f'#define MAVLINK_BUILD_DATE "pymavlink {version}"'


def render_mavlink(config_dir: Path, banner: str) -> dict[str, str]:
    """Every file of firmware/gen/mavlink, as "mavlink/<path>" -> text. banner: the text of the first
    comment line (mrseat.codegen.generate.BANNER)."""
    version = pymavlink_version()
    notes = [f"mavgen of pymavlink {version} (pinned in constraints.txt), wire protocol {WIRE_PROTOCOL}, language C;",
             f"{', '.join(INCLUDES)}: the copy in config/mavlink. Edits: this banner, MAVLINK_BUILD_DATE fixed,",
             "testsuite.h left out."]
    head = f"/* {banner}\n * from: config/{XML_FILE}\n" + "".join(f" * {n}\n" for n in notes) + " */\n"
    files: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="mrseat-mavgen-c-") as tmp:
        run_mavgen(sources(config_dir)[0], Path(tmp), "C")
        for path in sorted(Path(tmp).rglob("*")):
            if not path.is_file() or path.name in SKIP:
                continue
            text = path.read_text(encoding="utf-8")
            if path.name == "version.h":
                text, count = _BUILD_DATE.subn(build_date_line(version), text)
                if count != 1:  # a mavgen whose version.h changed shape: look at it, do not ship a dated file
                    raise RuntimeError(f"mavgen's {path.relative_to(tmp)} has {count} MAVLINK_BUILD_DATE lines, "
                                       "expected 1; review mrseat.codegen.mavlink")
            files[f"{OUT_SUBDIR}/{path.relative_to(tmp).as_posix()}"] = head + text
    if f"{OUT_SUBDIR}/mrseat/mavlink.h" not in files:
        raise RuntimeError("mavgen wrote no mrseat/mavlink.h")
    return files
