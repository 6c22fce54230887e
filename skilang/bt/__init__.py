"""The behaviour-tree back end: a plan becomes a tree that checks, runs and records each step.

- `spec`: the backend-neutral tree description (`build_tree(task, plan) -> TreeSpec`);
- `btcpp`: export as BehaviorTree.CPP v4 XML;
- `text`: a readable text rendering;
- `pytrees_builder`: an executable py_trees tree (imports py_trees: import it explicitly);
- `skill_behaviour`: the base class of skill implementations (imports py_trees too).

This package's `__init__` stays light (no py_trees) so that the compiler starts fast.
"""

from __future__ import annotations

from skilang.bt.btcpp import to_btcpp_xml
from skilang.bt.spec import TreeSpec, build_tree
from skilang.bt.text import render_text

__all__ = ["TreeSpec", "build_tree", "render_text", "to_btcpp_xml"]
