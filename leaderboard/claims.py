"""The MorphVAE paper's qualitative claims, checked one by one on a reference table.

Each claim of the paper (Song et al., AAAI 2024; ../shared/reference/morphvae-paper.txt, section
4.5 and the conclusion) is declared once in :data:`PAPER_CLAIMS` with the statistic that decides
it, and :func:`check_claims` decides it on the runs of one comparison key. The statistics are the
leaderboard's own, with the run (the seed) as the unit:

- who beats whom on a task: the probability of improvement P(X > Y) over the runs' final best
  fitness, with its 95 % bootstrap interval (:func:`~morphbench.leaderboard.inference.improvement_interval`,
  after rliable); X *beats* Y when the interval's lower end is above 0.5, *trails* it when the
  upper end is below 0.5, and is *not separated* from it otherwise;
- whose fitness distribution is higher: the same probability between a design of X and a design
  of Y, every evaluated design of every run pooled, its interval resampling runs
  (:func:`~morphbench.leaderboard.inference.pooled_improvement_interval`);
- diversity: the paper's measure, the mean pairwise Hamming distance of each method's designs
  among the top k % of the designs of every compared method pooled, ranked per task and
  averaged over the six tasks, as the paper ranks it (section 4.5, "Diversity").

Why intervals of P(X > Y) rather than Holm-corrected rank-sum tests: the exact two-sided rank-sum
test of five runs against five cannot go below p = 2/252 = 0.0079, so a claim against eight
competitors, corrected by Holm, could never reach 0.05 (8 x 0.0079 = 0.063) whatever the runs
showed. A bootstrap over fewer runs than
:data:`~morphbench.leaderboard.inference.MIN_RUNS_FOR_INTERVALS` (5) cannot show variation they did
not see (two runs against two, every pair in one order, give the interval [1, 1]), so a comparison
resting on fewer seeds is shown but not counted: it leaves the claim undecided.

A claim's verdict is one of :class:`Verdict`. A claim about several tasks gets the worst verdict
of its tasks, in the order contradicted, not shown, undecided, holds: one task that contradicts
it decides it, and it holds only when every task shows it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from morphbench.leaderboard.defaults import CONFIDENCE, DIVERSITY_TOP_PERCENTS, POOL_SEEDS
from morphbench.leaderboard.inference import (
    MIN_RUNS_FOR_INTERVALS,
    Interval,
    improvement_interval,
    pooled_improvement_interval,
    stable_rng,
)
from morphbench.leaderboard.loading import ComparisonKey, Method, Run
from morphbench.leaderboard.metrics import KeyResult, analyse_key, rank_methods
from morphbench.leaderboard.tables import escape_markdown
from morphbench.reference import REFERENCE_PLAN, KeyShape, PlannedMethod, ReferencePlan
from morphbench.states import TextEnum

MORPHVAE_H = PlannedMethod("morphvae-h", shared=True)
"""MorphVAE-H as the paper runs it: one model over the six tasks."""
MORPHVAE_B = PlannedMethod("morphvae-b", shared=True)
"""MorphVAE-B, one model over the six tasks."""
MORPHVAE_H_ALONE = PlannedMethod("morphvae-h", shared=False)
"""MorphVAE-H run on each task alone: the single-task ablation."""
ROBOGAN = PlannedMethod("robogan", shared=True)
"""roboGAN, one model over the six tasks."""
MORPHVAE_METHODS = (MORPHVAE_H, MORPHVAE_B, MORPHVAE_H_ALONE)
COMPETITORS: tuple[PlannedMethod, ...] = tuple(m for m in REFERENCE_PLAN.methods if m not in MORPHVAE_METHODS)
"""What MorphVAE is compared against: every method of the reference other than MorphVAE's: the
paper's baselines (GA, BO, CPPN-NEAT, Speciated Evolver, roboGAN; AIEA and RFEA of its appendix)
and random search, which the paper does not run and which a method must beat as well."""
PAPER_METHODS = (PlannedMethod("ga"), PlannedMethod("bo"), PlannedMethod("cppn-neat"), PlannedMethod("se"),
                 ROBOGAN, MORPHVAE_B, MORPHVAE_H)
"""The seven methods of the paper's main comparison (section 4.5), in its order."""
PAPER_DIVERSITY_RANKS = {10.0: 2.17, 5.0: 1.83}
"""MorphVAE-B's average diversity rank over the six tasks in the paper (of its seven methods), per top k %."""
EVEN = 0.5
"""P(X > Y) of two methods that do not differ."""


