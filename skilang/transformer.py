"""Builds `skilang.ast` nodes while lark's LALR parser reduces, one method per grammar rule.

No parse tree is built: `callbacks` gives the parser one function per grammar rule (lark's
"parse-time transformer", with positions added). A rule's span runs from its first symbol to
its last, keywords and punctuation included, as lark's `propagate_positions` would give it;
the parser does not keep those tokens, so each callback takes the span from the rule's raw
symbols before it drops them. Values that are not nodes (lists, names, flags) travel between
rules as a `_Part` that remembers the first and last token or node it covers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from lark import Token
from lark.grammar import Rule

from skilang import ast
from skilang.ast import name as _mk_name
from skilang.ast import span as _mk_span
from skilang.ast import trusted
from skilang.model import EQUALITY

# The raw symbols of a rule: a token, a node, or a `_Part` (lark's value stack entries).
Raw = Any
# What a rule method receives: its first and last raw symbol (a token or a node, never a
# `_Part`; None for the empty file) and its children as lark's tree would have had them.
Method = Callable[[Any, Any, list[Any]], Any]


class NumberOutOfRange(ValueError):
    """A literal that does not fit a finite double (e.g. `1e400`)."""

    def __init__(self, token: Token) -> None:
        super().__init__(f"number '{token}' is too large")
        self.token = token


class _Part:
    """A rule's value that is not a node, with the first and last token or node it covers."""

    __slots__ = ("first", "last", "value")

    def __init__(self, value: Any, first: Any, last: Any) -> None:
        self.value = value
        self.first = first
        self.last = last


def _span(first: Any, last: Any) -> ast.Span:
    """From the start of `first` to the end of `last` (each a token or a node; a lexer's
    token always has its positions)."""
    start: Any = first if first.__class__ is Token else first.span
    end: Any = last if last.__class__ is Token else last.span
    if last.__class__ is Token:
        end_column = end.end_column - 1  # a token's end column is exclusive
        if end_column < 1:
            end_column = 1
    else:
        end_column = end.end_column
    return _mk_span(start.line, start.column, end.end_line, end_column)


def token_span(tok: Any) -> ast.Span:
    """The span of one token (a name, a unit, an operator)."""
    end = (tok.end_column or 2) - 1
    return _mk_span(
        tok.line or 1, tok.column or 1, tok.end_line or tok.line or 1, end if end > 1 else 1
    )


def _name(tok: Any) -> ast.Name:
    """The name a token writes, spanning the token (`token_span`)."""
    end = (tok.end_column or 2) - 1
    return _mk_name(
        tok.value,
        tok.line or 1,
        tok.column or 1,
        tok.end_line or tok.line or 1,
        end if end > 1 else 1,
    )


def _unit(tok: Token | None) -> tuple[str | None, ast.Span | None]:
    if tok is None:
        return None, None
    return tok.value, token_span(tok)


def _values(part: _Part | None) -> list[Any]:
    return part.value if part is not None else []


def callbacks(rules: list[Rule]) -> dict[Rule, Callable[[list[Raw]], Any]]:
    """One callback per grammar rule, for lark's LALR parser: it receives the rule's raw
    symbols and returns the rule's value (the `start` rule: a `_Part` of the file's items)."""
    methods = ToAst()
    out: dict[Rule, Callable[[list[Raw]], Any]] = {}
    for rule in rules:
        name = rule.alias or rule.options.template_source or rule.origin.name
        if name.startswith("_"):
            method: Method = _inline
        else:
            found = getattr(methods, name, None)
            if found is None and not (rule.options.expand1 and len(rule.expansion) == 1):
                raise AssertionError(f"grammar rule without an AST mapping: {name}")
            method = found or _unreachable  # a `?rule`'s one child passes through
        out[rule] = _callback(rule, method)
    return out


def _unreachable(first: Any, last: Any, children: list[Any]) -> Any:
    raise AssertionError(f"a single-child rule called with {len(children)} children")


def _inline(first: Any, last: Any, children: list[Any]) -> _Part:
    """A `_rule` or a repetition: its children go into its parent's (lark's inlining)."""
    return _Part(children, first, last)


