"""`_core.pyi` declares every function and class the extension exports."""

import re
from pathlib import Path

import oga_rs._core as core

PYI = Path(__file__).resolve().parents[1] / "python" / "oga_rs" / "_core.pyi"


def test_every_extension_name_has_a_stub():
    text = PYI.read_text()
    names = [n for n in dir(core) if not n.startswith("_")]
    missing = [n for n in names if not re.search(rf"^(def|class) {n}\b|^{n}: ", text, re.M)]
    assert names and not missing, missing
