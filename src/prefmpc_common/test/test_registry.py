"""The registry of extension points: names, import paths, and the errors that name them."""

from __future__ import annotations

import pytest

from prefmpc_common.registry import Registry, RegistryError, is_import_path, load_path


def make() -> Registry:
    return Registry("widget", [("dumps", "json:dumps", "JSON text"), ("sqrt", "math:sqrt", "")])


def test_a_registered_name_loads_its_target_lazily_and_lists_in_order():
    reg = make()
    assert reg.names() == ("dumps", "sqrt")
    assert reg.load("sqrt")(9.0) == 3.0
    assert reg.help() == "dumps (JSON text); sqrt"
    assert "dumps" in reg
    assert "loads" not in reg


def test_an_import_path_loads_without_registration_and_walks_attributes():
    reg = make()
    assert reg.load("os.path:join")("a", "b") == "a/b"
    assert load_path("collections:OrderedDict.fromkeys")(["k"]) == {"k": None}
    assert reg.check("pkg.mod:thing") == "pkg.mod:thing"  # checked for form, not imported


@pytest.mark.parametrize(
    ("text", "ok"),
    [
        ("a.b:c", True),
        ("a:b.c", True),
        ("a", False),
        ("a:", False),
        (":b", False),
        ("a b:c", False),
        ("1a:b", False),
    ],
)
def test_the_form_of_an_import_path(text, ok):
    assert is_import_path(text) is ok


def test_unknown_names_and_bad_paths_are_refused_with_the_choices_or_the_reason():
    reg = make()
    with pytest.raises(RegistryError, match="unknown widget 'nope': choose from dumps, sqrt"):
        reg.load("nope")
    with pytest.raises(RegistryError, match="cannot import 'no_such_module_xyz'"):
        reg.load("no_such_module_xyz:thing")
    with pytest.raises(RegistryError, match="'math' has no 'nothing'"):
        reg.load("math:nothing")


def test_a_name_registers_once_with_a_valid_target():
    reg = make()
    reg.register("pi", "math:pi", "the constant")
    assert reg.load("pi") > 3.14
    with pytest.raises(RegistryError, match="registered already"):
        reg.register("pi", "math:tau")
    with pytest.raises(RegistryError, match="no import path"):
        reg.register("tau", "math.tau")
    with pytest.raises(RegistryError, match="no ':' or ','"):
        reg.register("a,b", "math:tau")


def test_tags_select_names_without_importing():
    reg = Registry("widget", [("a", "no_such_pkg.m:x", "", ("slow",)), ("b", "math:pi", "")])
    assert reg.names(tagged="slow") == ("a",)
    assert reg.names(untagged="slow") == ("b",)
    assert reg.entry("a").tags == frozenset({"slow"})
