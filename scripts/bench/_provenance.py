"""What code a benchmark measured (the last commit that changed sysid/ and whether the tree differs from it), and
writing a benchmark's figures."""
import json
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _git(*args):
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30).stdout.strip()
    except Exception:
        return ""


def provenance() -> dict:
    """Commit of the working tree and whether sysid/ differs from it (a benchmark's numbers belong to a commit)."""
    mtimes = [p.stat().st_mtime for p in (ROOT / "sysid").rglob("*.py")]
    return dict(commit=_git("log", "-1", "--format=%h", "--", "sysid"),
                sysid_dirty=bool(_git("status", "--porcelain", "sysid")),
                sysid_newest_mtime=time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(max(mtimes))) if mtimes else "")


def write_result(path, result: dict) -> Path:
    """Write a benchmark's figures as JSON to *path* (its folder created) and say where."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"written {path}")
    return path
