"""States as enums, not strings scattered across modules: the base of morphbench's state enums,
and the outcome of a run's verification.

Each state is declared once, in the module that owns it, as an enum after Optuna's
``TrialState`` (optuna/trial/_state.py, lines 4-35: the states of a trial with an
``is_finished()`` test on them):

* :class:`morphbench.store.RunStatus`, a stored run's status (the ``runs`` table);
* :class:`morphbench.harness.Skipped`, the one status a run's summary has beyond a stored run's;
* :class:`morphbench.hosts.CallFailure`, what failed in a call on an optimizer;
* :class:`VerificationStatus` here: :mod:`morphbench.verify` computes it and the leaderboard
  shows it, and the leaderboard imports only the run store and modules as light as it
  (DESIGN.md), never the harness that the verifier needs, so it is declared in this module,
  which imports only the standard library.

Unlike Optuna's integer states, ours are text (:class:`TextEnum`), so the records, the JSON and
every printed line hold the very words they held before they were enums.
"""

from __future__ import annotations

import enum
from typing import TypeVar

_Member = TypeVar("_Member", bound="TextEnum")


class TextEnum(str, enum.Enum):
    """An enum whose members are their text wherever they go: ``str()``, f-strings and
    ``format()``, JSON, CSV and SQLite all see the value (``"finished"``), and a member equals its
    value (``RunStatus.FINISHED == "finished"``).

    A plain ``(str, Enum)`` member prints as ``RunStatus.FINISHED`` through ``str()`` (and, from
    Python 3.11, through f-strings and ``format()`` too); :class:`enum.StrEnum` does what this
    class does but needs Python 3.11, and morphbench supports 3.10.
    """

    __str__ = str.__str__
    __format__ = str.__format__

    @classmethod
    def parse(cls: type[_Member], value: object) -> _Member | None:
        """The member whose value is ``value`` (or the member itself), ``None`` for anything else:
        for text read from a file or given by a caller, whose problem the caller names."""
        try:
            return cls(value)
        except ValueError:
            return None


class VerificationStatus(TextEnum):
    """What a verification (``bench verify``, ``bench leaderboard --verify``) says of a run,
    declared from best to worst: a run found in several stores gets its worst.

    Attributes:
        VERIFIED: nothing failed and every sampled record reproduced.
        UNVERIFIED: records could not be checked (a task or protocol not installed).
        FAILED: a record differs or a check found a problem.
    """

    VERIFIED = "verified"
    UNVERIFIED = "unverified"
    FAILED = "failed"
