"""Readers (``viewil report``, ``campaign status``, ``campaign export``) open the database read-only, refuse what is
not a results database of this schema with one line naming the file, and never change a byte of it."""

import hashlib
import json
import sqlite3

import pytest
from campaign_fakes import FAKE_ROBOT, FAKE_TRIAL

from view_core.campaign import ResultStore, SerialBackend, parse_spec, run_campaign
from view_core.campaign.store import ResultReader
from view_core.cli import main
from view_core.errors import ConfigError

SPEC = """
[campaign]
name = "readers"
seed = 3
trials = 2

[axes]
task = ["pick", "move"]

[variants.view]
explorer = "view"
"""


def results_db(path):
    run_campaign(parse_spec(SPEC), backend=SerialBackend(trial_fn=FAKE_TRIAL, robot_factory=FAKE_ROBOT), db_path=path)
    return path


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def readers(db, out):
    return {
        "status": ["campaign", "status", "--db", str(db)],
        "status --json": ["campaign", "status", "--db", str(db), "--json"],
        "export": ["campaign", "export", "--db", str(db), "--out", str(out / "t.csv")],
        "export rollouts": ["campaign", "export", "--db", str(db), "--out", str(out / "r.csv"), "--table", "rollouts"],
        "report": ["report", "--db", str(db), "--out", str(out / "report")],
    }


def unrelated(path):
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE trials (id INTEGER PRIMARY KEY, colour TEXT)")
    con.execute("INSERT INTO trials (colour) VALUES ('blue')")
    con.commit()
    con.close()
    return path


def newer(path):
    results_db(path)
    con = sqlite3.connect(path)
    con.execute("PRAGMA user_version = 4")
    con.commit()
    con.close()
    return path


def older(path):
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE campaigns (id INTEGER PRIMARY KEY)")
    con.execute("PRAGMA user_version = 1")
    con.commit()
    con.close()
    return path


BAD = {
    "unrelated SQLite file": (unrelated, "not a viewil results database"),
    "empty file": (lambda p: (p.write_bytes(b""), p)[1], "not a viewil results database"),
    "not SQLite": (lambda p: (p.write_bytes(b"hello, not a database\n" * 50), p)[1], "file is not a database"),
    "newer schema": (newer, "schema version 4; this viewil reads versions 2 to 3 (it was written by a newer viewil"),
    "older schema": (older, "schema version 1; this viewil reads versions 2 to 3 (it was written by an older viewil"),
}


@pytest.mark.parametrize("kind", list(BAD))
def test_every_reader_refuses_what_is_not_a_results_database_and_changes_nothing(tmp_path, capsys, kind):
    make, message = BAD[kind]
    db = make(tmp_path / "x.db")
    before, files = digest(db), sorted(p.name for p in tmp_path.iterdir())
    for name, argv in readers(db, tmp_path).items():
        assert main(argv) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"viewil: {db}: ") and message in err, (name, err)
        assert digest(db) == before, name
    after = sorted(p.name for p in tmp_path.iterdir())
    if kind == "newer schema":  # a WAL database: SQLite's read-only connection adds its -wal / -shm index files
        after = [n for n in after if not n.endswith(("-wal", "-shm"))]
    assert after == files  # no journal, no output file


def test_a_directory_or_a_missing_file_is_one_line_naming_it(tmp_path, capsys):
    (tmp_path / "d.db").mkdir()
    for db, message in ((tmp_path / "d.db", "not a file"), (tmp_path / "none.db", "no such results database")):
        for name, argv in readers(db, tmp_path).items():
            assert main(argv) == 2, name
            err = capsys.readouterr().err
            assert err == f"viewil: --db {db}: {message}\n", name
    assert not (tmp_path / "none.db").exists()


def test_the_writer_refuses_an_unrelated_database_without_touching_it(tmp_path):
    db = unrelated(tmp_path / "x.db")
    before = digest(db)
    with pytest.raises(ConfigError, match="holds tables that are not a viewil results database .trials.") as info:
        run_campaign(parse_spec(SPEC), backend=SerialBackend(trial_fn=FAKE_TRIAL), db_path=db)
    assert info.value.source == str(db)
    assert digest(db) == before and not (tmp_path / "x.db-wal").exists()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    con.close()


def test_readers_leave_a_results_database_as_it_is(tmp_path, capsys):
    db = results_db(tmp_path / "run" / "results.db")
    before = digest(db)
    for name, argv in readers(db, tmp_path).items():
        assert main(argv) == 0, name
        assert digest(db) == before, name
    capsys.readouterr()
    with ResultReader(db) as reader:
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            reader._db.execute("CREATE TABLE sneaky (x)")
        assert len(reader.trials()) == 4 and reader.integrity_check() == "ok"


@pytest.mark.parametrize("field", ["campaign", "variant"])
def test_names_from_the_database_are_checked_before_they_become_file_names(tmp_path, capsys, field):
    db = results_db(tmp_path / "run" / "results.db")
    con = sqlite3.connect(db)
    (spec_json,) = con.execute("SELECT spec_json FROM campaigns").fetchone()
    data = json.loads(spec_json)
    if field == "campaign":
        data["campaign"]["name"] = "../../escaped"
        con.execute("UPDATE campaigns SET name = '../../escaped'")
    else:
        data["variants"] = {"../../escaped": data["variants"]["view"]}
    con.execute("UPDATE campaigns SET spec_json = ?", (json.dumps(data),))
    con.commit()
    con.close()
    out = tmp_path / "a" / "b" / "report"
    assert main(["report", "--db", str(db), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{field} '../../escaped' cannot name a report file" in err and str(db) in err
    assert not list(tmp_path.rglob("escaped*"))


def test_reading_while_a_driver_holds_the_lease(tmp_path, capsys):
    db = results_db(tmp_path / "results.db")
    with ResultStore(db) as writer:
        writer.acquire_lease("readers")
        assert main(["campaign", "status", "--db", str(db), "--json"]) == 0
        (status,) = json.loads(capsys.readouterr().out)
        assert status["done"] == 4 and status["last_run"] == "finished"
