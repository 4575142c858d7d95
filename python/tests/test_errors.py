"""Bad input raises the command line's message, with the key and file it names."""

import pytest

import ehatune
from conftest import DEFAULT, cli


def test_an_unknown_key_names_the_key_the_file_and_the_fix():
    with pytest.raises(ehatune.InputError) as info:
        ehatune.load(DEFAULT, set={"plant.mas": 21.0})
    err = info.value
    assert err.key == "plant.mas"
    assert err.file.endswith("default.toml")
    assert "did you mean `mass`?" in str(err)
    # the same words as the command line's
    out = cli("simulate", str(DEFAULT), "--set", "plant.mas=21.0", check=False)
    assert out.returncode != 0 and str(err) in out.stderr


def test_a_value_out_of_range_and_a_syntax_error(tmp_path):
    with pytest.raises(ehatune.InputError) as info:
        ehatune.load(DEFAULT, set={"plant.mass": -1.0})
    assert "mass" in str(info.value)
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = = 5\n")
    with pytest.raises(ehatune.InputError) as info:
        ehatune.load(bad)
    assert info.value.file == str(bad) and "syntax" in str(info.value)
    with pytest.raises(ehatune.InputError) as info:
        ehatune.load(tmp_path / "missing.toml")
    assert "cannot read experiment file" in str(info.value)
    with pytest.raises(ehatune.InputError):
        ehatune.Experiment.from_toml("seed = 'x'\n")


def test_bad_candidates_say_what_is_wrong():
    e = ehatune.load(DEFAULT, set={"controller.kind": "scheduled"})
    with pytest.raises(ehatune.UsageError, match="5 free parameters"):
        e.evaluate([[1.0, 2.0]])
    with pytest.raises(ehatune.InputError) as info:
        e.evaluate([{"kpp": 1.0}])
    assert info.value.key == "controller.kpp"
    with pytest.raises(ehatune.UsageError, match="not one dict"):
        e.evaluate({"kp": 1.0})
    with pytest.raises(ehatune.UsageError, match="none given"):
        e.evaluate([])
    with pytest.raises(ehatune.UsageError, match="not a finite number"):
        e.evaluate([[float("nan")] * 5])
    with pytest.raises(ehatune.UsageError, match="scenarios"):
        e.evaluate([{"kp": 900.0}], scenarios=0)
    with pytest.raises(ehatune.UsageError, match="threads"):
        e.evaluate([{"kp": 900.0}], threads=0)
    with pytest.raises(ehatune.InputError):
        e.evaluate([{"kp": -5.0}])


def test_the_exceptions_are_one_family():
    assert issubclass(ehatune.InputError, ehatune.Error)
    assert issubclass(ehatune.UsageError, ehatune.Error)
    with pytest.raises(ehatune.UsageError, match="not a run folder"):
        ehatune.verify("experiments")