def _callback(rule: Rule, method: Method) -> Callable[[list[Raw]], Any]:
    """The callback of one rule: lark's child filter for LALR with placeholders (drop the
    keywords and punctuation, insert None for each absent `[...]`, splice `_rule`s in), and
    `?rule`'s pass-through of a single child, around the span of the raw symbols."""
    expansion = rule.expansion
    size = len(expansion)
    keep_all = rule.options.keep_all_tokens
    empty = rule.options.empty_indices
    if empty:
        marks = "".join("1" if e else "0" for e in empty)
        nones_at = [len(ones) for ones in marks.split("0")]
    else:
        nones_at = [0] * (size + 1)
    plan: list[tuple[int, bool, int]] = []
    pending = 0
    for i, sym in enumerate(expansion):
        pending += nones_at[i]
        if keep_all or not (sym.is_term and getattr(sym, "filter_out", False)):
            plan.append((i, not sym.is_term and sym.name.startswith("_"), pending))
            pending = 0
    trailing = pending + nones_at[size]
    identity = len(plan) == size and trailing == 0 and not any(e or n for _, e, n in plan)
    expand1 = rule.options.expand1 and not rule.alias

    def filtered(raw: list[Raw]) -> list[Any]:
        out: list[Any] = []
        for i, expand, nones in plan:
            if nones:
                out += [None] * nones
            if expand:
                if out:
                    out += raw[i].value
                else:  # a left-recursive repetition: extend its list in place
                    out = raw[i].value
            else:
                out.append(raw[i])
        if trailing:
            out += [None] * trailing
        return out

    def callback(raw: list[Raw]) -> Any:
        if not raw:
            return method(None, None, [None] * trailing)
        first = raw[0]
        if first.__class__ is _Part:
            first = first.first
        last = raw[-1]
        if last.__class__ is _Part:
            last = last.last
        children = raw if identity else filtered(raw)
        if expand1 and len(children) == 1:
            return children[0]
        return method(first, last, children)

    # The same, shorter, for the two most frequent kinds of rule (a few million calls).
    def inline(raw: list[Raw]) -> _Part:
        first = raw[0]
        if first.__class__ is _Part:
            first = first.first
        last = raw[-1]
        if last.__class__ is _Part:
            last = last.last
        return _Part(raw if identity else filtered(raw), first, last)

    if expand1 and identity and size == 1:
        return _only_child
    if method is _inline and size:
        return inline
    return callback


def _only_child(raw: list[Raw]) -> Any:
    return raw[0]


