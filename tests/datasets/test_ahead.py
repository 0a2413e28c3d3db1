"""Reading ahead: the items in order, each read once, errors where their item is asked for."""

import os
import sys
import threading

import pytest

from gstereo.datasets.ahead import BACKGROUND_NICE, read_ahead
from gstereo.errors import GStereoError


def test_items_in_order_read_on_one_worker_thread():
    threads = []

    def read(i):
        threads.append(threading.current_thread())
        return i * i

    assert list(read_ahead(read, 5)) == [0, 1, 4, 9, 16]
    assert len(threads) == 5 and len(set(threads)) == 1 and threads[0] is not threading.current_thread()
    assert list(read_ahead(read, 0)) == []


def test_the_next_item_is_read_while_the_caller_has_this_one():
    started = threading.Event()

    def read(i):
        if i == 1:
            started.set()
        return i

    items = read_ahead(read, 3)
    assert next(items) == 0
    assert started.wait(5)  # item 1 is under way before the caller asks for it
    assert list(items) == [1, 2]


def test_an_error_is_raised_where_its_item_is_asked_for():
    def read(i):
        if i == 2:
            raise GStereoError("pair 2 is corrupt")
        return i

    items = read_ahead(read, 4)
    assert [next(items), next(items)] == [0, 1]  # the items before it come through
    with pytest.raises(GStereoError, match="pair 2 is corrupt"):
        next(items)


def test_closing_early_reads_no_further():
    seen = []

    def read(i):
        seen.append(i)
        return i

    items = read_ahead(read, 10)
    assert next(items) == 0
    items.close()  # waits for item 1 (under way), starts no other
    assert seen == [0, 1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="niceness is per thread on Linux only")
def test_the_reader_runs_at_the_lowest_priority_and_the_caller_keeps_its_own():
    mine = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    seen = list(read_ahead(lambda i: os.getpriority(os.PRIO_PROCESS, threading.get_native_id()), 2))
    assert seen == [max(mine, BACKGROUND_NICE)] * 2
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == mine
