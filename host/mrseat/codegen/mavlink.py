"""config/mavlink/mrseat.xml -> firmware/gen/mavlink/: the MAVLink C library of the mrseat dialect.

pymavlink's mavgen (wire protocol 2.0, language C) on the dialect, which includes common.xml (pymavlink's copy,
staged next to it by mrseat.link.dialect.stage). mavgen writes header-only C: the protocol headers at the top
(protocol.h, mavlink_helpers.h, checksum.h, ...) and one directory per dialect (mrseat/, common/, standard/,
minimal/), each with mavlink.h, <dialect>.h, version.h and one mavlink_msg_*.h per message. The firmware
includes "mrseat/mavlink.h" (firmware/port/common/mrs_mavlink.h, with -I firmware/gen/mavlink).

Kept as mavgen writes it except for three deterministic edits, so a regeneration diffs clean:
  - every file starts with the mrseat codegen banner;
  - MAVLINK_BUILD_DATE (mavgen stamps the day of the run) is the pymavlink version instead;
  - the testsuite.h files (mavgen's self-tests, 0.8 MB for common) are left out.
"""
from __future__ import annotations

import re
import tempfile
from pathlib import Path

from ..link.dialect import UPSTREAM, WIRE_PROTOCOL, XML_FILE, pymavlink_version, run_mavgen, stage

OUT_SUBDIR = "mavlink"
SKIP = ("testsuite.h",)
_BUILD_DATE = re.compile(r'^#define MAVLINK_BUILD_DATE "[^"\n]*"$', re.MULTILINE)


def render_mavlink(config_dir: Path, banner: str) -> dict[str, str]:
    """Every file of firmware/gen/mavlink, as "mavlink/<path>" -> text. banner: the text of the first
    comment line (mrseat.codegen.generate.BANNER)."""
    version = pymavlink_version()
    notes = [f"mavgen of pymavlink {version}, wire protocol {WIRE_PROTOCOL}, language C; {', '.join(UPSTREAM)}",
             "are pymavlink's copies. Edits: this banner, MAVLINK_BUILD_DATE fixed, testsuite.h left out."]
    head = f"/* {banner}\n * from: config/{XML_FILE}\n" + "".join(f" * {n}\n" for n in notes) + " */\n"
    files: dict[str, str] = {}
    with stage(config_dir) as xml, tempfile.TemporaryDirectory(prefix="mrseat-mavgen-c-") as tmp:
        run_mavgen(xml, Path(tmp), "C")
        for path in sorted(Path(tmp).rglob("*")):
            if not path.is_file() or path.name in SKIP:
                continue
            text = path.read_text(encoding="utf-8")
            text = _BUILD_DATE.sub(f'#define MAVLINK_BUILD_DATE "pymavlink {version}"', text)
            files[f"{OUT_SUBDIR}/{path.relative_to(tmp).as_posix()}"] = head + text
    if f"{OUT_SUBDIR}/mrseat/mavlink.h" not in files:
        raise RuntimeError("mavgen wrote no mrseat/mavlink.h")
    return files
