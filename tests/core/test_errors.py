"""The project's errors cross a process boundary whole: a campaign's workers (Dask, a process
pool) pickle what a flight raised and the other side rebuilds it."""

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from companion.params import ParamError
from mavhil.errors import ConfigError, LinkError

ERRORS = [
    ConfigError("scenario.toml", "companion.params.TPD_I_RANGE", "unknown parameter"),
    LinkError("udpin:127.0.0.1:14540", "address in use"),
    ParamError("TPD_K_PH", "is out of range", 99.0),
    ParamError("TPD_K_PH", "is not a parameter"),
]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_an_error_pickles_with_its_fields_and_message(error):
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error)
    assert vars(back) == vars(error)


def _raise_config_error():
    raise ERRORS[0]


def test_a_config_error_raised_in_a_worker_process_reaches_the_caller():
    # without __reduce__ the other side cannot rebuild it (TypeError: missing 'field' and
    # 'problem'): multiprocessing.Pool's result thread died on it and map() never returned
    with ProcessPoolExecutor(1) as pool:
        future = pool.submit(_raise_config_error)
        with pytest.raises(ConfigError) as caught:
            future.result(timeout=60)
    assert caught.value.field == "companion.params.TPD_I_RANGE"
