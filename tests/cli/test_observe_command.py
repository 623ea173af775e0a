import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from legiq_torch.cli.commands import main
from legiq_torch.observe.storage import Storage
from support_observe import tiny_cells
from support_postgres import create_database

ROOT = Path(__file__).resolve().parents[2]


def _legiq(capsys, *args) -> tuple[int, str, str]:
    try:
        code = main(["observe", *map(str, args)])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def test_help_and_bad_arguments_answer_in_one_line_before_torch_or_the_web_stack_load(tmp_path):
    results = tmp_path / "results.json"
    results.write_text("{broken")
    cases = [["observe", "--help"], ["observe", "serve"], ["observe", "simulate", "--db", "x.db", "--noise", "2"],
             ["observe", "create", "--db", "x.db"], ["observe", "create", "--db", "x.db", "--from", str(results)],
             ["observe", "create", "--db", "x.db", "--runs", "1", "--tasks", "nowhere"],
             ["observe", "report", "--db", "bad scheme://x"], ["observe", "export", "--db", "x.db", "--out", str(tmp_path)]]
    probe = ("import sys\nfrom legiq_torch.cli.commands import main\ncodes = []\n"
             f"for argv in {cases!r}:\n"
             "    try: main(argv)\n"
             "    except SystemExit as stop: codes.append(stop.code)\n"
             "print(codes, sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'numpy', 'starlette', 'uvicorn', "
             "'matplotlib'}))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.stdout.splitlines()[-1] == "[0, 2, 2, 2, 2, 2, 2, 2] []", done.stderr
    errors = done.stderr.splitlines()
    assert len(errors) == 7 and all(line.startswith("legiq observe") for line in errors)
    for expected in ("the following arguments are required: --db", "--noise: expected a number in [0, 1], got 2",
                     "one of the arguments --from --runs is required", "--from: no readable results document",
                     "nowhere", "neither a file path nor a SQLAlchemy URL", "is a folder; expected a CSV file"):
        assert any(expected in line for line in errors), (expected, errors)


@pytest.mark.slow
def test_create_simulate_export_and_report_a_study(tmp_path, capsys):
    results, db = tmp_path / "results.json", tmp_path / "study.db"
    results.write_text(json.dumps({"cells": tiny_cells()}))
    code, out, err = _legiq(capsys, "create", "--db", db, "--from", results, "--per-group", 2, "--pauses", 2)
    assert code == 0 and out == f"created the study in {db}: 8 stimuli, 16 questions each\n", err
    code, _, err = _legiq(capsys, "create", "--db", db, "--from", results)
    assert code == 2 and "already holds a study" in err
    code, out, _ = _legiq(capsys, "simulate", "--db", db, "--participants", 3, "--seed", 4)
    assert (code, out) == (0, "3 simulated participants gave 48 answers\n")
    code, out, _ = _legiq(capsys, "export", "--db", db, "--out", tmp_path / "answers.csv")
    assert (code, out) == (0, f"wrote {tmp_path / 'answers.csv'}: 48 answers\n")
    exported = list(csv.DictReader((tmp_path / "answers.csv").open()))
    assert len(exported) == 48 and exported[0]["algorithm"] in ("original", "modified")
    report = tmp_path / "report"
    code, out, err = _legiq(capsys, "report", "--db", db, "--out", report, "--draws", 200, "--power-replicates", 2,
                            "--power-sizes", 3, 6)
    assert code == 0, err
    assert sorted(p.name for p in report.iterdir()) == ["STUDY.md", "answers.csv", "figures", "power.json",
                                                        "results.json", "study.json"]
    assert json.loads((report / "study.json").read_text())["study"] == Storage(db).study()
    document = json.loads((report / "results.json").read_text())
    assert document["answers"] == 48 and document["simulations"][0]["seed"] == 4
    assert (report / "answers.csv").read_text() == (tmp_path / "answers.csv").read_text()
    assert len(Storage(db).answer_rows()) == 48


def test_a_study_on_postgresql_is_created_answered_over_http_and_exported(postgres_server_url, tmp_path, capsys):
    results, db = tmp_path / "results.json", create_database(postgres_server_url, "cli_study")
    results.write_text(json.dumps({"cells": tiny_cells()}))
    code, out, err = _legiq(capsys, "create", "--db", db, "--from", results, "--per-group", 1, "--pauses", 1)
    assert code == 0 and out == f"created the study in {db}: 8 stimuli, 4 questions each\n", err
    code, out, _ = _legiq(capsys, "simulate", "--db", db, "--participants", 2, "--seed", 4)
    assert (code, out) == (0, "2 simulated participants gave 8 answers\n")
    code, out, _ = _legiq(capsys, "export", "--db", db, "--out", tmp_path / "answers.csv")
    assert (code, out) == (0, f"wrote {tmp_path / 'answers.csv'}: 8 answers\n")
    assert [row["number"] for row in csv.DictReader((tmp_path / "answers.csv").open())] == ["0"] * 4 + ["1"] * 4