class Verdict(TextEnum):
    """What a reference table says of a claim, from the strongest against it to the one for it.

    Attributes:
        CONTRADICTED: the table shows the opposite (e.g. a competitor beats the method claimed best).
        NOT_SHOWN: every method the claim needs is in the table, and it does not show the claim.
        UNDECIDED: the table lacks methods the claim needs, or has them on fewer than five seeds, and
            what it has does not contradict it.
        HOLDS: the table shows the claim with every method it needs.
    """

    CONTRADICTED = "contradicted"
    NOT_SHOWN = "not shown"
    UNDECIDED = "undecided"
    HOLDS = "holds"


@dataclass(frozen=True)
class Finding:
    """A claim on one task (or, for a claim over all tasks, on the table).

    Attributes:
        scope: the task, or what a claim over all tasks is checked on (``diversity top 10 %``).
        verdict: what the table says.
        evidence: the statistics behind it, one sentence.
    """

    scope: str
    verdict: Verdict
    evidence: str


@dataclass(frozen=True)
class Claim:
    """One qualitative claim of the paper and the statistic that decides it.

    Attributes:
        number: its place in :data:`PAPER_CLAIMS`.
        text: the claim, in the paper's terms.
        source: where the paper makes it.
        decided_by: the statistic and the rule, in words.
        check: the findings of the claim on a table.
    """

    number: int
    text: str
    source: str
    decided_by: str
    check: Callable[[ClaimTable], list[Finding]]


@dataclass(frozen=True)
class ClaimCheck:
    """A claim decided on one table: the worst verdict of its findings."""

    claim: Claim
    findings: tuple[Finding, ...]

    @property
    def verdict(self) -> Verdict:
        """The claim's verdict: the worst of its findings' (:class:`Verdict` order)."""
        order = list(Verdict)
        return min((f.verdict for f in self.findings), key=order.index, default=Verdict.UNDECIDED)


def planned_method(method: Method) -> PlannedMethod:
    """The reference's planned method a leaderboard method is (whether or not the plan holds it)."""
    return PlannedMethod(method.optimizer, len(method.shared_tasks) > 1)


