"""How far each task column can be trusted: the protocol's agreement with the paper preset, in every table.

A cheap protocol is only useful where it orders designs roughly as the paper's PPO preset does.
The protocol-fidelity study (:mod:`morphbench.leaderboard.protocol_fidelity`) measured that per
task; :func:`annotate` states it in a table of a comparison key: a footer row under the task
columns gives the study's Spearman rho with its interval and the number of designs behind it
(matched on protocol name, parameters, simulator version, task and task version, so a study of
other parameters or versions is never quoted), and marks with
:data:`~morphbench.leaderboard.tables.UNDISCRIMINATING_MARK` the tasks where the protocol does not
discriminate (:func:`~morphbench.leaderboard.protocol_fidelity.discriminates`). A table of one task
gets the same as a note, and the overall ranking names the tasks that do not discriminate.
"""

from __future__ import annotations

from morphbench.leaderboard.metrics import KeyResult
from morphbench.leaderboard.protocol_fidelity import AGREEMENT_THRESHOLD, Agreement, Study, discriminates
from morphbench.leaderboard.tables import UNDISCRIMINATING_MARK, Cell, Table

NOT_MEASURED = "not measured"
"""The entry of a task the study has no row for (this protocol, parameters, task version and simulator)."""
NOT_YET_MEASURED = "not yet measured"
"""The entry of a task the study has a row for, without a correlation yet (the reference scored too few designs)."""


def task_agreements(result: KeyResult, study: Study) -> dict[str, Agreement | None]:
    """The study's row for each task column of the key (``None``: no row matches exactly)."""
    return {column: study.find(result.key, task.name, task.version) for column, task in result.tasks.items()}


def agreement_text(row: Agreement | None) -> str:
    """``0.62 [0.31, 0.85], 12 designs``; :data:`NOT_MEASURED` or :data:`NOT_YET_MEASURED` without a correlation."""
    if row is None:
        return NOT_MEASURED
    if row.spearman is None:
        return NOT_YET_MEASURED
    interval = "" if row.spearman_low is None or row.spearman_high is None else \
        f" [{row.spearman_low:.2f}, {row.spearman_high:.2f}]"
    return f"{row.spearman:.2f}{interval}, {row.common} design{'s' if row.common != 1 else ''}"


def agreement_cell(row: Agreement | None) -> Cell:
    """A footer cell: the agreement text, rho as its value, marked when the task does not discriminate."""
    return Cell(agreement_text(row), None if row is None else row.spearman, undiscriminating=discriminates(row) is False)


def row_label(study: Study) -> str:
    """The label of the agreement footer row."""
    return f"agreement with {study.reference} (Spearman rho [95 % CI], designs)"


def legend(result: KeyResult, study: Study) -> str:
    """The sentence explaining the agreement entries and the mark."""
    reference = study.reference
    return (f"Agreement with {reference}: the protocol-fidelity study's Spearman rank correlation between this "
            f"protocol ({result.key.protocol}{result.key.params_text()}) and {reference} over the designs both "
            f"scored on each task, with its 95 % bootstrap interval and the number of designs, from {study.source}; "
            f"{NOT_MEASURED}: the study has no row for this protocol with these parameters, task version and "
            f"simulator version; {NOT_YET_MEASURED}: {reference} has not scored enough of the task's designs yet. "
            f"{UNDISCRIMINATING_MARK}: the protocol does not discriminate designs on the task (the interval's lower "
            f"bound is at or below {AGREEMENT_THRESHOLD:g}, so there is no evidence it ranks designs as {reference} "
            "does): read that column as noise.")


def annotate(table: Table, result: KeyResult, agreements: dict[str, Agreement | None], study: Study) -> None:
    """Add the agreement under ``table``'s task columns as a footer row, with its legend; a table
    without task columns is left as it is."""
    columns = [column in agreements for column in table.header[1:]]
    if not any(columns):
        return
    cells = [agreement_cell(agreements[column]) if is_task else Cell("")
             for column, is_task in zip(table.header[1:], columns, strict=True)]
    table.footer.append((row_label(study), cells))
    table.notes.append(legend(result, study))


def annotate_task_table(table: Table, row: Agreement | None, result: KeyResult, study: Study) -> None:
    """Add the agreement on the one task of ``table`` (its columns are metrics) as a note."""
    mark = f" {UNDISCRIMINATING_MARK}" if discriminates(row) is False else ""
    table.notes.append(f"{row_label(study).capitalize()} on this task: {agreement_text(row)}{mark}. "
                       + legend(result, study))


def note_undiscriminating(table: Table, agreements: dict[str, Agreement | None], study: Study) -> None:
    """Name, in the notes of a table that averages over tasks (the ranking), the tasks the protocol
    does not discriminate; nothing when there are none."""
    tasks = [column for column, row in agreements.items() if discriminates(row) is False]
    if tasks:
        table.notes.append(f"{UNDISCRIMINATING_MARK} The protocol does not discriminate designs on "
                           f"{', '.join(tasks)} (the study's Spearman lower bound against {study.reference} is at "
                           f"or below {AGREEMENT_THRESHOLD:g}); the averages over tasks include "
                           f"{'that task' if len(tasks) == 1 else 'those tasks'}: see the tables per task.")