class ToAst:
    """The rule methods: `(first, last, children)` -> a node, or a `_Part` for other values.
    `_span(first, last)` is the rule's span."""

    # ---- top level --------------------------------------------------------------------
    def start(self, first: Any, last: Any, items: list[Any]) -> _Part:
        return _Part(items, first, last)

    def use_stmt(self, first: Any, last: Any, children: list[Any]) -> ast.UseStmt:
        (target,) = children
        if isinstance(target, Token):
            module, is_file = _unquote(target), True
        else:
            module, is_file = target.value, False
        return trusted(
            ast.UseStmt, {"span": _span(first, last), "module": module, "is_file": is_file}
        )

    def dotted_name(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(".".join(str(c) for c in children), first, last)

    # ---- types and predicates ---------------------------------------------------------
    def type_decl(self, first: Any, last: Any, children: list[Any]) -> ast.TypeDecl:
        name, parent, body = children
        return trusted(
            ast.TypeDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "parent": _name(parent) if parent is not None else None,
                "properties": _values(body),
            },
        )

    def type_body(self, first: Any, last: Any, children: list[ast.PropertyDecl]) -> _Part:
        return _Part(children, first, last)

    def property_decl(self, first: Any, last: Any, children: list[Any]) -> ast.PropertyDecl:
        name, kind, bounds, default = children
        return trusted(
            ast.PropertyDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "kind": kind,
                "bounds": _values(bounds),
                "default": default,
            },
        )

    def bounds_range(self, first: Any, last: Any, children: list[Any]) -> _Part:
        (rng,) = children
        bounds = [
            trusted(
                ast.PropertyBound,
                {
                    "span": v.span,
                    "op": op,
                    "value": v,
                    "unit": rng.unit,
                    "unit_span": rng.unit_span,
                },
            )
            for op, v in ((">=", rng.low), ("<=", rng.high))
        ]
        return _Part(bounds, first, last)

    def bounds_compare(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part([c for c in children if c is not None], first, last)

    def prop_bound(self, first: Any, last: Any, children: list[Any]) -> ast.PropertyBound:
        op, value = children
        return trusted(
            ast.PropertyBound,
            {
                "span": _span(first, last),
                "op": op.value,
                "value": value,
                "unit": None,
                "unit_span": None,
            },
        )

    def bound_op(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(str(children[0]), first, last)

    def prop_kind(self, first: Any, last: Any, children: list[Any]) -> ast.PropertyKind:
        name, size = children
        return trusted(
            ast.PropertyKind,
            {
                "span": _span(first, last),
                "name": _name(name),
                "size": size.value if size is not None else None,
                "is_vector": size is not None,
            },
        )

    def vector_size(self, first: Any, last: Any, children: list[Token | None]) -> _Part:
        (tok,) = children
        if tok is None:
            return _Part(-1, first, last)
        value = float(tok)
        # A non-integral or negative size is reported by the checker as a bad vector size.
        return _Part(int(value) if value.is_integer() and value >= 0 else -2, first, last)

    def typed_params(self, first: Any, last: Any, children: list[ast.TypedParam]) -> _Part:
        return _Part(children, first, last)

    def typed_param(self, first: Any, last: Any, children: list[Token]) -> ast.TypedParam:
        name, typ = children
        return trusted(
            ast.TypedParam, {"span": _span(first, last), "name": _name(name), "type": _name(typ)}
        )

    def predicate_decl(self, first: Any, last: Any, children: list[Any]) -> ast.PredicateDecl:
        name, params = children
        return trusted(
            ast.PredicateDecl,
            {"span": _span(first, last), "name": _name(name), "params": _values(params)},
        )

    # ---- skills -----------------------------------------------------------------------
    def skill_decl(self, first: Any, last: Any, children: list[Any]) -> ast.SkillDecl:
        name, params, *items = children
        pre: list[ast.LiteralNode] = []
        post: list[ast.LiteralNode] = []
        parameters: list[ast.ParamDecl] = []
        for item in items:
            kind, value = item.value
            if kind == "pre":
                pre.extend(value)
            elif kind == "post":
                post.extend(value)
            else:
                parameters.append(value)
        return trusted(
            ast.SkillDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "params": _values(params),
                "pre": pre,
                "post": post,
                "parameters": parameters,
            },
        )

    def pre_clause(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part(("pre", children[0].value), first, last)

    def post_clause(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part(("post", children[0].value), first, last)

    def literals(self, first: Any, last: Any, children: list[ast.LiteralNode]) -> _Part:
        return _Part(children, first, last)

    def _literal(self, first: Any, last: Any, atom: ast.Atom, negated: bool) -> ast.LiteralNode:
        return trusted(
            ast.LiteralNode, {"span": _span(first, last), "atom": atom, "negated": negated}
        )

    def literal(self, first: Any, last: Any, children: list[ast.Atom]) -> ast.LiteralNode:
        return self._literal(first, last, children[0], False)

    def neg_literal(self, first: Any, last: Any, children: list[ast.Atom]) -> ast.LiteralNode:
        return self._literal(first, last, children[0], True)

    def comparison(self, first: Any, last: Any, children: list[Token]) -> ast.LiteralNode:
        """`x == y` / `x != y`: an atom of the built-in predicate `=` (as in PDDL) whose name
        is the operator, with its span; `!=` is the negated atom."""
        left, op, right = children
        span = _span(first, last)
        equality = trusted(ast.Name, {"span": token_span(op), "text": EQUALITY})
        atom = trusted(
            ast.Atom,
            {
                "span": span,
                "predicate": equality,
                "args": [_name(left), _name(right)],
                "bare": False,
            },
        )
        return trusted(ast.LiteralNode, {"span": span, "atom": atom, "negated": str(op) == "!="})

    def comparison_op(self, first: Any, last: Any, children: list[Token]) -> Token:
        return children[0]

    def atom(self, first: Any, last: Any, children: list[Token | None]) -> ast.Atom:
        pred, *args = children
        assert pred is not None  # the grammar requires the predicate's name
        return trusted(
            ast.Atom,
            {
                "span": _span(first, last),
                "predicate": _name(pred),
                "args": [_name(a) for a in args if a is not None],
                "bare": False,
            },
        )

    def bare_atom(self, first: Any, last: Any, children: list[Token]) -> ast.Atom:
        return trusted(
            ast.Atom,
            {"span": _span(first, last), "predicate": _name(children[0]), "args": [], "bare": True},
        )

    def param_kind(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(str(children[0]) == "learn", first, last)

    def param_decl(self, first: Any, last: Any, children: list[Any]) -> _Part:
        learnable, name, param_type, default, prior = children
        kind, rng, choices = param_type.value
        decl = trusted(
            ast.ParamDecl,
            {
                "span": _span(first, last),
                "learnable": learnable.value,
                "name": _name(name),
                "kind": kind,
                "range": rng,
                "choices": choices,
                "default": default,
                "prior": prior,
            },
        )
        return _Part(("param", decl), first, last)

    def real_type(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part(("real", children[0], []), first, last)

    def int_type(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part(("int", children[0], []), first, last)

    def choice_type(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(("choice", None, [_name(c) for c in children]), first, last)

    def range(self, first: Any, last: Any, children: list[Any]) -> ast.ParamRange:
        low, high, unit_tok = children
        unit, unit_span = _unit(unit_tok)
        return trusted(
            ast.ParamRange,
            {
                "span": _span(first, last),
                "low": low,
                "high": high,
                "unit": unit,
                "unit_span": unit_span,
            },
        )

    def prior(self, first: Any, last: Any, children: list[Any]) -> ast.Distribution:
        return children[0]

    def categorical_prior(self, first: Any, last: Any, children: list[Any]) -> ast.CategoricalPrior:
        return trusted(
            ast.CategoricalPrior,
            {"span": _span(first, last), "weights": [c.value for c in children]},
        )

    def choice_weight(self, first: Any, last: Any, children: list[Any]) -> _Part:
        return _Part((_name(children[0]), children[1]), first, last)

    def dist_name(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(str(children[0]), first, last)

    def distribution(self, first: Any, last: Any, children: list[Any]) -> ast.Distribution:
        kind, a, b, unit_tok = children
        unit, unit_span = _unit(unit_tok)
        return trusted(
            ast.Distribution,
            {
                "span": _span(first, last),
                "kind": kind.value,
                "a": a,
                "b": b,
                "unit": unit,
                "unit_span": unit_span,
            },
        )

    # ---- world ------------------------------------------------------------------------
    def world_block(self, first: Any, last: Any, children: list[Any]) -> ast.WorldBlock:
        objects = [c for c in children if c.__class__ is ast.ObjectDecl]
        facts = [c for c in children if c.__class__ is ast.Atom]
        return trusted(
            ast.WorldBlock, {"span": _span(first, last), "objects": objects, "facts": facts}
        )

    def object_decl(self, first: Any, last: Any, children: list[Any]) -> ast.ObjectDecl:
        name, typ, props = children
        return trusted(
            ast.ObjectDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "type": _name(typ),
                "properties": _values(props),
            },
        )

    def prop_block(self, first: Any, last: Any, children: list[ast.PropAssign]) -> _Part:
        return _Part(children, first, last)

    def prop_assign(self, first: Any, last: Any, children: list[Any]) -> ast.PropAssign:
        return trusted(
            ast.PropAssign,
            {"span": _span(first, last), "name": _name(children[0]), "value": children[1]},
        )

    # ---- values -----------------------------------------------------------------------
    def number(self, first: Any, last: Any, children: list[Token | None]) -> ast.Number:
        tok, unit_tok = children
        assert tok is not None
        value = float(tok)
        if not math.isfinite(value):
            raise NumberOutOfRange(tok)
        if unit_tok is None:
            unit, unit_span = None, None
        else:
            unit, unit_span = unit_tok.value, token_span(unit_tok)
        return trusted(
            ast.Number,
            {
                "span": _span(first, last),
                "value": value,
                "text": tok.value,
                "unit": unit,
                "unit_span": unit_span,
            },
        )

    def vector(self, first: Any, last: Any, children: list[Any]) -> ast.Vector:
        *items, unit_tok = children
        unit, unit_span = _unit(unit_tok)
        return trusted(
            ast.Vector,
            {"span": _span(first, last), "items": items, "unit": unit, "unit_span": unit_span},
        )

    def pose_value(self, first: Any, last: Any, children: list[ast.Vector]) -> ast.PoseValue:
        return trusted(
            ast.PoseValue,
            {"span": _span(first, last), "position": children[0], "rpy": children[1]},
        )

    def string(self, first: Any, last: Any, children: list[Token]) -> ast.StringValue:
        return trusted(ast.StringValue, {"span": _span(first, last), "text": _unquote(children[0])})

    def name_value(self, first: Any, last: Any, children: list[Token]) -> ast.NameValue:
        return trusted(ast.NameValue, {"span": _span(first, last), "name": _name(children[0])})

    # ---- goal and randomisation -------------------------------------------------------
    def goal_decl(self, first: Any, last: Any, children: list[Any]) -> ast.GoalDecl:
        return trusted(ast.GoalDecl, {"span": _span(first, last), "literals": children[0].value})

    def randomize_block(self, first: Any, last: Any, children: list[Any]) -> ast.RandomizeBlock:
        return trusted(
            ast.RandomizeBlock,
            {
                "span": _span(first, last),
                "perturbations": [c for c in children if isinstance(c, ast.Perturbation)],
                "starts": [c for c in children if isinstance(c, ast.StartChoice)],
            },
        )

    def _perturbation(
        self, first: Any, last: Any, children: list[Any], additive: bool
    ) -> ast.Perturbation:
        path, dist, clip = children
        return trusted(
            ast.Perturbation,
            {
                "span": _span(first, last),
                "path": path,
                "additive": additive,
                "distribution": dist,
                "clip": clip,
            },
        )

    def add_perturbation(self, first: Any, last: Any, children: list[Any]) -> ast.Perturbation:
        return self._perturbation(first, last, children, True)

    def set_perturbation(self, first: Any, last: Any, children: list[Any]) -> ast.Perturbation:
        return self._perturbation(first, last, children, False)

    def clip_symmetric(self, first: Any, last: Any, children: list[ast.Number]) -> ast.Clip:
        return trusted(
            ast.Clip,
            {
                "span": _span(first, last),
                "symmetric": children[0],
                "low": None,
                "high": None,
                "unit": None,
                "unit_span": None,
            },
        )

    def clip_range(self, first: Any, last: Any, children: list[Any]) -> ast.Clip:
        low, high, unit_tok = children
        unit, unit_span = _unit(unit_tok)
        return trusted(
            ast.Clip,
            {
                "span": _span(first, last),
                "symmetric": None,
                "low": low,
                "high": high,
                "unit": unit,
                "unit_span": unit_span,
            },
        )

    def start_choice(self, first: Any, last: Any, children: list[Any]) -> ast.StartChoice:
        path, known, unknown = children
        return trusted(
            ast.StartChoice,
            {
                "span": _span(first, last),
                "path": path,
                "known": known.value,
                "unknown": _values(unknown),
            },
        )

    def name_set(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part([_name(c) for c in children], first, last)

    def path(self, first: Any, last: Any, children: list[Token]) -> ast.Path:
        return trusted(
            ast.Path, {"span": _span(first, last), "parts": [_name(c) for c in children]}
        )

    # ---- learning ---------------------------------------------------------------------
    def learn_block(self, first: Any, last: Any, children: list[Any]) -> ast.LearnBlock:
        return trusted(
            ast.LearnBlock,
            {
                "span": _span(first, last),
                "settings": [c for c in children if isinstance(c, ast.Setting)],
                "optimizers": [c for c in children if isinstance(c, ast.OptimizerDecl)],
                "objectives": [c for c in children if isinstance(c, ast.ObjectiveDecl)],
                "fixes": [c for c in children if isinstance(c, ast.FixParam)],
                "frees": [c for c in children if isinstance(c, ast.FreeParam)],
                "requirements": [c for c in children if isinstance(c, ast.Requirement)],
            },
        )

    def setting(self, first: Any, last: Any, children: list[Any]) -> ast.Setting:
        return trusted(
            ast.Setting,
            {"span": _span(first, last), "key": _name(children[0]), "value": children[1]},
        )

    def optimizer(self, first: Any, last: Any, children: list[Any]) -> ast.OptimizerDecl:
        name, options = children
        return trusted(
            ast.OptimizerDecl,
            {"span": _span(first, last), "name": _name(name), "options": _values(options)},
        )

    def direction(self, first: Any, last: Any, children: list[Token]) -> _Part:
        return _Part(str(children[0]), first, last)

    def objective(self, first: Any, last: Any, children: list[Any]) -> ast.ObjectiveDecl:
        name, direction, *terms = children
        return trusted(
            ast.ObjectiveDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "direction": direction.value,
                "terms": terms,
            },
        )

    def reward_term(self, first: Any, last: Any, children: list[Any]) -> ast.RewardTermDecl:
        name, weight, args = children
        return trusted(
            ast.RewardTermDecl,
            {
                "span": _span(first, last),
                "name": _name(name),
                "weight": weight,
                "args": _values(args),
            },
        )

    def kv_block(self, first: Any, last: Any, children: list[ast.KeyValue]) -> _Part:
        return _Part(children, first, last)

    def kv(self, first: Any, last: Any, children: list[Any]) -> ast.KeyValue:
        return trusted(
            ast.KeyValue,
            {"span": _span(first, last), "key": _name(children[0]), "value": children[1]},
        )

    def fix_param(self, first: Any, last: Any, children: list[Any]) -> ast.FixParam:
        target, value = children
        return trusted(ast.FixParam, {"span": _span(first, last), "target": target, "value": value})

    def free_param(self, first: Any, last: Any, children: list[Any]) -> ast.FreeParam:
        target, rng = children
        return trusted(ast.FreeParam, {"span": _span(first, last), "target": target, "range": rng})

    def requirement(self, first: Any, last: Any, children: list[Any]) -> ast.Requirement:
        quantity, op, value, percent = children
        # `bound_op` gives a `_Part` of its token, `comparison_op` the token itself
        op_token = op.first if isinstance(op, _Part) else op
        return trusted(
            ast.Requirement,
            {
                "span": _span(first, last),
                "quantity": _name(quantity),
                "op": str(op_token),
                "op_span": token_span(op_token),
                "value": value,
                "percent": percent is not None,
            },
        )


def module(path: str, result: _Part) -> ast.Module:
    """The `Module` of one file from the `start` rule's value: its items sorted into fields."""
    buckets: dict[type[ast.Node], list[Any]] = {
        ast.UseStmt: [],
        ast.TypeDecl: [],
        ast.PredicateDecl: [],
        ast.SkillDecl: [],
        ast.WorldBlock: [],
        ast.GoalDecl: [],
        ast.RandomizeBlock: [],
        ast.LearnBlock: [],
    }
    for item in result.value:
        buckets[item.__class__].append(item)
    span = _span(result.first, result.last) if result.first is not None else ast.Span()
    return trusted(
        ast.Module,
        {
            "span": span,
            "path": path,
            "uses": buckets[ast.UseStmt],
            "types": buckets[ast.TypeDecl],
            "predicates": buckets[ast.PredicateDecl],
            "skills": buckets[ast.SkillDecl],
            "worlds": buckets[ast.WorldBlock],
            "goals": buckets[ast.GoalDecl],
            "randomize": buckets[ast.RandomizeBlock],
            "learn": buckets[ast.LearnBlock],
        },
    )


def _unquote(tok: Token) -> str:
    text = str(tok)[1:-1]
    return text.replace('\\"', '"').replace("\\\\", "\\")