class ClaimTable:
    """The runs of one comparison key, with the statistics the claims compare methods by.

    Methods are the reference's planned methods (:class:`~morphbench.reference.PlannedMethod`):
    an optimizer at one parameter setting, run over every task at once or on each alone.
    """

    def __init__(self, key: ComparisonKey, runs: Sequence[Run], plan: ReferencePlan = REFERENCE_PLAN,
                 confidence: float = CONFIDENCE, result: KeyResult | None = None) -> None:
        """Analyse the runs of ``key`` (every run must be a method of ``plan``); ``result``: their
        analysis when the caller has it already (the report), so it is not done twice.

        Raises:
            ValueError: a run is outside the plan, or a planned method has runs of two parameter
                settings (a reference holds one).
        """
        self.plan = plan
        self.confidence = confidence
        self.result: KeyResult = result if result is not None else analyse_key(key, runs, confidence=confidence)
        self.labels: dict[PlannedMethod, str] = {}
        for label, method in self.result.methods.items():
            planned = planned_method(method)
            if planned not in plan.methods:
                raise ValueError(f"{label} is not a method of the reference's plan: check claims on a reference table")
            if planned in self.labels:
                raise ValueError(f"{plan.describe(planned)} has runs of two parameter settings ({self.labels[planned]}, "
                                 f"{label}): a reference table holds one per method")
            self.labels[planned] = label
        self.ranked: list[PlannedMethod] = [
            m for m in dict.fromkeys(PAPER_METHODS + COMPETITORS) if all(self.has(m, task) for task in self.tasks)
        ]
        """The methods the diversity ranks compare: the paper's and the competitors with runs on
        every task, so that every average is over the same tasks and every rank among the same pool."""
        compared = [run for run in self.result.runs if planned_method(run.method) in self.ranked]
        self._pooled = analyse_key(key, compared, confidence=confidence, diversity_pooling=POOL_SEEDS) if compared else None

    @property
    def tasks(self) -> list[str]:
        """The tasks of the table (column labels)."""
        return list(self.result.tasks)

    def name(self, method: PlannedMethod) -> str:
        """How findings name a method: ``morphvae-h``, ``morphvae-h (1 task)`` for the ablation."""
        return self.plan.describe(method)

    def has(self, method: PlannedMethod, task: str) -> bool:
        """The table holds runs of ``method`` on ``task``."""
        label = self.labels.get(method)
        return label is not None and label in self.result.tasks[task].methods

    def seeds(self, method: PlannedMethod, task: str) -> int:
        """How many runs of ``method`` the table holds on ``task``."""
        return self.result.tasks[task].methods[self.labels[method]].n_runs if self.has(method, task) else 0

    def improvement(self, x: PlannedMethod, y: PlannedMethod, task: str) -> Interval:
        """P(X > Y) on ``task`` over the runs' final best fitness, with its interval (both must have runs)."""
        a, b = (self.result.tasks[task].methods[self.labels[m]] for m in (x, y))
        rng = stable_rng("claims final best", task, tuple(a.run_ids), tuple(b.run_ids))
        return improvement_interval([a.final_best], [b.final_best], rng, self.confidence)

    def design_improvement(self, x: PlannedMethod, y: PlannedMethod, task: str) -> Interval:
        """P(a design of X > a design of Y) on ``task``, every evaluated design pooled, resampling runs."""
        a, b = (self.result.tasks[task].methods[self.labels[m]] for m in (x, y))
        fitness = {run.run_id: run.tasks[task].fitness for run in self.result.runs if task in run.tasks}
        rng = stable_rng("claims designs", task, tuple(a.run_ids), tuple(b.run_ids))
        return pooled_improvement_interval([fitness[r] for r in a.run_ids], [fitness[r] for r in b.run_ids], rng,
                                           self.confidence)

    def diversity_ranks(self, percent: float) -> dict[PlannedMethod, list[float]]:
        """Per method of :attr:`ranked`, its diversity rank (1 = most diverse) on each task, in the
        paper's pooling: the top ``percent`` % of those methods' designs pooled."""
        ranks: dict[PlannedMethod, list[float]] = {}
        if self._pooled is None:
            return ranks
        by_label = {label: planned_method(method) for label, method in self._pooled.methods.items()}
        for task in self._pooled.tasks.values():
            values = {label: result.diversity.get(percent) for label, result in task.methods.items()}
            for label, rank in rank_methods(values, higher_is_better=True).items():
                ranks.setdefault(by_label[label], []).append(rank)
        return ranks


def _interval(value: Interval) -> str:
    return f"{value.value:.2f} [{value.low:.2f}, {value.high:.2f}]"


def _seeds(table: ClaimTable, methods: Sequence[PlannedMethod], task: str) -> str:
    """The runs per method behind a finding: ``3``, or ``3-5`` when methods differ."""
    counts = sorted({table.seeds(m, task) for m in methods if table.has(m, task)}) or [0]
    return str(counts[0]) if counts[0] == counts[-1] else f"{counts[0]}-{counts[-1]}"


