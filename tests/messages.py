"""Regexes for ``pytest.raises(match=...)`` that check what an error names, not its wording.

An imptune error names the field or flag it is about as a label:
``controller.gains: expected 5 values ...``. A scenario error has one such line per
bad field, and a CLI error has the flag, as in ``--gains: ...``. A test that matches
the whole sentence breaks when the sentence is reworded. A test that matches
``field("controller.gains", "5")`` breaks only when the error stops naming the field,
or stops giving the value that makes the error distinctive.

A token is literal text (passed through ``re.escape``). If a token starts or ends with
a letter or digit, it must be a whole word or number: ``"5"`` matches ``5`` and
``5.0`` but not ``15`` or ``5.2``. A ``re.Pattern`` token is used as the regex it holds.
"""

from __future__ import annotations

import re

__all__ = ["field", "mentions"]

#: the label is not the tail of a longer name (``x.gains``, ``--x-gains``, ``a[0].b``)
_BEFORE = r"(?<![\w.\]-])"
#: nor the head of one (``gains_file``, ``gains[0]``, ``gains.k``)
_AFTER = r"(?![\w\[]|\.\w)"


def _token(token: str | float | re.Pattern[str]) -> str:
    if isinstance(token, re.Pattern):
        return token.pattern
    text = str(token)
    out = re.escape(text)
    if text[:1].isalnum():
        out = r"(?<![\w.])" + out
    if text[-1:].isalnum():
        out += r"(?!\w|\.0*[1-9])"
    return out


def field(name: str, *tokens: str | float | re.Pattern[str]) -> str:
    """A regex: ``name`` labels the error, and every token comes after it on the same line.

    ``name`` is a field path or a flag (``plate.heights_file``,
    ``tuning.p_min[0]``, ``--gains``). It counts as a label when it is followed by
    ``:``, or by parentheses or brackets and then ``:``
    (``task.waypoints[4] (point 5) [0.1, 0.2, 0.3]: ...``), and is not part of a
    longer name. It may be in backquotes, as the export screen writes it.
    It also counts when it is the error's location, alone on its line, as pydantic
    prints it (the tokens are then on the next line), and when it is the first
    word of the message (``swarm_size must be an integer in [2, inf]``). The tokens
    may come in any order, with any words between them, but must be on the label's
    line. In a scenario error each line is about one field.
    """
    ahead = "".join(rf"(?=[^\n]*?{_token(t)})" for t in tokens)
    colon = _BEFORE + re.escape(name) + _AFTER + r"`?(?: \([^)\n]*\)| \[[^\]\n]*\])*:"
    location = r"^[ \t]*" + re.escape(name) + r"[ \t]*\n"
    subject = r"\A" + re.escape(name) + r"(?= )"
    return rf"(?m:(?:{colon}|{location}|{subject}){ahead})"


def mentions(*tokens: str | float | re.Pattern[str]) -> str:
    """A regex: every token appears somewhere in the message, in any order.

    This is for errors about an option, a name or a value that has no field
    label (``unknown optimizer 'simplex'; known optimizers: bees``). A token may be
    ``re.compile(field(...))``: a field label somewhere in the message.
    """
    return r"(?s:\A" + "".join(rf"(?=.*?{_token(t)})" for t in tokens) + ")"
