"""The log stream's batches (network/log_stream.py): what a writer sends and when, and what a follower
keeps of a batch."""

from __future__ import annotations

import json

from hypothesis import given
from hypothesis import strategies as st

from network.log_stream import MAX_BATCH_BYTES, LogBatcher, batches_of, split_batch


def test_a_batch_goes_out_once_its_period_has_passed_and_take_sends_the_rest():
    b = LogBatcher(period_s=0.2)
    assert b.add('{"a":1}', 10.0) is None and b.add('{"a":2}', 10.1) is None
    assert b.add('{"a":3}', 10.25) == b'{"a":1}\n{"a":2}\n{"a":3}\n'
    assert b.add('{"a":4}', 10.3) is None  # a new batch starts with its first line
    assert b.take() == b'{"a":4}\n' and b.take() is None


def test_a_full_batch_goes_out_at_once_and_a_line_longer_than_any_batch_goes_alone():
    b = LogBatcher(period_s=100.0, max_bytes=20)
    assert b.add("x" * 9, 0.0) is None
    assert b.add("y" * 10, 0.0) == b"x" * 9 + b"\n"  # the second would overflow: the first goes alone
    assert b.add("z" * 30, 0.0) == b"y" * 10 + b"\n"
    assert b.take() == b"z" * 30 + b"\n"  # too long for a follower, which drops and counts it


@given(st.lists(st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=20), max_size=4)))
def test_every_line_sent_is_received_once_in_order(objs):
    b = LogBatcher(period_s=0.5, max_bytes=120)
    lines = [json.dumps(o) for o in objs]
    batches = [b.add(line, 0.1 * i) for i, line in enumerate(lines)] + [b.take()]
    got = []
    for batch in batches:
        if batch is not None:
            assert len(batch) <= 120 or batch.count(b"\n") == 1
            good, bad = split_batch(batch)
            assert bad == 0
            got += [g.decode() for g in good]
    assert got == lines


def test_all_at_once_lines_make_the_fewest_batches_in_order():
    assert batches_of([]) == []
    assert batches_of(["a" * 9, "b" * 9, "c" * 30, "d"], max_bytes=20) == [
        b"a" * 9 + b"\n" + b"b" * 9 + b"\n",
        b"c" * 30 + b"\n",
        b"d\n",
    ]


def test_a_follower_keeps_only_lines_that_are_one_json_object():
    data = b'{"k":"tick","t":1}\nnot json\n[1,2]\n{"t":NaN}\n\xff\xfe\n\n{"k":"end"}\n{"cut":'
    good, bad = split_batch(data)
    assert good == [b'{"k":"tick","t":1}', b'{"k":"end"}']
    assert bad == 5
    assert split_batch(b"{}\n" * (MAX_BATCH_BYTES // 3 + 1)) == ([], MAX_BATCH_BYTES // 3 + 1)
