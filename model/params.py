"""A parameter, declared once: its name, type, default, range, label and source in the paper.

Every parameter of the model is a ``Param``: the scenario's own (``model.scenario``) and each
policy's (``PARAMS`` in its file under ``agents/policies``). ``ForagingScenario``, validation,
``forage --param``, sweep files, the store's columns, the app's controls and the parameter
tables of the docs all read these declarations; nothing else lists parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

KINDS = (bool, int, float, str)
INT_MIN, INT_MAX = -(2**63), 2**63 - 1  # whole numbers the compiled rules hold (int64)


@dataclass(frozen=True)
class Param:
    """One public parameter.

    ``low``/``high`` bound numbers (``low_open``/``high_open`` exclude the bound itself);
    ``choices`` lists the values a text parameter may take; ``optional`` lets it be ``None``
    (``none_means`` says what that stands for). ``source`` is where the value comes from: an
    equation or section of the paper, or an assumption of ``docs/model.md``.

    ``learner``: the scenario parameter belongs to a robot's learning (the Q-update's rate and
    discount, its clock), not to the world the robots share, so that a learner of its own in
    the RL environments (``envs.policy_agent.PolicyAgent``) may set it for itself. A policy's
    own parameters (its ``PARAMS``) are always the learner's.
    """

    name: str
    kind: type
    default: Any
    label: str
    doc: str
    source: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    optional: bool = False
    none_means: str = ""
    #: a reading of the paper where its text is ambiguous (docs/model.md, "Readings"); its
    #: default is what the model did before the reading was declared
    reading: bool = False
    learner: bool = False
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"parameter name {self.name!r} is not a Python identifier")
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name}: kind {self.kind!r} is not one of {KINDS}")
        if self.default is None and not self.optional:
            raise ValueError(f"parameter {self.name}: default None needs optional=True")
        self.check(self.coerce(self.default))

    # --- reading values -------------------------------------------------------------------

    def coerce(self, value: Any) -> Any:
        """``value`` (maybe text from a command line) as this parameter's type, or ValueError."""
        if self.optional and (value is None or str(value).strip().lower() == "none"):
            return None
        kind = self.kind
        try:
            if kind is bool:
                if isinstance(value, str):
                    text = value.strip().lower()
                    if text in ("1", "true", "yes", "on"):
                        return True
                    if text in ("0", "false", "no", "off"):
                        return False
                    raise ValueError
                if isinstance(value, bool | int) and value in (0, 1):
                    return bool(value)
                raise ValueError
            if isinstance(value, bool) or value is None:
                raise ValueError
            if kind is int:
                number = float(value) if isinstance(value, str) else value
                if isinstance(number, float):
                    if not number.is_integer():
                        raise ValueError
                    return int(number)
                return int(number)
            if kind is float:
                return float(value)
            if not isinstance(value, str):
                raise ValueError
            return value
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{self.name} = {value!r} is not {_article(kind)}") from None

    def check(self, value: Any) -> None:
        """Raise ``ValueError`` with one sentence if ``value`` is outside the declared range.

        Every message names the value and says what is allowed, in words ("at least 1", "in
        (0, 1]", "a finite number"): also for infinities, NaN and whole numbers too large for
        the compiled rules (64-bit).
        """
        if value is None:
            if self.optional:
                return
            raise ValueError(f"{self.name} must be given")
        if self.choices and value not in self.choices:
            allowed = ", ".join(repr(c) for c in self.choices)
            raise ValueError(f"{self.name} = {value!r} must be one of {allowed}")
        if self.kind not in (int, float):
            return
        if isinstance(value, float) and math.isnan(value):
            raise ValueError(f"{self.name} = nan is not a number: it must be {self.allowed()}")
        if isinstance(value, float) and math.isinf(value):
            raise ValueError(f"{self.name} = {value} is not allowed: it must be {self.allowed()}")
        if self.kind is int and not INT_MIN <= value <= INT_MAX:
            raise ValueError(
                f"{self.name} = {value} is too large: it must be {self.allowed()}, and the "
                f"compiled rules hold whole numbers of at most {INT_MAX} (64 bits)"
            )
        low_bad = self.low is not None and (
            value < self.low or (self.low_open and value == self.low)
        )
        high_bad = self.high is not None and (
            value > self.high or (self.high_open and value == self.high)
        )
        if low_bad or high_bad:
            raise ValueError(f"{self.name} = {value} must be {self.span()}")

    def allowed(self) -> str:
        """What a value must be, in words: "a finite number at least 0", "a whole number in..."."""
        what = "a whole number" if self.kind is int else "a finite number"
        if self.low is None and self.high is None:
            return what if self.kind is float else f"{what} of at most {INT_MAX}"
        return f"{what} {self.span()}"

    def span(self) -> str:
        """The allowed range in words: "at least 1", "in (0, 1]", "a whole number of at least 1"."""
        if self.low is not None and self.high is not None:
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            text = f"in {left}{_num(self.low)}, {_num(self.high)}{right}"
        elif self.low is not None:
            text = f"{'greater than' if self.low_open else 'at least'} {_num(self.low)}"
        elif self.high is not None:
            text = f"{'less than' if self.high_open else 'at most'} {_num(self.high)}"
        else:
            text = "any finite number"
        return text

    def describe(self) -> str:
        """The range or choices as a docs table shows them."""
        if self.choices:
            return " / ".join(self.choices)
        if self.kind is bool:
            return "True / False"
        if self.kind in (int, float):
            return self.span()
        return "text"


def _num(value: float) -> str:
    """A bound or value as a person writes it: 1 rather than 1.0, 0.25 rather than 2.5e-01.
    An int in digits, however long; a whole float of up to 16 digits in digits, a larger one
    as Python writes floats (1e+16)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    value = float(value)
    return str(int(value)) if value.is_integer() and abs(value) < 1e16 else repr(value)


def _article(kind: type) -> str:
    return {
        bool: "true or false",
        int: "a whole number",
        float: "a number",
        str: "a text value",
    }[kind]


def table(params: list[Param]) -> str:
    """A Markdown table of parameters (name, default, range, meaning, source)."""
    lines = ["| name | default | range | meaning | source |", "|---|---|---|---|---|"]
    for p in params:
        default = "None" if p.default is None else repr(p.default).strip("'")
        if p.none_means:
            default += f" (= {p.none_means})"
        lines.append(f"| `{p.name}` | {default} | {p.describe()} | {p.doc} | {p.source} |")
    return "\n".join(lines) + "\n"
