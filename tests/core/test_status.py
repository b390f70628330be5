"""The one error path: status codes -> one exception class per status."""

import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax._core.status import raise_on_status, raises_eagerly

CLASSES = {
    ts.Status.INVALID_INPUT: (ts.InvalidInputError, ValueError),
    ts.Status.OVERLOAD: (ts.OverloadError, ValueError),
    ts.Status.NOT_CONVERGED: (ts.NotConvergedError, RuntimeError),
    ts.Status.OUT_OF_TABLE: (ts.OutOfTableError, ValueError),
}


@pytest.mark.parametrize("code", list(CLASSES))
def test_each_status_raises_its_own_class_naming_the_first_bad_case(code):
    cls, base = CLASSES[code]
    status = np.zeros((2, 3), np.int32)
    status[1, 0] = code
    status[1, 2] = code
    with pytest.raises(cls) as err:
        raise_on_status("some_entry", status)
    e = err.value
    assert isinstance(e, base) and isinstance(e, ts.StatusError)
    assert e.status == code and e.index == (1, 0) and e.count == 2
    text = str(e)
    assert text.startswith("some_entry: ") and "at index (1, 0)" in text and "2 case(s) in all" in text
    assert f"Status.{code.name}" in text
    assert ("please report" in text) == (code == ts.Status.NOT_CONVERGED)
    # the reason without the Python-only hint (what the CLI prints)
    assert text.startswith(e.reason) and "on_error" not in e.reason and "at index (1, 0)" in e.reason


def test_a_status_prints_as_its_name_and_stays_an_int():
    """Issue 21 item 6: a Status printed as a bare number."""
    s = ts.Status.OVERLOAD
    assert str(s) == f"{s}" == "OVERLOAD" and f"{s:d}" == "2" and f"{s:>3d}" == "  2"
    assert s == 2 and int(s) == 2 and ts.Status(2) is s


def test_ok_batches_and_scalars_pass_and_detail_replaces_the_standard_text():
    raise_on_status("e", np.zeros(5, np.int32))
    raise_on_status("e", np.int32(0))
    with pytest.raises(ts.OverloadError, match=r"^e: too heavy; pass on_error") as err:
        raise_on_status("e", np.int32(ts.Status.OVERLOAD), lambda code, idx: "too heavy")
    assert err.value.index == ()
    # a detail that has nothing to say for this status falls back to the standard message
    with pytest.raises(ts.InvalidInputError, match="invalid input"):
        raise_on_status("e", np.array([1]), lambda code, idx: None)


def test_on_error_option_is_checked():
    assert raises_eagerly("raise") and not raises_eagerly("status")
    with pytest.raises(ValueError, match=r"on_error = 'ignore'; allowed: 'raise', 'status'"):
        raises_eagerly("ignore")


def test_every_entry_point_with_on_error_uses_the_same_classes():
    tire = ts.Tire(20.0, 13.0, 60.0, 5.0, 7.0)
    with pytest.raises(ts.OverloadError, match=r"^tire_equilibrium: load_lb = 10000000.0 exceeds"):
        ts.tire_equilibrium(tire, ts.bekker_soil("paper_sand"), 1e7, 40.0)
    # the option itself is checked before anything else, by every entry point alike
    calls = [
        lambda: ts.tire_equilibrium(None, None, 1.0, 1.0, on_error="warn"),
        lambda: ts.rolling_contact(None, None, 1.0, 1.0, on_error="warn"),
        lambda: ts.takeoff_ground_roll(None, None, 1.0, 0.0, 1.0, 1.0, on_error="warn"),
        lambda: ts.landing_ground_roll(None, None, 1.0, 0.0, 1.0, 1.0, on_error="warn"),
    ]
    for call in calls:
        with pytest.raises(ValueError, match="on_error = 'warn'; allowed"):
            call()