def _dominance(table: ClaimTable, task: str, pairs: Sequence[tuple[PlannedMethod, PlannedMethod]],
               named: Callable[[PlannedMethod, PlannedMethod], PlannedMethod], statistic: str,
               need_all: bool, designs: bool = False) -> Finding:
    """A finding on whether each (winner, loser) pair of ``pairs`` is separated in that direction.

    Args:
        pairs: the (X, Y) pairs the claim says X > Y of.
        named: which method of a pair the evidence names (the one that varies across pairs).
        statistic: what P(X > Y) is of, as the evidence says it (e.g. ``P(morphvae-h > X)``).
        need_all: the claim holds when X beats Y in every pair (else: when no Y beats its X).
        designs: compare pooled designs (:meth:`ClaimTable.design_improvement`), not final bests.
    """
    measure = table.design_improvement if designs else table.improvement
    beats, level, trails, thin = [], [], [], []
    methods = list(dict.fromkeys(m for pair in pairs for m in pair))
    missing = [table.name(m) for m in methods if not table.has(m, task)]
    for x, y in pairs:
        if not (table.has(x, task) and table.has(y, task)):
            continue
        value = measure(x, y, task)
        entry = f"{table.name(named(x, y))} {_interval(value)}"
        if min(table.seeds(x, task), table.seeds(y, task)) < MIN_RUNS_FOR_INTERVALS:
            thin.append(entry)
        else:
            (beats if value.low > EVEN else trails if value.high < EVEN else level).append(entry)
    if trails:
        verdict = Verdict.CONTRADICTED
    elif missing or thin:
        verdict = Verdict.UNDECIDED
    elif need_all:
        verdict = Verdict.HOLDS if not level else Verdict.NOT_SHOWN
    else:
        verdict = Verdict.HOLDS
    parts = [f"{statistic}:"]
    for title, entries in (("above 0.5", beats), ("not separated from 0.5", level), ("below 0.5", trails),
                           (f"on fewer than {MIN_RUNS_FOR_INTERVALS} seeds, not counted", thin)):
        if entries:
            parts.append(f"{title}: {', '.join(entries)};")
    if missing:
        parts.append(f"not yet in the table: {', '.join(missing)};")
    parts.append(f"{_seeds(table, methods, task)} seed(s) per method.")
    return Finding(task, verdict, " ".join(parts))


def _beats_competitors(method: PlannedMethod, tasks: Sequence[str] | None, designs: bool = False
                       ) -> Callable[[ClaimTable], list[Finding]]:
    """The claim that ``method`` beats every competitor on each of ``tasks`` (``None``: every task)."""
    def check(table: ClaimTable) -> list[Finding]:
        on = table.tasks if tasks is None else [task for task in tasks if task in table.result.tasks]
        name = table.name(method)
        statistic = f"P(a design of {name} > a design of X)" if designs else f"P({name} > X)"
        return [_dominance(table, task, [(method, c) for c in COMPETITORS], lambda x, y: y, statistic,
                           need_all=True, designs=designs) for task in on]
    return check


def _not_beaten(method: PlannedMethod, tasks: Sequence[str]) -> Callable[[ClaimTable], list[Finding]]:
    """The claim that no competitor beats ``method`` on each of ``tasks`` (it is competitive)."""
    def check(table: ClaimTable) -> list[Finding]:
        name = table.name(method)
        return [_dominance(table, task, [(method, c) for c in COMPETITORS], lambda x, y: y, f"P({name} > X)",
                           need_all=False) for task in tasks if task in table.result.tasks]
    return check


def _robogan_trails(table: ClaimTable) -> list[Finding]:
    others = [m for m in PAPER_METHODS if m != ROBOGAN]
    return [_dominance(table, task, [(m, ROBOGAN) for m in others], lambda x, y: x, "P(X > robogan)", need_all=True)
            for task in table.tasks]


def _multitask_helps(table: ClaimTable) -> list[Finding]:
    statistic = f"P({table.name(MORPHVAE_H)} > {table.name(MORPHVAE_H_ALONE)})"
    return [_dominance(table, task, [(MORPHVAE_H, MORPHVAE_H_ALONE)], lambda x, y: y, statistic, need_all=True)
            for task in table.tasks]


