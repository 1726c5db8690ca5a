"""The run's conditions (parameter run_metadata) as MCAP metadata records, and where bags go.

run_metadata is a JSON object, either
  sectioned: {"plant": {"m1": "0.12", ...}, "controller": {...}, "reference": {...}, ...}
             -> one record "underact.<section>" per section, or
  flat:      {"scenario": "x3", "control_rate": 1000, ...} -> one record "underact.run".
Record values are strings (the MCAP metadata format): strings are kept, anything else is
stored as its JSON text, so lists and numbers come back exactly (reader.run_metadata).
The sections the bringup writes and the analysis reads are listed in docs/reference/bag-format.md.
"""
from __future__ import annotations

import json
import os
import subprocess

FLAT_SECTION = "run"


class RunMetadataError(ValueError):
    pass


def _as_text(value) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def parse_run_metadata(text: str) -> dict:
    """{section: {key: str}} from the run_metadata JSON text ('' gives {})."""
    if not text or not text.strip():
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise RunMetadataError(f"parameter run_metadata is not valid JSON: {exc}")
    if not isinstance(data, dict):
        raise RunMetadataError(f"parameter run_metadata must be a JSON object, got {type(data).__name__}")
    if data and all(isinstance(v, dict) for v in data.values()):
        sections = {}
        for name, section in data.items():
            if not name or not all(c.isalnum() or c in "_-." for c in name):
                raise RunMetadataError(f"run_metadata section name {name!r} must be letters, digits, _ - or .")
            sections[name] = {str(k): _as_text(v) for k, v in section.items()}
        return sections
    if any(isinstance(v, dict) for v in data.values()):
        raise RunMetadataError("run_metadata must be either all sections (name -> object) or flat (name -> value)")
    return {FLAT_SECTION: {str(k): _as_text(v) for k, v in data.items()}}


def workspace_root() -> str:
    """The colcon workspace root: $UNDERACT_WS, else the first folder above this file or the
    working directory that holds both src/ and bags/, else the working directory."""
    env = os.environ.get("UNDERACT_WS")
    if env:
        return os.path.abspath(env)
    for start in (os.path.dirname(os.path.realpath(__file__)), os.getcwd()):
        d = start
        while True:
            if os.path.isdir(os.path.join(d, "src")) and os.path.isdir(os.path.join(d, "bags")):
                return d
            parent = os.path.dirname(d)
            if parent == d:
                break
            d = parent
    return os.getcwd()


def default_bag_dir() -> str:
    return os.path.join(workspace_root(), "bags")


def software_version(root: str | None = None) -> dict:
    """{'git_commit': ..., 'git_dirty': 'true'/'false'} of the workspace, or 'unknown'."""
    root = root or workspace_root()
    try:
        commit = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip()
        status = subprocess.run(["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, status = "", ""
    from . import __version__
    return {"git_commit": commit or "unknown", "git_dirty": "true" if status else "false",
            "underact_bag_version": __version__}
