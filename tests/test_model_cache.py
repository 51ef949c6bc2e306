"""The cache of compiled models is correct above all: a change to any file a model reads
is seen, a damaged entry is never trusted, and a cached model gives exactly what a fresh
compile gives."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

import ptmc
from ptmc import model_cache
from ptmc.driver import compile_model

from support import STDLIB

MAIN = """\
model cached "a model that includes another"
include "parts.ptm"
inertia b J = 2 kg*m^2
shaft s a -- b k = k
shaft g b -- ground k = k
"""
PARTS = """\
param k = 100 N*m/rad
inertia a J = 1 kg*m^2
"""


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("PTMC_CACHE_DIR", str(folder))
    return folder / "models"


def cli(*args) -> tuple[int, str, str]:
    from ptmc.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in args])
    return status, out.getvalue(), err.getvalue()


def entries(folder):
    return sorted(folder.glob(f"*{model_cache.SUFFIX}"))


def test_a_second_load_is_a_hit_and_the_same_model(write_model, private_cache):
    path = write_model(MAIN)
    write_model(PARTS, "parts.ptm")
    first = ptmc.load(path)
    assert first._compilation is not None and len(entries(private_cache)) == 1
    again = ptmc.load(path)
    assert again._compilation is None  # read back from the entry, not compiled
    assert again.states == first.states and again.coordinates() == ("a", "b")
    assert again.parameters == first.parameters == {"k": (100.0, "N*m/rad")}
    assert again.matrices().K == first.matrices().K
    assert again.compilation.system == compile_model(str(path)).system


def test_an_edited_included_file_is_seen(write_model):
    path = write_model(MAIN)
    parts = write_model(PARTS, "parts.ptm")
    assert ptmc.load(path).parameters["k"][0] == 100.0
    parts.write_text(PARTS.replace("100", "250"))
    model = ptmc.load(path)
    assert model._compilation is not None  # compiled again
    assert model.parameters["k"][0] == 250.0
    assert ptmc.load(path).parameters["k"][0] == 250.0  # and that is cached in turn


def test_an_included_file_that_disappears_is_an_error_again(write_model):
    path = write_model(MAIN)
    parts = write_model(PARTS, "parts.ptm")
    ptmc.load(path)
    parts.unlink()
    with pytest.raises(ptmc.ModelError, match="cannot include 'parts.ptm'"):
        ptmc.load(path)


def test_an_edited_csv_table_is_seen(write_model):
    path = write_model('table load = csv("load.csv", "s", "N*m")\ninertia a J = 1 kg*m^2\n'
                       'torque T at a = load(t)\n')
    table = write_model("0, 1\n1, 2\n", "load.csv")
    assert ptmc.load(path).system.tables[0].y == (1.0, 2.0)
    table.write_text("0, 1\n1, 3\n")
    assert ptmc.load(path).system.tables[0].y == (1.0, 3.0)


def test_an_edited_main_file_is_seen(write_model):
    path = write_model("inertia a J = 1 kg*m^2\nshaft s a -- ground k = 1 N*m/rad\n")
    assert ptmc.load(path).coordinates() == ("a",)
    path.write_text("inertia a J = 1 kg*m^2\ninertia b J = 1 kg*m^2\n"
                    "shaft s a -- b k = 1 N*m/rad\nshaft g b -- ground k = 1 N*m/rad\n")
    assert ptmc.load(path).coordinates() == ("a", "b")


def test_overrides_are_part_of_the_key(write_model, private_cache):
    path = write_model(MAIN)
    write_model(PARTS, "parts.ptm")
    assert ptmc.load(path, {"k": "2 N*m/rad"}).parameters["k"][0] == 2.0
    assert ptmc.load(path, {"k": 3}).parameters["k"][0] == 3.0
    assert ptmc.load(path).parameters["k"][0] == 100.0
    assert ptmc.load(path, {"k": "2 N*m/rad"}).parameters["k"][0] == 2.0
    assert len(entries(private_cache)) == 3


def test_the_same_text_under_another_name_keeps_its_own_locations(write_model):
    """Warnings name the file as it was given: the reference is part of the key."""
    text = "inertia a J = 1 kg*m^2\ninertia lonely J = 1 kg*m^2\nshaft s a -- ground k = k\n" \
           "param k = 1 N*m/rad\n"
    one, two = write_model(text, "one.ptm"), write_model(text, "two.ptm")
    for path in (one, two, one, two):
        (warning,) = [w for w in ptmc.load(path).warnings if "lonely" in w.message]
        assert warning.span.source.name == str(path)


def test_cached_warnings_print_as_fresh_ones(write_model):
    path = write_model("inertia a J = 1 kg*m^2\ninertia lonely J = 1 kg*m^2\n"
                       "shaft s a -- ground k = 1 N*m/rad\n")
    fresh = cli("check", path)
    cached = cli("check", path)
    assert fresh == cached and "warning: node 'lonely'" in fresh[2]


@pytest.mark.parametrize("damage", ["flip a byte", "truncate", "garbage", "empty",
                                    "wrong digest"])
def test_a_damaged_entry_is_never_trusted(write_model, private_cache, damage):
    path = write_model(MAIN)
    write_model(PARTS, "parts.ptm")
    expected = cli("matrices", path, "--numeric")
    (entry,) = entries(private_cache)
    data = bytearray(entry.read_bytes())
    if damage == "flip a byte":
        data[-10] ^= 0x55
    elif damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = bytearray(b"\x80\x04not a cache entry\n{}\n" + bytes(data[40:]))
    elif damage == "empty":
        data = bytearray()
    else:
        head, rest = bytes(data).split(b" ", 1)
        data = bytearray(head + b" " + b"0" * 64 + rest[64:])
    entry.write_bytes(bytes(data))
    assert cli("matrices", path, "--numeric") == expected
    assert model_cache._read(entry, None) is not None  # rewritten whole
    assert cli("matrices", path, "--numeric") == expected


def test_a_part_that_does_not_unpickle_is_recomputed(write_model):
    path = write_model(MAIN)
    write_model(PARTS, "parts.ptm")
    ptmc.load(path)
    entry = model_cache.lookup(str(path), None)
    entry.parts["compilation"] = b"not a pickle"  # a valid digest of an unusable part
    entry.put()
    model = ptmc.load(path)
    assert model._compilation is None
    assert model.reduced().coordinates == ("a", "b")  # compiled again when needed
    assert model_cache.lookup(str(path), None).get("compilation") is not None  # repaired


def test_an_unusable_cache_folder_means_no_cache_and_no_note(monkeypatch, tmp_path):
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv("PTMC_CACHE_DIR", str(tmp_path / "a-file" / "cache"))
    status, out, err = cli("check", STDLIB / "modelica_first.ptm")
    assert status == 0 and err == "" and "ok" in out


def test_the_folder_keeps_at_most_max_entries(write_model, private_cache, monkeypatch):
    monkeypatch.setattr(model_cache, "MAX_ENTRIES", 3)
    path = write_model("param k = 1 N*m/rad\ninertia a J = 1 kg*m^2\n"
                       "shaft s a -- ground k = k\n")
    for value in range(6):
        ptmc.load(path, {"k": value + 1})
    assert len(entries(private_cache)) == 3
    assert ptmc.load(path, {"k": 6})._compilation is None  # the most recent ones stay


def test_other_overrides_are_not_cached(write_model, private_cache):
    path = write_model("param k = 1 N*m/rad\ninertia a J = 1 kg*m^2\n"
                       "shaft s a -- ground k = k\n")
    assert ptmc.load(path, {"k": np.float64(2.0)}).parameters["k"][0] == 2.0
    assert entries(private_cache) == []


def test_cached_simulation_and_modes_equal_fresh_ones(tmp_path):
    reference = str(STDLIB / "seed001_ptu.ptm")
    fresh = ptmc.Model(compile_model(reference))
    ptmc.load(reference)
    cached = ptmc.load(reference)
    assert cached._compilation is None
    for state in fresh.states:
        assert [m.as_dict() for m in cached.modes(state)] == \
            [m.as_dict() for m in fresh.modes(state)]
    a = fresh.simulate(0.2, backend="python")
    b = ptmc.load(reference).simulate(0.2, backend="python")
    assert a.events == b.events
    for name in a.columns:
        np.testing.assert_array_equal(a[name], b[name])
    assert ptmc.load(reference).emit("c") == fresh.emit("c")
    assert ptmc.load(reference).emit("python") == fresh.emit("python")


def test_a_model_edited_while_it_compiles_is_not_cached(write_model, private_cache,
                                                       monkeypatch):
    path = write_model("inertia a J = 1 kg*m^2\nshaft s a -- ground k = 1 N*m/rad\n")
    from ptmc import driver
    compile_model = driver.compile_model

    def edit_meanwhile(reference, overrides=None):
        path.write_text("inertia b J = 1 kg*m^2\nshaft s b -- ground k = 1 N*m/rad\n")
        return compile_model(reference, overrides)

    monkeypatch.setattr(driver, "compile_model", edit_meanwhile)
    assert ptmc.load(path).coordinates() == ("b",)
    assert entries(private_cache) == []  # the key was made from the text before the edit


def test_the_parser_tables_are_saved_and_a_damaged_copy_is_rebuilt(private_cache,
                                                                    monkeypatch):
    from ptmc.dsl import parser
    monkeypatch.setattr(parser, "_PARSER", None)
    model_cache.prime_parser()
    (tables,) = private_cache.glob("lark-*.tables")
    monkeypatch.setattr(parser, "_PARSER", None)
    model_cache.prime_parser()  # loaded from the file
    assert parser.parser_ready()
    monkeypatch.setattr(parser, "_PARSER", None)
    tables.write_bytes(tables.read_bytes()[:-100])
    model_cache.prime_parser()  # rebuilt and saved again
    assert parser.parser_ready() and model_cache.folder() is not None
    monkeypatch.setattr(parser, "_PARSER", None)
    model_cache.prime_parser()
    assert parser.parser_ready()


def test_syntax_errors_read_the_same_with_saved_tables(write_model, monkeypatch):
    """The saved tables give the same parser: a syntax error's wording and hints."""
    from ptmc.dsl import parser
    path = write_model("inertia a J = 1 kg*m^2\nshaft s a - ground k = 1 N*m/rad\n")
    monkeypatch.setattr(parser, "_PARSER", None)
    built = cli("check", path)
    monkeypatch.setattr(parser, "_PARSER", None)
    model_cache.prime_parser()
    assert cli("check", path) == built and "'--'" in built[2]
