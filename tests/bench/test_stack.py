"""bench.firmware's call graph: GCC's frame kinds (``-fcallgraph-info=su``)."""

import pytest

from bench.firmware import call_graph

NODE = 'node: {{ title: "{n}" label: "{n}\\nx.c:1:1\\n{b} bytes ({k})" }}'


def test_bounded_dynamic_frame_counts_with_its_bound_and_unbounded_is_refused():
    frames, _ = call_graph([NODE.format(n="f", b=192, k="dynamic,bounded")])
    assert frames == {"f": 192}
    with pytest.raises(ValueError, match="f has a dynamic frame"):
        call_graph([NODE.format(n="f", b=16, k="dynamic")])
