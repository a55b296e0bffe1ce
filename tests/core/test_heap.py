"""frozen_heap: what exists on entry is out of the collector's walks until the outermost exit,
even when the flight inside fails; a cycle left behind is collected after it."""

from __future__ import annotations

import gc
import weakref

import pytest

from mavhil.heap import frozen_heap


class Node:
    pass


def test_the_start_up_heap_is_frozen_for_the_flight_and_released_after():
    a, b = Node(), Node()
    a.other, b.other = b, a  # a reference cycle only the collector frees
    gone = weakref.ref(a)
    with frozen_heap():
        frozen = gc.get_freeze_count()
        assert frozen > 0
        with frozen_heap():  # a plant and a companion in one process: frozen once
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen  # the inner exit kept the outer's freeze
        del a, b
        gc.collect()
        assert gone() is not None  # frozen: no collection walks it
    assert gc.get_freeze_count() == 0
    gc.collect()
    assert gone() is None


def test_a_failing_flight_still_unfreezes():
    with pytest.raises(RuntimeError):
        with frozen_heap():
            raise RuntimeError("the flight failed")
    assert gc.get_freeze_count() == 0
