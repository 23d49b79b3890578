"""The walker interface: every walker package found provides it; one missing a part is refused."""

import types

import pytest

from bipedsim import walkers as registry
from bipedsim.walkers import MEMBERS, WalkerError, check_walker, declares_walker, walkers


def _copy_of(walker, name="bipedsim.fake", **changes):
    fake = types.ModuleType(name)
    for member in MEMBERS:
        setattr(fake, member, getattr(walker, member))
    for member, value in changes.items():
        if value is None:
            delattr(fake, member)
        else:
            setattr(fake, member, value)
    return fake


def test_the_walkers_found_provide_the_interface():
    found = walkers()
    assert found and all(w.MODEL == name for name, w in found.items())
    for w in found.values():
        assert check_walker(w) is w
        assert set(w.CASES) <= set(w.CASE_SOURCES)


@pytest.mark.parametrize("missing", [("run",), ("TABLES", "figures"), ("CASE_SOURCES", "summary_extras")])
def test_a_walker_missing_a_part_is_refused_naming_it(missing):
    fake = _copy_of(next(iter(walkers().values())), **{m: None for m in missing})
    with pytest.raises(WalkerError, match=rf"walker bipedsim.fake is missing {', '.join(missing)} \(a walker provides"):
        check_walker(fake)


def test_a_walker_with_a_wrong_part_is_refused():
    some = next(iter(walkers().values()))
    with pytest.raises(WalkerError, match="run must be callable"):
        check_walker(_copy_of(some, run="not a function"))
    with pytest.raises(WalkerError, match="TABLES must be a bipedsim.walkers.ModelTables"):
        check_walker(_copy_of(some, TABLES={}))
    with pytest.raises(WalkerError, match="no CASE_SOURCES for"):
        check_walker(_copy_of(some, CASE_SOURCES={}))


def test_a_package_declares_a_walker_by_assigning_model(tmp_path):
    (tmp_path / "walker").mkdir()
    (tmp_path / "walker" / "__init__.py").write_text('"""a walker."""\nMODEL = "chain3"\n')
    (tmp_path / "helper").mkdir()
    (tmp_path / "helper" / "__init__.py").write_text('"""not one."""\nfrom x import MODEL\n')
    assert declares_walker(tmp_path / "walker") and not declares_walker(tmp_path / "helper")
    assert not declares_walker(registry.PACKAGE / "plotting") and not declares_walker(registry.PACKAGE / "bench")


def test_an_optimizer_is_a_callable_or_none():
    some = next(iter(walkers().values()))
    fake = _copy_of(some)
    fake.optimize_case = None  # no optimizer: a walker all the same (_copy_of's None removes a member)
    assert check_walker(fake) is fake
    with pytest.raises(WalkerError, match="optimize_case must be callable or None"):
        check_walker(_copy_of(some, optimize_case="no"))
    with pytest.raises(WalkerError, match="is missing OPTIMIZE_OPTIONS"):
        check_walker(_copy_of(some, OPTIMIZE_OPTIONS=None))
