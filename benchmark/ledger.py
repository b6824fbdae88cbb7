"""The verification ledger: ``bench verify --ledger PATH`` keeps each run's verdict as the run's
checks end, so that a verification longer than a session resumes where it stopped.

The file is JSON lines. The first line names the format::

    {"format": "morphbench-verify-ledger", "format_version": 1}

and every other line is one verdict::

    {"run_id": ..., "digest": ..., "conditions": {...}, "verdict": {...}, "verified_at": ..., "git_revision": ...}

``digest`` is :meth:`morphbench.store.RunStore.run_digest` of the run as it was verified, and
``conditions`` what the verdict depends on besides the records (the options of the sample and
of the comparison, and the installed versions that decide an evaluation and a replay; see
:func:`morphbench.verify.verdict_conditions`). A verdict is reused only for the same run id,
digest and conditions, so a run that gained or changed records, or a verification with other
options or another installation, is verified again. ``verdict`` is what
:meth:`morphbench.verify.RunVerification.verdict` returns; this module keeps it and never reads
into it.

Each verdict is appended and flushed to the disk before the next run's is taken, so a command
killed at any moment loses at most the runs still being checked. A line a kill cut short (the
file's last, without its newline) is left out when the ledger is read, and removed when the next
verdict is added. A later line for the same run, digest and conditions replaces an earlier
one.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from morphbench.store import canonical_json

LEDGER_FORMAT = "morphbench-verify-ledger"
LEDGER_FORMAT_VERSION = 1
_ENTRY_KEYS = ("run_id", "digest", "conditions", "verdict")


class LedgerError(ValueError):
    """The file is not a verification ledger, or one of its verdicts is malformed."""


class VerificationLedger:
    """The verdicts kept in the ledger file at ``path`` (which need not exist yet).

    Args:
        path: the JSON-lines file; created, with its folder, when the first verdict is added.

    Raises:
        LedgerError: the file exists but is not a ledger, or a line of it is not a verdict.
        OSError: the file cannot be read.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._verdicts: dict[tuple[str, str, str], dict[str, Any]] = {}
        self._torn_from: int | None = None
        self.added = 0
        """Verdicts added through this object."""
        self._exists = self.path.exists() and self.path.stat().st_size > 0
        if self._exists:
            self._read()

    def __len__(self) -> int:
        return len(self._verdicts)

    def _read(self) -> None:
        data = self.path.read_bytes()
        complete = data.rfind(b"\n") + 1
        if complete < len(data):
            self._torn_from = complete  # a line a kill cut short: never a verdict, removed by the next add
        lines = data[:complete].decode("utf-8", errors="replace").split("\n")[:-1]
        fix = f"give another --ledger PATH, or remove {self.path} to verify every run again"
        if not lines:
            raise LedgerError(f"{self.path} is not a bench verify ledger (no complete first line); {fix}")
        try:
            header = json.loads(lines[0])
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or header.get("format") != LEDGER_FORMAT:
            raise LedgerError(f"{self.path} is not a bench verify ledger (its first line does not name "
                              f"{LEDGER_FORMAT!r}); {fix}")
        if header.get("format_version") != LEDGER_FORMAT_VERSION:
            raise LedgerError(f"{self.path} is a ledger of format version {header.get('format_version')!r}, this "
                              f"morphbench reads {LEDGER_FORMAT_VERSION}; {fix}")
        for number, line in enumerate(lines[1:], start=2):
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as error:
                raise LedgerError(f"{self.path} line {number} is not JSON ({error.msg}); {fix}") from None
            if not (isinstance(entry, dict) and all(k in entry for k in _ENTRY_KEYS)
                    and isinstance(entry["run_id"], str) and isinstance(entry["digest"], str)
                    and isinstance(entry["conditions"], dict) and isinstance(entry["verdict"], dict)):
                raise LedgerError(f"{self.path} line {number} is not a verdict (it needs {', '.join(_ENTRY_KEYS)}); {fix}")
            self._verdicts[self._key(entry["run_id"], entry["digest"], entry["conditions"])] = entry

    @staticmethod
    def _key(run_id: str, digest: str, conditions: Mapping[str, Any]) -> tuple[str, str, str]:
        return run_id, digest, canonical_json(dict(conditions))

    def entry(self, run_id: str, digest: str, conditions: Mapping[str, Any]) -> dict[str, Any] | None:
        """The kept line (``verdict``, ``verified_at``, ``git_revision``, ...) for the run with this
        digest under these conditions, or ``None``."""
        return self._verdicts.get(self._key(run_id, digest, conditions))

    def add(self, run_id: str, digest: str, conditions: Mapping[str, Any], verdict: Mapping[str, Any],
            git_revision: str) -> None:
        """Append one run's verdict and flush it to the disk.

        Raises:
            OSError: the file cannot be written.
        """
        entry = {"run_id": run_id, "digest": digest, "conditions": dict(conditions), "verdict": dict(verdict),
                 "verified_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "git_revision": git_revision}
        lines = []
        if not self._exists:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            lines.append(canonical_json({"format": LEDGER_FORMAT, "format_version": LEDGER_FORMAT_VERSION}))
        lines.append(canonical_json(entry))
        with self.path.open("r+b" if self._exists else "wb") as file:
            if self._torn_from is not None:
                file.truncate(self._torn_from)
            file.seek(0, os.SEEK_END)
            file.write(("\n".join(lines) + "\n").encode("utf-8"))
            file.flush()
            os.fsync(file.fileno())
        self._exists, self._torn_from = True, None
        self.added += 1
        self._verdicts[self._key(run_id, digest, conditions)] = entry
