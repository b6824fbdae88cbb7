"""bench verify --ledger: each run's verdict is kept as it ends, a rerun takes the verdicts kept
for the same records, options and versions, and a stopped verification resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from morphbench.ledger import LEDGER_FORMAT, LedgerError, VerificationLedger
from morphbench.registry import TASKS
from morphbench.store import RunStore
from morphbench.verify import RecordsOnly, verify_stores, verdict_conditions

from tests.verify._stores import bench, make_store, run_ids, sql

INLINE = ("--executor", "inline")


def _ledger_lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_rerun_takes_every_verdict_from_the_ledger_and_evaluates_nothing(match_store: Path, tmp_path: Path, capsys) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    assert bench("verify", "--store", match_store, "--all", "--ledger", ledger, *INLINE) == 0
    first = capsys.readouterr()
    header, *verdicts = _ledger_lines(ledger)
    assert header["format"] == LEDGER_FORMAT and len(verdicts) == 2
    assert first.err.count("checked (") == 2

    again = verify_stores([match_store], RecordsOnly("nothing"), sample=None, ledger=VerificationLedger(ledger))
    assert [v.from_ledger for v in again] == [True, True]
    assert all(v.status == "verified" for v in again)

    assert bench("verify", "--store", match_store, "--all", "--ledger", ledger, *INLINE) == 0
    second = capsys.readouterr()
    assert second.err.count("from the ledger (") == 2
    assert "2 run(s): 2 verified, 0 unverified, 0 failed; 2 of them from the ledger" in second.out
    assert second.out.splitlines()[:-1] == first.out.splitlines()[:-1]
    assert len(_ledger_lines(ledger)) == 3


def test_a_run_whose_records_changed_since_its_verdict_is_verified_again(match_store: Path, tmp_path: Path, capsys) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    assert bench("verify", "--store", match_store, "--all", "--ledger", ledger, *INLINE) == 0
    changed = run_ids(match_store)["random/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = fitness + 0.25 WHERE run_id = '{changed}' AND idx = 4")
    capsys.readouterr()
    assert bench("verify", "--store", match_store, "--all", "--ledger", ledger, *INLINE) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS run {changed}" in out
    assert "1 verified, 0 unverified, 1 failed; 1 of them from the ledger" in out


def test_other_options_or_another_installation_are_other_conditions(match_store: Path, tmp_path: Path, capsys) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    assert bench("verify", "--store", match_store, "--sample", "3", "--ledger", ledger, *INLINE) == 0
    for other in (["--sample", "4"], ["--sample", "3", "--seed", "1"], ["--sample", "3", "--rtol", "1e-9"],
                  ["--sample", "3", "--no-replay"]):
        capsys.readouterr()
        assert bench("verify", "--store", match_store, *other, "--ledger", ledger, *INLINE) == 0
        assert "from the ledger" not in capsys.readouterr().out, other
    with RunStore(match_store, readonly=True) as store:
        run = store.runs()[0]
    conditions = verdict_conditions(run, 3, 0, 0.0, True)
    assert conditions["versions"]["morphbench"] and conditions["sim_version"]
    assert set(conditions["platform"]) == {"machine", "system", "libc", "simd", "blas"}
    assert conditions["platform"]["libc"].startswith("glibc-") or sys.platform != "linux"
    assert conditions["task_versions"] == {"Match-v0": TASKS.get("Match-v0").version}


def test_the_digest_of_a_run_is_its_records_and_not_its_lease(match_store: Path, tmp_path: Path) -> None:
    run_id = run_ids(match_store)["ga/none"]
    with RunStore(match_store, readonly=True) as store:
        before = store.run_digest(run_id)
        other = store.run_digest(run_ids(match_store)["random/none"])
    assert before != other
    sql(match_store, f"UPDATE runs SET heartbeat = 1.0, owner = 'someone', updated_at = 2.0 WHERE run_id = '{run_id}'")
    with RunStore(match_store, readonly=True) as store:
        assert store.run_digest(run_id) == before
    sql(match_store, f"UPDATE evaluations SET info = '{{\"x\": 1}}' WHERE run_id = '{run_id}' AND idx = 0")
    with RunStore(match_store, readonly=True) as store:
        assert store.run_digest(run_id) != before


def test_a_line_cut_short_by_a_kill_is_left_out_and_replaced_by_the_next_verdict(
    match_store: Path, tmp_path: Path, capsys
) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    assert bench("verify", "--store", match_store, "--ledger", ledger, *INLINE) == 0
    lines = ledger.read_text().splitlines(keepends=True)
    ledger.write_text("".join(lines[:2]) + lines[2][:40])
    assert len(VerificationLedger(ledger)) == 1
    capsys.readouterr()
    assert bench("verify", "--store", match_store, "--ledger", ledger, *INLINE) == 0
    assert "1 of them from the ledger" in capsys.readouterr().out
    assert len(VerificationLedger(ledger)) == 2
    assert len(_ledger_lines(ledger)) == 3


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("runs,fitness\n1,2\n", "is not a bench verify ledger (its first line does not name 'morphbench-verify-ledger')"),
        (json.dumps({"format": LEDGER_FORMAT, "format_version": 9}) + "\n", "format version 9, this morphbench reads 1"),
        (json.dumps({"format": LEDGER_FORMAT, "format_version": 1}) + "\n{\"run_id\": 3}\n", "line 2 is not a verdict"),
    ],
)
def test_a_file_that_is_not_a_ledger_gets_one_line_and_is_left_as_it_was(
    content: str, message: str, match_store: Path, tmp_path: Path, capsys
) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    ledger.write_text(content)
    assert bench("verify", "--store", match_store, "--ledger", ledger, *INLINE) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "give another --ledger PATH" in err and len(err.splitlines()) == 1
    assert ledger.read_text() == content
    with pytest.raises(LedgerError):
        VerificationLedger(ledger)


def test_a_malformed_verdict_is_named_with_its_run(match_store: Path, tmp_path: Path, capsys) -> None:
    ledger = tmp_path / "verdicts.jsonl"
    assert bench("verify", "--store", match_store, "--ledger", ledger, *INLINE) == 0
    header, first, second = _ledger_lines(ledger)
    first["verdict"]["checks"] = "none"
    ledger.write_text("\n".join(json.dumps(line) for line in (header, first, second)) + "\n")
    capsys.readouterr()
    assert bench("verify", "--store", match_store, "--ledger", ledger, *INLINE) == 2
    assert f"the verdict of run {first['run_id']} is malformed" in capsys.readouterr().err


ASK_SECONDS = 0.4
"""How long each replayed ask of ``paced-random`` takes: three asks per run, so more than a second
between two runs' verdicts, time enough to stop the command after the first."""


