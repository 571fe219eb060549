"""Subject and operator ids become folder names: one rule, enforced wherever an id enters."""

import pytest

from exotrial.storage import SessionStore
from exotrial.storage.ids import InvalidId, check_id, id_problem


@pytest.mark.parametrize("good", ["s01", "demo01", "P-12_b.3", "a" * 64, "7"])
def test_valid_ids(good):
    assert check_id(good) == good


@pytest.mark.parametrize("bad", ["", "../../evil", "..", "a/b", "a\\b", ".hidden", "a..b",
                                 "-x", "a" * 65, "sp ace", "é", "x\n"])
def test_invalid_ids_are_refused_with_the_rule(bad):
    with pytest.raises(InvalidId) as info:
        check_id(bad)
    assert "letters, digits" in str(info.value)
    assert id_problem(bad, "operator id").startswith("operator id")


def test_the_store_refuses_an_id_that_escapes_the_data_folder(tmp_path):
    out = tmp_path / "DATA"
    with pytest.raises(InvalidId):
        SessionStore.create(out, "../../evil", {})
    assert not (tmp_path / "evil").exists() and not list(tmp_path.rglob("session.json"))


def test_the_store_refuses_a_subject_folder_that_is_a_link_outside(tmp_path):
    out, elsewhere = tmp_path / "DATA", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "s01").symlink_to(elsewhere)
    with pytest.raises(InvalidId, match="outside the data folder"):
        SessionStore.create(out, "s01", {})
    assert not list(elsewhere.iterdir())


def test_cli_refuses_a_bad_subject_id_without_a_traceback(tmp_path, capsys):
    from exotrial.cli.run import main
    from tests.conftest import DEMO_PROTOCOL

    code = main(["--protocol", str(DEMO_PROTOCOL), "--subject", "../../evil", "--out",
                 str(tmp_path / "DATA")])
    err = capsys.readouterr().err
    assert code == 1 and "subject id '../../evil' is not allowed" in err
    assert "Traceback" not in err and not (tmp_path / "evil").exists()
