"""services/sim_follower/mechanics.py against firmware/src/mechanics.h, as the C compiler
evaluates the header (so a change on either side fails here)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from services.sim_follower import mechanics as mech

HEADER_DIR = Path(__file__).resolve().parents[2] / "firmware/src"
NAMES = {
    "MECH_WHEEL_STEPS_PER_MM": mech.WHEEL_STEPS_PER_MM,
    "MECH_LIFT_STEPS_PER_MM": mech.LIFT_STEPS_PER_MM,
    "MECH_ARM_STEPS_PER_MM": mech.ARM_STEPS_PER_MM,
    "MECH_OUTRIGGER_STEPS_PER_MM": mech.OUTRIGGER_STEPS_PER_MM,
    "MECH_OUTRIGGER_STROKE_MM": mech.OUTRIGGER_STROKE_MM,
    "MECH_MICROSTEPS": mech.MICROSTEPS,
    "MECH_WHEEL_MAX_MM_S": mech.WHEEL_MAX_MM_S,
    "MECH_LIFT_MAX_MM_S": mech.LIFT_MAX_MM_S,
    "MECH_ARM_MAX_MM_S": mech.ARM_MAX_MM_S,
    "MECH_OUTRIGGER_MM_S": mech.OUTRIGGER_MM_S,
    "MECH_WHEEL_ACC_MM_S2": mech.WHEEL_ACC_MM_S2,
    "MECH_WHEEL_DEC_MM_S2": mech.WHEEL_DEC_MM_S2,
    "L6470_SPD_PER_STEP_S": mech.SPD_PER_STEP_S,
}


def test_python_constants_match_the_header(tmp_path: Path) -> None:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no host C compiler to evaluate firmware/src/mechanics.h")
    prints = "".join(f'printf("{n} %.9g\\n", (double)({n}));' for n in NAMES)
    src = tmp_path / "m.c"
    src.write_text(f'#include <stdio.h>\n#include "mechanics.h"\nint main(void){{{prints}}}\n')
    exe = tmp_path / "m"
    subprocess.run([cc, "-I", str(HEADER_DIR), "-o", str(exe), str(src)], check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    got = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}
    for name, value in NAMES.items():
        # The header computes in float (binary32): agree to its precision.
        assert got[name] == pytest.approx(value, rel=1e-6), name