def test_a_verification_stopped_by_sigterm_keeps_the_ended_verdicts_and_resumes(
    tmp_path: Path, paced_random: None, capsys
) -> None:
    store = make_store(tmp_path / "s.sqlite", ["paced-random"], ["Match-v0"], 6, seeds=range(6))
    ledger = tmp_path / "verdicts.jsonl"
    argv = ["verify", "--store", str(store), "--ledger", str(ledger), *INLINE]
    command = subprocess.Popen(
        [sys.executable, "-m", "morphbench", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "MORPHBENCH_TEST_ASK_SECONDS": str(ASK_SECONDS)},
    )
    first = command.stderr.readline()
    assert first.startswith("bench verify: run ") and "verified, checked" in first
    command.send_signal(signal.SIGTERM)
    out, err = command.communicate(timeout=60)
    assert command.returncode == 143, (out, err)
    kept = len(_ledger_lines(ledger)) - 1
    assert 1 <= kept < 6
    assert f"bench verify: terminated (SIGTERM); {kept} run verdict(s) added to {ledger}, which keeps {kept}; " \
           f"resume with: bench {' '.join(argv)}" in err
    assert out == ""

    assert bench(*argv) == 0
    assert f"6 run(s): 6 verified, 0 unverified, 0 failed; {kept} of them from the ledger" in capsys.readouterr().out


def test_a_verification_stopped_without_a_ledger_says_that_nothing_is_kept(tmp_path: Path, paced_random: None) -> None:
    store = make_store(tmp_path / "s.sqlite", ["paced-random"], ["Match-v0"], 6, seeds=range(3))
    command = subprocess.Popen(
        [sys.executable, "-m", "morphbench", "verify", "--store", str(store), *INLINE],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "MORPHBENCH_TEST_ASK_SECONDS": str(ASK_SECONDS)},
    )
    assert command.stderr.readline().startswith("bench verify: run ")
    command.send_signal(signal.SIGINT)
    _, err = command.communicate(timeout=60)
    assert command.returncode == 130
    assert "bench verify: interrupted; no verdict is kept; give --ledger PATH" in err