def _diversity_most_stable(table: ClaimTable) -> list[Finding]:
    compared = list(dict.fromkeys(PAPER_METHODS + COMPETITORS))
    missing = [table.name(m) for m in compared if m not in table.ranked]
    thin = [table.name(m) for m in compared if table.name(m) not in missing
            and min(table.seeds(m, t) for t in table.tasks) < MIN_RUNS_FOR_INTERVALS]
    findings = []
    for percent in DIVERSITY_TOP_PERCENTS:
        ranks = table.diversity_ranks(percent)
        average = {m: float(np.mean(r)) for m, r in ranks.items()}
        if MORPHVAE_B not in average:
            findings.append(Finding(f"top {percent:g} %", Verdict.UNDECIDED, "morphvae-b is not in the table."))
            continue
        order = sorted(average, key=lambda m: (average[m], table.name(m)))
        shown = ", ".join(f"{table.name(m)} {average[m]:.2f} (spread {np.std(ranks[m]):.2f})" for m in order)
        ahead = [m for m in order if average[m] < average[MORPHVAE_B]]
        level = [m for m in order if m != MORPHVAE_B and average[m] == average[MORPHVAE_B]]
        verdict = (Verdict.UNDECIDED if missing or thin else Verdict.CONTRADICTED if ahead
                   else Verdict.NOT_SHOWN if level else Verdict.HOLDS)
        evidence = (f"average rank over {len(table.tasks)} tasks of the {len(average)} methods with runs on every task "
                    f"(spread: standard deviation of the ranks): {shown}; the paper: morphvae-b "
                    f"{PAPER_DIVERSITY_RANKS[percent]:.2f} of 7.")
        if missing:
            evidence += (f" Not ranked, without runs on every task yet: {', '.join(missing)}; the ranks move as they "
                         "come in.")
        if thin:
            evidence += f" On fewer than {MIN_RUNS_FOR_INTERVALS} seeds: {', '.join(thin)}."
        findings.append(Finding(f"diversity top {percent:g} %", verdict, evidence))
    return findings


FIRST_FOUR = ("Carrier-v0", "Pusher-v0", "Climber-v0", "UpStepper-v0")
"""The tasks the paper says MorphVAE-H wins (section 4.5, "Maximal fitness")."""
LAST_TWO = ("Walker-v0", "Catcher-v0")
"""The tasks the paper says MorphVAE-H is competitive on."""
_BEATS = "per task, P(X > Y) of the final best fitness over runs, lower end of its 95 % interval above 0.5"

PAPER_CLAIMS: tuple[Claim, ...] = (
    Claim(1, "MorphVAE-H outperforms the other methods on Carrier-v0, Pusher-v0, Climber-v0 and UpStepper-v0",
          "section 4.5, Maximal fitness", f"{_BEATS}, for X = morphvae-h against every competitor Y",
          _beats_competitors(MORPHVAE_H, FIRST_FOUR)),
    Claim(2, "MorphVAE-H is competitive on Walker-v0 and Catcher-v0", "section 4.5, Maximal fitness",
          "per task, no competitor Y with P(morphvae-h > Y) below 0.5 (upper end of its interval)",
          _not_beaten(MORPHVAE_H, LAST_TWO)),
    Claim(3, "MorphVAE-B, similar to or slightly below MorphVAE-H, still outperforms the other methods",
          "section 4.5, Maximal fitness", f"{_BEATS}, for X = morphvae-b against every competitor Y, on the tasks of "
          "claim 1", _beats_competitors(MORPHVAE_B, FIRST_FOUR)),
    Claim(4, "MorphVAE-B keeps the most stable diversity: the best average rank over the six tasks (2.17 of 7 "
          "methods for the top 10 %, 1.83 for the top 5 %)", "section 4.5, Diversity",
          "the diversity of each method's designs among the top k % of the designs of every method with runs on "
          "every task, pooled, ranked per task, averaged over the tasks: morphvae-b's average rank the best, for "
          "k = 10 and 5",
          _diversity_most_stable),
    Claim(5, "MorphVAE-H's fitness distributions lie higher than the baselines' in all tasks",
          "section 4.5, Fitness distribution", "per task, P(a design of morphvae-h > a design of Y) over every "
          "evaluated design (runs resampled), lower end above 0.5 against every competitor Y",
          _beats_competitors(MORPHVAE_H, None, designs=True)),
    Claim(6, "roboGAN performs strikingly poorly (low sample efficiency)", "section 4.5, Maximal fitness",
          f"{_BEATS}, for Y = robogan against every other method X of the paper's comparison", _robogan_trails),
    Claim(7, "Multi-task training improves sample efficiency: one MorphVAE-H over the six tasks beats MorphVAE-H "
          "on each task alone", "sections 1 and 6", f"{_BEATS}, for X = morphvae-h (6 tasks), Y = morphvae-h (1 task)",
          _multitask_helps),
)
"""The paper's qualitative claims, in the order of docs/reference.md."""


