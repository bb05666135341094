"""The grader's private state: secret keys, signed result records, run ids.

Everything ``camcourse grade`` remembers between runs lives in one directory
that only the grader's user may enter (mode 0700, owned by the grader;
``--state``, by default ``.camcourse-state`` next to the grades). It holds

* ``key``: 32 random bytes, made once; it signs every result record
  (HMAC-SHA256) so that a resumed run trusts only what the grader itself
  wrote, never a row edited, forged or copied into the grades CSV;
* ``runs/<run id>.json``: the secret key of one grading run. The hidden
  inputs of a submission are drawn from a seed derived from this key, the
  student and the question; the feedback names the run id, never the key or
  a seed, so nobody outside the grader can regenerate the inputs;
* ``results/<exercise>/<hash of student>.json``: one signed record per
  (student, exercise), from which the grades CSV, the feedback files and the
  gradebook are rendered every time.

The notes' content is not involved here: this is the bookkeeping of the
exercises' grading (see ``docs/grading-ta.md``).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import stat
import tempfile
import time
from pathlib import Path

__all__ = ["GraderState", "StateError"]

_KEY_BYTES = 32


class StateError(ValueError):
    """The state directory cannot be trusted or used."""


def _canonical(record: dict) -> bytes:
    body = {k: v for k, v in record.items() if k != "hmac"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` atomically into a file only the owner can read."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_regular(path: Path, limit: int = 4 * 2**20) -> bytes | None:
    """A regular file's bytes without following a link; None when absent or not a plain file."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            return None
        with os.fdopen(fd, "rb") as fh:
            fd = None
            return fh.read(limit)
    finally:
        if fd is not None:
            os.close(fd)


class GraderState:
    """The private state directory of the grader.

    Parameters
    ----------
    root : str or Path
        The directory; created with mode 0700 if missing. An existing one must
        be a real directory (not a link) owned by the grader's user and not
        writable by anyone else, otherwise ``StateError`` (a ``ValueError``)
        says what is wrong.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> st = GraderState(pathlib.Path(tempfile.mkdtemp()) / "state")
    >>> rec = st.save({"student": "ada", "exercise": "02-rotations", "total": 6})
    >>> st.load("ada", "02-rotations")["total"]
    6
    >>> oct(st.root.stat().st_mode & 0o777)
    '0o700'
    """

    def __init__(self, root):
        self.root = Path(root).absolute()
        if self.root.is_symlink():
            raise StateError(f"state directory {self.root} is a symbolic link; give a real directory")
        self.root.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(self.root)
        if not stat.S_ISDIR(st.st_mode):
            raise StateError(f"state directory {self.root} is not a directory")
        if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
            raise StateError(
                f"state directory {self.root} belongs to uid {st.st_uid}, not to the "
                f"grader (uid {os.geteuid()}); give a directory of your own"
            )
        if st.st_mode & 0o077:
            # A directory others could enter or write is not private: tighten it, as
            # ssh does for ~/.ssh, rather than trust it silently.
            os.chmod(self.root, 0o700)
        for sub in ("runs", "results"):
            d = self.root / sub
            d.mkdir(mode=0o700, exist_ok=True)
            if d.is_symlink() or not d.is_dir():
                raise StateError(f"{d} must be a plain directory")
        self._key = self._load_key()

    # -- keys -------------------------------------------------------------------------------

    def _load_key(self) -> bytes:
        path = self.root / "key"
        data = _read_regular(path)
        if data is not None and len(data) == _KEY_BYTES:
            return data
        if path.exists() or path.is_symlink():
            raise StateError(
                f"{path} is not a key written by the grader; delete it to start afresh "
                "(every recorded grade will then be regraded)"
            )
        key = secrets.token_bytes(_KEY_BYTES)
        _write_private(path, key)
        return key

    def sign(self, record: dict) -> str:
        """HMAC-SHA256 of a record (every field but ``hmac``), hex."""
        return hmac.new(self._key, _canonical(record), hashlib.sha256).hexdigest()

    def verify(self, record) -> bool:
        """True when the record carries the grader's own signature."""
        return (
            isinstance(record, dict)
            and isinstance(record.get("hmac"), str)
            and hmac.compare_digest(record["hmac"], self.sign(record))
        )

    def new_run(self) -> tuple:
        """A fresh run: ``(run_id, secret)``; the secret is stored under ``runs/``, never shown."""
        run_id = time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)
        secret = secrets.token_bytes(_KEY_BYTES)
        rec = {"run_id": run_id, "secret": secret.hex(), "started": time.time()}
        rec["hmac"] = self.sign(rec)
        _write_private(self.root / "runs" / f"{run_id}.json", json.dumps(rec).encode())
        return run_id, secret

    def run_secret(self, run_id: str) -> bytes | None:
        """The secret of an earlier run (to reproduce its hidden inputs), or None."""
        if not isinstance(run_id, str) or "/" in run_id or run_id.startswith("."):
            return None
        data = _read_regular(self.root / "runs" / f"{run_id}.json")
        try:
            rec = json.loads(data) if data else None
        except ValueError:
            return None
        if not self.verify(rec):
            return None
        return bytes.fromhex(rec["secret"])

    @staticmethod
    def derive_seed(secret: bytes, *parts: str) -> int:
        """A 63-bit seed from a run secret and labels (student, question)."""
        msg = "\x1f".join(parts).encode("utf-8", "surrogatepass")
        return int.from_bytes(hmac.new(secret, msg, hashlib.sha256).digest()[:8], "big") >> 1

    # -- records ----------------------------------------------------------------------------

    @staticmethod
    def _slug(text: str) -> str:
        return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:24]

    def _path(self, student: str, exercise: str) -> Path:
        return self.root / "results" / self._slug(exercise or "?") / f"{self._slug(student)}.json"

    def save(self, record: dict) -> dict:
        """Sign and store a record keyed by its ``student`` and ``exercise``; returns it signed."""
        rec = {k: v for k, v in record.items() if k != "hmac"}
        rec["hmac"] = self.sign(rec)
        path = self._path(rec["student"], rec.get("exercise") or "")
        path.parent.mkdir(mode=0o700, exist_ok=True)
        _write_private(path, json.dumps(rec, sort_keys=True).encode())
        return rec

    def load(self, student: str, exercise: str) -> dict | None:
        """The signed record of one (student, exercise), or None (absent or not the grader's)."""
        data = _read_regular(self._path(student, exercise))
        try:
            rec = json.loads(data) if data else None
        except ValueError:
            return None
        return rec if self.verify(rec) else None

    def records(self) -> tuple:
        """Every record the grader signed, and the number of files rejected (forged or broken)."""
        good, rejected = [], 0
        for path in sorted((self.root / "results").glob("*/*.json")):
            data = _read_regular(path)
            try:
                rec = json.loads(data) if data else None
            except ValueError:
                rec = None
            if self.verify(rec) and path == self._path(rec.get("student", ""), rec.get("exercise") or ""):
                good.append(rec)
            else:
                rejected += 1
        return good, rejected

    def delete(self, student: str, exercise: str) -> None:
        self._path(student, exercise).unlink(missing_ok=True)
