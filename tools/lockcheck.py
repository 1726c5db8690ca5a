"""requirements.lock records the sha256 of the requirements.txt it was made from.

    python tools/lockcheck.py check requirements.txt requirements.lock   # exit 1, one line, if they differ
    python tools/lockcheck.py stamp requirements.txt requirements.lock   # record it (make lock does)

A content hash, not file times: a fresh git clone gives both files arbitrary times.
"""
import hashlib
import sys

MARK = "# requirements.txt sha256: "


def digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def recorded(lock):
    with open(lock) as f:
        for line in f:
            if line.startswith(MARK):
                return line[len(MARK):].strip()
    return None


def main(argv):
    if len(argv) != 3 or argv[0] not in ("check", "stamp"):
        print("usage: lockcheck.py check|stamp REQUIREMENTS LOCK", file=sys.stderr)
        return 2
    mode, requirements, lock = argv
    try:
        if mode == "stamp":
            with open(lock) as f:
                lines = [line for line in f if not line.startswith(MARK)]
            lines.insert(0, f"{MARK}{digest(requirements)}\n")
            with open(lock, "w") as f:
                f.writelines(lines)
            return 0
        if recorded(lock) != digest(requirements):
            print(f"make: {requirements} has changed since {lock} was made from it: run 'make lock'", file=sys.stderr)
            return 1
    except FileNotFoundError as exc:
        print(f"make: {exc.filename} is missing" + ("; restore it with git checkout, then run 'make lock'"
                                                    if exc.filename == lock else ""), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