def check_claims(table: ClaimTable, claims: Sequence[Claim] = PAPER_CLAIMS) -> list[ClaimCheck]:
    """Every claim decided on one table."""
    return [ClaimCheck(claim, tuple(claim.check(table))) for claim in claims]


def reference_claims(key: ComparisonKey, runs: Sequence[Run], confidence: float = CONFIDENCE,
                     result: KeyResult | None = None) -> tuple[ClaimTable, list[ClaimCheck]] | None:
    """The claims checked on the runs of ``key`` when they form a reference table: every method one
    of the reference's planned methods (one setting each) and MorphVAE among them; else ``None``
    (a table of other methods says nothing of the paper's claims). ``result``: the runs' analysis,
    when the caller has it."""
    methods = {planned_method(run.method) for run in runs}
    if not methods & {MORPHVAE_H, MORPHVAE_B}:
        return None
    try:
        table = ClaimTable(key, runs, confidence=confidence, result=result)
    except ValueError:
        return None
    return table, check_claims(table)


SUMMARY_HEADER = ("#", "claim", "source", "decided by", "verdict")
"""The columns of a table of claims."""
FINDINGS_HEADER = ("#", "on", "verdict", "evidence")
"""The columns of a table of findings."""


def claim_rows(checks: Sequence[ClaimCheck]) -> tuple[list[tuple[str, ...]], list[tuple[str, ...]]]:
    """The rows of the two tables a check of claims is shown as: the claims (:data:`SUMMARY_HEADER`)
    and their findings (:data:`FINDINGS_HEADER`), as text."""
    summary = [(str(c.claim.number), c.claim.text, c.claim.source, c.claim.decided_by, str(c.verdict)) for c in checks]
    findings = [(str(c.claim.number), f.scope, str(f.verdict), f.evidence) for c in checks for f in c.findings]
    return summary, findings


def describe_table(table: ClaimTable) -> str:
    """``3 of 11 methods, seeds 0, 1, 2.``: what a check of claims rests on."""
    return f"{len(table.labels)} of {len(table.plan.methods)} methods, seeds {', '.join(map(str, table.result.seeds))}."


def checks_markdown(table: ClaimTable, checks: Sequence[ClaimCheck]) -> list[str]:
    """The lines of the Markdown of a check of claims: what it rests on, the claims, the findings."""
    summary, findings = claim_rows(checks)
    # Only a finding's scope comes from the runs (a task name); the rest is this module's own text.
    findings = [(number, escape_markdown(scope), *rest) for number, scope, *rest in findings]

    def rows(header: Sequence[str], body: list[tuple[str, ...]], bold: int | None = None) -> list[str]:
        cells = [[f"**{text}**" if i == bold else text for i, text in enumerate(row)] for row in body]
        return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + \
            ["| " + " | ".join(row) + " |" for row in cells]

    return [describe_table(table), "", *rows(SUMMARY_HEADER, summary, bold=4), "", *rows(FINDINGS_HEADER, findings)]


def claims_markdown(tables: Sequence[tuple[ClaimTable, KeyShape | None]]) -> str:
    """The claims checked on each table, in Markdown: per table a summary (claim, statistic, verdict)
    and the findings per task (the output of ``bench reference claims``).

    Args:
        tables: each table with its shape against the reference's plan (``None``: not measured).
    """
    lines = []
    for table, shape in tables:
        state = "" if shape is None or shape.complete else " (PARTIAL table)"
        lines += [f"### {table.result.key.label()}{state}", "", *checks_markdown(table, check_claims(table)), ""]
    return "\n".join(lines).rstrip() + "\n"
