"""``python -m report``: the paper's evaluation reproduced and extended, in docs/results.md."""
