"""requirements.lock: exact versions with hashes of everything requirements.txt asks for, made
from the requirements.txt in the tree; make refuses, in one line, a requirements.txt changed
since the lock was made."""
import os
import re
import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

WS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LOCK = os.path.join(WS, "requirements.lock")


def _name(requirement: str) -> str:
    return re.split(r"[\[<>=!~; ]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-").replace(".", "-")


def test_the_lock_was_made_from_this_requirements_txt():
    out = subprocess.run([sys.executable, os.path.join(WS, "tools", "lockcheck.py"), "check",
                          os.path.join(WS, "requirements.txt"), LOCK], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_every_requirement_is_pinned_exactly_with_hashes():
    text = open(LOCK).read()
    entries = re.findall(r"^([A-Za-z0-9_.\-]+)==([^\s\\]+)((?:\s*\\\n\s+--hash=sha256:[0-9a-f]{64})+)", text, re.M)
    pinned = {_name(name): version for name, version, _ in entries}
    pins_in_file = re.findall(r"^[A-Za-z0-9_.\-]+==", text, re.M)
    assert len(entries) == len(pins_in_file) > 50            # every pin carries hashes
    wanted = [_name(line) for line in open(os.path.join(WS, "requirements.txt"))
              if line.strip() and not line.startswith("#")]
    assert wanted and all(name in pinned for name in wanted), [n for n in wanted if n not in pinned]
    assert "pip" in pinned and "pip-tools" in pinned and "setuptools" in pinned   # the installer and the lock tool too
    assert "--find-links" not in text and "--index-url" not in text and "file://" not in text


def test_make_stops_in_one_line_when_requirements_txt_changed_since_the_lock(tmp_path):
    for name in ("Makefile", "requirements.txt", "requirements.lock"):
        shutil.copy(os.path.join(WS, name), tmp_path / name)
    (tmp_path / "tools").mkdir()
    shutil.copy(os.path.join(WS, "tools", "lockcheck.py"), tmp_path / "tools" / "lockcheck.py")
    with open(tmp_path / "requirements.txt", "a") as f:
        f.write("some-new-package\n")
    # a user's top-level make: not the sub-make it would be under `make test` (MAKELEVEL and
    # MAKEFLAGS would make its error lines read "make[1]: ...")
    env = {k: v for k, v in os.environ.items() if k not in ("MAKELEVEL", "MAKEFLAGS", "MFLAGS", "MAKEOVERRIDES")}
    out = subprocess.run(["make", "--no-print-directory", "setup"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60, env=env)
    assert out.returncode != 0
    errors = [line for line in out.stderr.splitlines() if not line.startswith("make: ***")]
    assert errors == ["make: requirements.txt has changed since requirements.lock was made from it: run 'make lock'"]
    assert not (tmp_path / ".venv").exists()                  # nothing installed
