"""Reading programs back: a strict interpreter of a G-code subset, or LinuxCNC's `rs274`.

Both readers return a `ProgramMoves`: every motion block's end pose in machine
joints and in the part frame, with the kinematics mode it ran in, and how the
program ends (`ProgramEnd`). The verify stage and the tests use them to check a
program against its CL data.

- `read_program(text, machine, tool_lengths)` interprets the program itself,
  with LinuxCNC's semantics for a defined subset (below) and an `InputError`
  naming the line and the word for anything outside it: a program is read as
  the controller reads it, or not at all.
- `run_rs274(path, ini=None)` runs ``rs274 -g`` (exit 0 or `Rs274Error`), and
  `parse_rs274(output, machine, part_origin)` maps its canonical calls
  (``STRAIGHT_TRAVERSE``/``STRAIGHT_FEED`` in program coordinates and units,
  the G5X and G92 offsets, the tool length offset, feed rates, the stub-remap
  markers ``MESSAGE("M428")``); a call it cannot map is an `InputError`.

The subset `read_program` interprets (LinuxCNC 2.9 semantics, checked against
``rs274`` by ``tests/test_reader_interpreter.py``):

- lines: comments ``( … )`` (no nesting) and ``;`` to the end of the line,
  spaces anywhere, any case, a line number ``N…`` at the start, ``%`` as the
  first line and as the end;
- words X Y Z A C (the machine's axes), F, S, T, H (with G43), L and P (with
  G10, P also with G64), Q (with G64);
- values: fixed-point numbers, numbered parameters ``#1``–``#4999`` (unset ones
  read 0), local named parameters ``#<name>`` (set before use), indirect
  ``#[…]`` and ``##n``, expressions ``[…]`` with ``+ - * / MOD **`` (LinuxCNC's
  precedence: ``**``, then ``* / MOD``, then ``+ -``, left to right), unary
  signs, and ABS ACOS ASIN ATAN[a]/[b] COS EXP FIX FUP ROUND LN SIN SQRT TAN
  (degrees); parameter settings ``#n = value`` take effect after their line;
- G0 G1 G80, G17 G18 G19, G20 G21, G40, G43 [Hn] G49, G54–G59.3, G61 G61.1
  G64, G90 G91, G90.1 G91.1, G93 G94, G10 L1/L2/L20, G92 G92.1 G92.2 G92.3;
- M2 M30 (the end: nothing after them runs), M3 M4 M5, M6, M7 M8 M9, and the
  machine file's TCP switch codes (``controller.tcp_on``/``tcp_off``).

Everything else is refused: arcs (G2/G3), canned cycles, probing, G4, G28/G30,
G53, G95, cutter compensation, other M-codes, O-words (subroutines, loops),
block delete ``/`` (whether such a line runs depends on the controller's
switch), relational and logical operators, system parameters (``#5000`` and
up) and global or predefined named parameters (``#<_…>``), numbers in
exponent notation (``1e9``; LinuxCNC rejects them), ``nan``/``inf`` and any
expression whose value is not finite.

Start state (LinuxCNC's at program start with an empty parameter file): every
joint at 0 (the machine file has no start position), G54 and every offset
zero, no tool loaded (T0) and no tool length offset (G49), G21 (the machine
files are in mm), G90, G94 with F 0, no motion mode (G80: axis words need G0
or G1 first), identity kinematics, spindle and coolant off.

Tool lengths: ``G43 Hn`` applies tool n's length from ``G10 L1 Pn Z…`` in the
program or from ``tool_lengths``; the joints the reader returns are those of
the tool tip, i.e. the program position plus the work offsets plus (offset in
force − length of the loaded tool). A tool whose length is known to neither is
taken to have the length its own ``G43`` applies (the usual ``T1 M6 G43 H1``
needs no length); a block whose tip cannot be placed without it (``G49`` or
``G43 H2`` with tool 1 loaded, or a Z never named since ``G43`` changed the
offset) is refused.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sculptcam.errors import InputError, SculptcamError
from sculptcam.machine.kinematics import forward, joints_from_angles
from sculptcam.machine.spec import Machine

#: millimetres per inch (G20)
INCH = 25.4


@dataclass(frozen=True)
class ProgramEnd:
    """How a program ends.

    Attributes
    ----------
    code : 'M2', 'M30', '%' or None (the text runs out without an end)
    line : int, the line of the end (rs274: its call number), or the last
        non-blank line when there is none
    spindle : 'off', 'M3' or 'M4', the spindle when the program stops
    coolant : 'off', 'M7', 'M8' or 'M7 M8'
    """

    code: str | None
    line: int
    spindle: str = "off"
    coolant: str = "off"

    @property
    def ended(self) -> bool:
        """The program ends with M2, M30 or its closing ``%``."""
        return self.code is not None

    def problem(self) -> str | None:
        """The report's line for a program without its end, or None."""
        if self.ended:
            return None
        left = []
        if self.spindle != "off":
            left.append(f"spindle still on: {self.spindle}")
        if self.coolant != "off":
            left.append(f"coolant still on: {self.coolant}")
        state = ", ".join(left) or "spindle and coolant off"
        return f"program ends without M2/M30 at line {self.line} ({state})"

    def as_dict(self) -> dict:
        """JSON-ready: ``code``, ``line``, ``spindle``, ``coolant``."""
        return {
            "code": self.code,
            "line": self.line,
            "spindle": self.spindle,
            "coolant": self.coolant,
        }


@dataclass(frozen=True)
class ProgramMoves:
    """Motion blocks of a program, in order.

    Attributes
    ----------
    kind : (b,) int, 0 rapid (G0), 1 feed (G1)
    tcp : (b,) bool, TCP kinematics active
    words : (b, 5) float, program X Y Z (mm) A C (rad) after modal fill
    joints : (b, 5) float, machine joints of the tool tip (identity: program
        position + work offsets; TCP: the inverse kinematics)
    tips : (b, 3) float, mm, part frame
    axes : (b, 3) float, unit, part frame
    feed : (b,) float, the F word in force (G93: 1/min; G94: mm/min; NaN for G0)
    inverse_time : (b,) bool, G93 in force
    line : (b,) int, 1-based program line (own reader) or rs274 call number
    part_origin : (3,) float, W
    end : ProgramEnd or None (not known)
    """

    kind: np.ndarray
    tcp: np.ndarray
    words: np.ndarray
    joints: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    feed: np.ndarray
    inverse_time: np.ndarray
    line: np.ndarray
    part_origin: np.ndarray
    end: ProgramEnd | None = None


_ORIGIN = re.compile(r"\(PART_ORIGIN X([-0-9.]+) Y([-0-9.]+) Z([-0-9.]+)\)")


def part_origin_of(text: str) -> np.ndarray:
    """W from the program's ``(PART_ORIGIN X… Y… Z…)`` line."""
    m = _ORIGIN.search(text)
    if m is None:
        raise InputError("no (PART_ORIGIN X… Y… Z…) line in the program")
    return np.array([float(g) for g in m.groups()])


def _assemble(machine, kind, tcp, words, points, feed, inv, line, origin, end) -> ProgramMoves:
    """ProgramMoves from the blocks' words and tip points.

    ``points`` (b, 5): identity blocks the tip joints; TCP blocks the tip in the
    table frame and the joint angles (the inverse kinematics gives the joints).
    """
    words = np.asarray(words, dtype=float).reshape(-1, 5)
    points = np.asarray(points, dtype=float).reshape(-1, 5)
    tcp = np.asarray(tcp, dtype=bool)
    origin = np.asarray(origin, dtype=float)
    joints = points.copy()
    tips, axes = forward(machine, joints, origin)
    if tcp.any():
        tips[tcp] = points[tcp, :3] - origin
        joints[tcp] = joints_from_angles(machine, tips[tcp], points[tcp, 3], points[tcp, 4], origin)
    return ProgramMoves(
        np.asarray(kind, dtype=int),
        tcp,
        words,
        joints,
        tips,
        axes,
        np.asarray(feed, dtype=float),
        np.asarray(inv, dtype=bool),
        np.asarray(line, dtype=int),
        origin,
        end,
    )


class _Blocks:
    """Motion blocks as a reader meets them; `assemble` makes the ProgramMoves."""

    def __init__(self):
        self.kind, self.tcp, self.words, self.points = [], [], [], []
        self.feed, self.inv, self.line = [], [], []

    def add(self, kind, tcp, words, point, feed, inverse_time, line) -> None:
        self.kind.append(kind)
        self.tcp.append(tcp)
        self.words.append(words)
        self.points.append(point)
        self.feed.append(feed)
        self.inv.append(inverse_time)
        self.line.append(line)

    def assemble(self, machine: Machine, part_origin, end) -> ProgramMoves:
        cols = (self.kind, self.tcp, self.words, self.points, self.feed, self.inv, self.line)
        return _assemble(machine, *cols, part_origin, end)


# --------------------------------------------------------------------------
# the interpreter: lines → words → LinuxCNC's order of execution


class _Refused(SculptcamError):
    """A line outside the subset (or one LinuxCNC rejects); the message names the word."""


#: the words of the subset besides G and M (N only at the start of a line)
_LETTERS = frozenset("acfghlmpqstxyz")
_AXES = "xyzac"
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)")
_NAME = re.compile(r"[a-z]+")
_EXPONENT = re.compile(r"e[-+]?\d")
#: a line of plain words only (the fast path: no expression, parameter or comment)
_SIMPLE = re.compile(r"(?:[acfghlmpqstxyz][-+]?(?:\d+\.?\d*|\.\d+))+")
_TOKEN = re.compile(r"([a-z])([-+]?(?:\d+\.?\d*|\.\d+))")
_LINE_NUMBER = re.compile(r"n\d+")
#: binary operators: precedence (LinuxCNC's: ** over * / MOD over + -)
_PRECEDENCE = {"**": 3, "*": 2, "/": 2, "mod": 2, "+": 1, "-": 1}
_LOGICAL = ("eq", "ne", "gt", "ge", "lt", "le", "and", "or", "xor")
#: parameters from here up are LinuxCNC's system parameters (state, offsets)
_SYSTEM_PARAMETERS = 5000


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise _Refused(f"{what}: the value is {'not a number' if value != value else 'infinite'}")
    return value


def _acos(x):
    if not -1.0 <= x <= 1.0:
        raise _Refused(f"ACOS of {x:g}, outside -1…1")
    return math.degrees(math.acos(x))


def _asin(x):
    if not -1.0 <= x <= 1.0:
        raise _Refused(f"ASIN of {x:g}, outside -1…1")
    return math.degrees(math.asin(x))


def _ln(x):
    if not x > 0.0:
        raise _Refused(f"LN of {x:g}, not positive")
    return math.log(x)


def _sqrt(x):
    if x < 0.0:
        raise _Refused(f"SQRT of {x:g}, negative")
    return math.sqrt(x)


def _exp(x):
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def _round(x):
    # LinuxCNC: (int) (x ± 0.5), half away from zero
    return float(math.trunc(x + (-0.5 if x < 0.0 else 0.5)))


_FUNCTIONS = {
    "abs": abs,
    "acos": _acos,
    "asin": _asin,
    "cos": lambda x: math.cos(math.radians(x)),
    "exp": _exp,
    "fix": lambda x: float(math.floor(x)),
    "fup": lambda x: float(math.ceil(x)),
    "ln": _ln,
    "round": _round,
    "sin": lambda x: math.sin(math.radians(x)),
    "sqrt": _sqrt,
    "tan": lambda x: math.tan(math.radians(x)),
}


def _binary(op: str, a: float, b: float) -> float:
    """LinuxCNC's binary operations (``execute_binary``)."""
    if op == "+":
        return a + b
    if op == "-":
        return a - b
    if op == "*":
        return a * b
    if op == "/":
        if b == 0.0:
            raise _Refused("division by zero")
        return a / b
    if op == "mod":
        if b == 0.0:
            raise _Refused("MOD by zero (not a number)")
        r = math.fmod(a, b)
        return r if r >= 0.0 else r + abs(b)
    # "**"
    if a < 0.0 and math.floor(b) != b:
        raise _Refused(f"{a:g} ** {b:g}: a negative number to a non-integer power")
    try:
        return math.pow(a, b)
    except OverflowError:
        return math.inf
    except ValueError:  # 0 ** negative: C's pow gives infinity
        return math.inf


def _clean(raw: str) -> str:
    """One line as LinuxCNC reads it: no spaces, lower case, each comment one separator.

    A comment ``( … )`` becomes ``\\x00``, which ends a word (``X1(c)0`` is not
    ``X10``); ``;`` ends the line. Nested or unclosed comments are refused.
    """
    if "(" not in raw and ")" not in raw and ";" not in raw:
        return "".join(raw.split()).lower()
    out = []
    i, n = 0, len(raw)
    while i < n:
        c = raw[i]
        if c == ";":
            break
        if c == "(":
            close = raw.find(")", i + 1)
            if close < 0:
                raise _Refused("unclosed comment")
            inner = raw.find("(", i + 1, close)
            if inner >= 0:
                raise _Refused("nested comment")
            out.append("\x00")
            i = close + 1
            continue
        if c == ")":
            raise _Refused("')' without '('")
        if not c.isspace():
            out.append(c.lower())
        i += 1
    return "".join(out)


def _shown(text: str) -> str:
    """A cleaned word as a message shows it (upper case, comments as spaces)."""
    return text.replace("\x00", " ").strip().upper()


class _Line:
    """Recursive-descent parser of one cleaned line over the interpreter's parameters.

    ``words`` {letter: (value, text)} (G and M excluded), ``gcodes`` [(code × 10,
    text)], ``mcodes`` [(code, text)], ``assign`` [(key, value)] (applied after
    the line, as LinuxCNC does).
    """

    def __init__(self, text: str, numbered: dict, named: dict):
        self.s = text
        self.i = 0
        self.numbered = numbered
        self.named = named
        self.words = {}
        self.gcodes = []
        self.mcodes = []
        self.assign = []
        self.unknown = None  # the first word outside the subset: (letter, start)

    # ---- values

    def _peek(self) -> str:
        return self.s[self.i] if self.i < len(self.s) else ""

    def _expect(self, c: str, what: str) -> None:
        if self._peek() != c:
            got = self._peek().replace("\x00", "(comment)") or "the end of the line"
            raise _Refused(f"{what}: expected '{c}', got {got}")
        self.i += 1

    def value(self) -> float:
        """A real value: number, expression, parameter, unary function or signed value."""
        c = self._peek()
        if c in ("", "\x00"):
            raise _Refused("a value is missing")
        if c == "[":
            self.i += 1
            v = self.expression()
            self._expect("]", "expression")
            return v
        if c == "#":
            return self.parameter()
        nxt = self.s[self.i + 1 : self.i + 2]
        if c in "+-" and not (nxt.isdigit() or nxt == "."):
            self.i += 1
            v = self.value()
            return -v if c == "-" else v
        if c.isalpha():
            return self.function()
        return self.number()

    def number(self) -> float:
        m = _NUMBER.match(self.s, self.i)
        if m is None:
            raise _Refused(f"'{_shown(self.s[self.i : self.i + 8])}' is not a number")
        end = m.end()
        rest = self.s[end:]
        if rest[:1] == ".":
            raise _Refused(f"'{_shown(m.group(0) + rest[:8])}' is not a number")
        if _EXPONENT.match(rest):
            e = _EXPONENT.match(rest).group(0)
            raise _Refused(
                f"a number in exponent notation ('{_shown(m.group(0) + e)}…'): "
                "LinuxCNC reads fixed-point numbers only"
            )
        self.i = end
        return float(m.group(0))

    def function(self) -> float:
        m = _NAME.match(self.s, self.i)
        name = m.group(0)
        if name not in _FUNCTIONS and name != "atan":
            for word in ("nan", "infinity", "inf"):
                if name.startswith(word):
                    raise _Refused(f"'{word.upper()}' is not a number")
            raise _Refused(f"'{name.upper()}' is not a number or a unary function of the subset")
        self.i = m.end()
        self._expect("[", name.upper())
        a = self.expression()
        self._expect("]", name.upper())
        if name == "atan":
            self._expect("/", "ATAN[a]/[b]")
            self._expect("[", "ATAN[a]/[b]")
            b = self.expression()
            self._expect("]", "ATAN[a]/[b]")
            return math.degrees(math.atan2(a, b))
        return _finite(_FUNCTIONS[name](a), name.upper())

    def expression(self) -> float:
        """The inside of ``[ … ]``, up to (not including) its ``]``."""
        return self._binary(1)

    def _binary(self, lowest: int) -> float:
        left = self.value()
        while True:
            op = self._operator()
            if op is None or _PRECEDENCE[op] < lowest:
                return left
            self.i += len(op)
            right = self._binary(_PRECEDENCE[op] + 1)  # left to right within a level
            left = _finite(_binary(op, left, right), f"[… {op.upper()} …]")

    def _operator(self) -> str | None:
        s, i = self.s, self.i
        c = self._peek()
        if c == "]":
            return None
        if s.startswith("**", i):
            return "**"
        if c in "*/+-":
            return c
        if s.startswith("mod", i):
            return "mod"
        for op in _LOGICAL:
            if s.startswith(op, i):
                raise _Refused(f"the operator {op.upper()} (relational/logical) is not supported")
        got = _shown(s[i : i + 8]) or "the end of the line"
        raise _Refused(f"expected an operator or ']' in an expression, got '{got}'")

    def _index(self) -> int:
        v = self.value()
        n = round(v)
        if abs(v - n) > 1e-4:
            raise _Refused(f"parameter number {v:g} is not an integer")
        if n < 1:
            raise _Refused(f"parameter number {n} is out of range")
        if n >= _SYSTEM_PARAMETERS:
            raise _Refused(f"system parameter #{n} is not supported")
        return int(n)

    def _name(self) -> str:
        end = self.s.find(">", self.i + 1)
        if end < 0:
            raise _Refused("named parameter without its '>'")
        name = self.s[self.i + 1 : end]
        if not name or "\x00" in name:
            raise _Refused("empty named parameter")
        if name.startswith("_"):
            raise _Refused(f"global or predefined parameter #<{name}> is not supported")
        self.i = end + 1
        return name

    def parameter(self) -> float:
        self.i += 1  # '#'
        if self._peek() == "<":
            name = self._name()
            if name not in self.named:
                raise _Refused(f"named parameter #<{name}> is not set")
            return self.named[name]
        return self.numbered.get(self._index(), 0.0)

    # ---- the line

    def parse(self) -> _Line:
        s = self.s
        if s.startswith("/"):
            raise _Refused(
                "block delete '/' is not supported (whether the line runs depends on the "
                "controller's block-delete switch)"
            )
        m = _LINE_NUMBER.match(s)
        if m:
            self.i = m.end()
        elif s.startswith("n"):
            raise _Refused("N word without a line number")
        if s.startswith("o", self.i):
            raise _Refused("O-words (subroutines, loops, conditionals) are not supported")
        rest = s[self.i :]
        if _SIMPLE.fullmatch(rest):
            words = self.words
            for letter, text in _TOKEN.findall(rest):
                if letter in words or letter in "gm":
                    self._word(letter, float(text), letter + text)
                else:
                    words[letter] = (float(text), text)
            return self
        while self.i < len(s):
            c = s[self.i]
            if c == "\x00":
                self.i += 1
                continue
            start = self.i
            if c == "#":
                self._setting()
                continue
            if not c.isalpha():
                raise _Refused(f"bad character '{c}'")
            self.i += 1
            if c not in _LETTERS:
                if c == "e" or c == "n" or c == "o":
                    self._unknown_letter(c, start)
                try:  # refused after the G-codes (G2 names itself before its I and J)
                    self.value()
                except _Refused:
                    self._unknown_letter(c, start)
                self.unknown = self.unknown or (c, start)
                continue
            try:
                v = self.value()
            except _Refused as exc:
                raise _Refused(f"{c.upper()} word: {exc}") from None
            self._word(c, v, s[start : self.i])
        return self

    def refuse_unknown(self) -> None:
        """Refuse the first word outside the subset, if the line has one."""
        if self.unknown is not None:
            self._unknown_letter(*self.unknown)

    def _setting(self) -> None:
        self.i += 1  # '#'
        key = ("name", self._name()) if self._peek() == "<" else self._index()
        self._expect("=", "parameter setting")
        self.assign.append((key, self.value()))

    def _unknown_letter(self, c: str, start: int) -> None:
        s = self.s
        if c == "e" and start > 0 and (s[start - 1].isdigit() or s[start - 1] == "."):
            j = start - 1
            while j > 0 and (s[j - 1].isdigit() or s[j - 1] in ".+-"):
                j -= 1
            shown = _shown(s[max(0, j - 1) : start + 4])
            raise _Refused(
                f"a number in exponent notation ('{shown}'): LinuxCNC reads fixed-point "
                "numbers only"
            )
        reasons = {
            "b": "the machine has no B axis",
            "u": "the machine has no U axis",
            "v": "the machine has no V axis",
            "w": "the machine has no W axis",
            "i": "arc words are not supported",
            "j": "arc words are not supported",
            "k": "arc words are not supported",
            "r": "arcs and rotated coordinate systems are not supported",
            "d": "cutter radius compensation is not supported",
            "o": "O-words (subroutines, loops, conditionals) are not supported",
            "n": "a line number is allowed only at the start of the line",
        }
        word = _shown(s[start : start + 8])
        raise _Refused(f"'{word}': {reasons.get(c, f'{c.upper()} words are not supported')}")

    def _word(self, letter: str, value: float, text: str) -> None:
        if letter == "g":
            code = round(value * 10.0)
            if abs(value * 10.0 - code) > 1e-6:
                raise _Refused(f"'{_shown(text)}' is not a G-code")
            self.gcodes.append((int(code), text))
        elif letter == "m":
            code = round(value)
            if abs(value - code) > 1e-6:
                raise _Refused(f"'{_shown(text)}' is not an M-code")
            self.mcodes.append((int(code), text))
        else:
            if letter in self.words:
                raise _Refused(f"two {letter.upper()} words on one line")
            self.words[letter] = (value, text)


def _gname(code10: int) -> str:
    return f"G{code10 // 10}" if code10 % 10 == 0 else f"G{code10 // 10}.{code10 % 10}"


#: G-codes of the subset: code × 10 → modal group (LinuxCNC's groups; 0 = non-modal)
_G_GROUP = {
    0: 1, 10: 1, 800: 1,
    170: 2, 180: 2, 190: 2,
    900: 3, 910: 3,
    901: 4, 911: 4,
    930: 5, 940: 5,
    200: 6, 210: 6,
    400: 7,
    430: 8, 490: 8,
    540: 12, 550: 12, 560: 12, 570: 12, 580: 12, 590: 12, 591: 12, 592: 12, 593: 12,
    610: 13, 611: 13, 640: 13,
    100: 0, 920: 0, 921: 0, 922: 0, 923: 0,
}  # fmt: skip
#: why known G-codes outside the subset are refused
_G_REFUSED = {
    20: "verify simulates G0 and G1 moves only; post the program with straight moves",
    30: "verify simulates G0 and G1 moves only; post the program with straight moves",
    40: "dwell",
    50: "splines", 51: "splines", 52: "splines", 53: "splines",
    70: "lathe diameter mode", 80: "lathe radius mode",
    280: "go to a stored position", 281: "go to a stored position",
    300: "go to a stored position", 301: "go to a stored position",
    330: "spindle-synchronised motion", 331: "spindle-synchronised motion",
    382: "probing", 383: "probing", 384: "probing", 385: "probing",
    410: "cutter radius compensation", 411: "cutter radius compensation",
    420: "cutter radius compensation", 421: "cutter radius compensation",
    431: "dynamic tool length offset", 432: "dynamic tool length offset",
    520: "local offsets", 530: "moves in machine coordinates",
    730: "canned cycles", 760: "canned cycles",
    810: "canned cycles", 820: "canned cycles", 830: "canned cycles", 840: "canned cycles",
    850: "canned cycles", 860: "canned cycles", 870: "canned cycles", 880: "canned cycles",
    890: "canned cycles",
    950: "feed per revolution", 960: "constant surface speed", 970: "spindle speed mode",
    980: "canned-cycle retract mode", 990: "canned-cycle retract mode",
}  # fmt: skip
_M_GROUP = {2: 4, 30: 4, 6: 6, 3: 7, 4: 7, 5: 7, 7: 8, 8: 8, 9: 8}
#: the G-codes of group 0 that take axis words
_AXIS_USERS = (100, 920)
_WCS = (540, 550, 560, 570, 580, 590, 591, 592, 593)


class _Sym:
    """The unknown length of tool ``n`` (equal only to itself)."""

    __slots__ = ("tool",)

    def __init__(self, tool: int):
        self.tool = tool

    def __eq__(self, other):
        return isinstance(other, _Sym) and other.tool == self.tool

    def __hash__(self):
        return hash(("tool", self.tool))


class _Interpreter:
    """LinuxCNC's state over a program, one line at a time (`read_program`)."""

    def __init__(self, machine: Machine, tool_lengths: dict | None):
        self.machine = machine
        self.tcp_codes = {int(machine.tcp_on[1:]): True, int(machine.tcp_off[1:]): False}
        self.table = {int(k): float(v) for k, v in (tool_lengths or {}).items()}
        for k, v in self.table.items():
            if not math.isfinite(v):
                raise InputError(f"tool {k}: length {v} is not finite")
        self.numbered: dict[int, float] = {}
        self.named: dict[str, float] = {}
        self.units = 1.0
        self.incremental = False
        self.inverse = False
        self.f = 0.0
        self.motion = None  # G80
        self.tcp = False
        self.g5x = [[0.0] * 5 for _ in range(9)]
        self.active = 0
        self.g92 = [0.0] * 5
        self.g92_saved = [0.0] * 5
        self.loaded = 0
        self.selected = 0
        self.tlo: float | _Sym = 0.0
        self.tlo_line = 0
        self.pos = [0.0] * 5  # program position: mm and degrees
        self.z_known = True
        self.spindle = "off"
        self.mist = self.flood = False
        self.blocks = _Blocks()
        self.end_code = None

    # ---- helpers

    def coolant(self) -> str:
        on = [c for c, f in (("M7", self.mist), ("M8", self.flood)) if f]
        return " ".join(on) or "off"

    def _length(self, tool: int) -> float | _Sym:
        if tool == 0:
            return 0.0
        return self.table.get(tool, _Sym(tool))

    def _delta(self) -> float | None:
        """Offset in force − length of the loaded tool (None: not known)."""
        length = self._length(self.loaded)
        if isinstance(self.tlo, _Sym) or isinstance(length, _Sym):
            return 0.0 if self.tlo == length else None
        return self.tlo - length

    def _scale(self, k: int) -> float:
        return self.units if k < 3 else 1.0

    def _axis_values(self, words) -> dict[int, float]:
        """{axis index: value in mm or degrees} of the line's axis words."""
        return {k: words[a][0] * self._scale(k) for k, a in enumerate(_AXES) if a in words}

    def _offset(self, k: int) -> float:
        return self.g5x[self.active][k] + self.g92[k]

    def _shift(self, k: int, old: float, new: float) -> None:
        """An offset of axis k changes from old to new: the program position moves by old − new."""
        self.pos[k] = self.pos[k] + old - new

    def _need_z(self, what: str) -> None:
        if not self.z_known:
            raise _Refused(self._z_unknown(what))

    def _z_unknown(self, what: str) -> str:
        return (
            f"{what} needs the Z position, unknown since line {self.tlo_line} changed the tool "
            "length offset to a length that is not known (set it with G10 L1, or name Z in "
            "G90 first)"
        )

    # ---- one line

    def line(self, number: int, parsed: _Line) -> None:
        words = parsed.words
        groups: dict[int, int] = {}
        for code, _text in parsed.gcodes:
            if code not in _G_GROUP:
                reason = _G_REFUSED.get(code)
                name = _gname(code)
                if reason is None:
                    raise _Refused(f"{name} is not in the G-code subset verify reads")
                raise _Refused(f"{name} is not supported ({reason})")
            group = _G_GROUP[code]
            if group in groups:
                raise _Refused(
                    f"{_gname(groups[group])} and {_gname(code)} are in the same modal group"
                )
            groups[group] = code
        parsed.refuse_unknown()
        mgroups: dict[int, int] = {}
        for code, _text in parsed.mcodes:
            if code in self.tcp_codes:
                group = 10
            elif code in _M_GROUP:
                group = _M_GROUP[code]
            else:
                raise _Refused(f"M{code} is not in the M-code subset verify reads")
            if group in mgroups:
                raise _Refused(f"M{mgroups[group]} and M{code} are in the same modal group")
            mgroups[group] = code
        g0 = groups.get(0)
        axis = [a for a in _AXES if a in words]
        # word usage (LinuxCNC refuses a word no code of the line uses)
        if "h" in words and groups.get(8) != 430:
            raise _Refused("H word without G43")
        if g0 == 100:
            if "l" not in words or "p" not in words:
                raise _Refused("G10 needs L and P words")
        elif "l" in words:
            raise _Refused("L word without G10")
        if "p" in words and g0 != 100 and groups.get(13) != 640:
            raise _Refused("P word without G10 or G64")
        if "q" in words and groups.get(13) != 640:
            raise _Refused("Q word without G64")
        if axis and g0 in _AXIS_USERS and 1 in groups:
            raise _Refused(f"{_gname(g0)} and {_gname(groups[1])} both use the axis words")
        if g0 == 920 and not axis:
            raise _Refused("G92 without axis words")
        motion = groups.get(1, self.motion)
        if axis and g0 not in _AXIS_USERS:
            if groups.get(1) == 800:
                raise _Refused("axis words with G80")
            if motion in (None, 800):
                raise _Refused("axis words without a motion mode (G0 or G1)")

        # LinuxCNC's order of execution
        if 5 in groups:  # feed mode; G93 and G94 both clear the feed rate
            self.inverse = groups[5] == 930
            self.f = 0.0
        if "f" in words:
            f = words["f"][0]
            if f < 0.0:
                raise _Refused("negative F word")
            self.f = f
        if "s" in words and words["s"][0] < 0.0:
            raise _Refused("negative S word")
        if "t" in words:
            t = words["t"][0]
            if t < 0.0 or abs(t - round(t)) > 1e-6:
                raise _Refused(f"T{t:g} is not a tool number")
            self.selected = int(round(t))
        if mgroups.get(6) == 6:
            self.loaded = self.selected
            self.spindle = "off"  # the tool change stops the spindle
        if 7 in mgroups:
            self.spindle = {3: "M3", 4: "M4", 5: "off"}[mgroups[7]]
        if 8 in mgroups:
            c = mgroups[8]
            if c == 7:
                self.mist = True
            elif c == 8:
                self.flood = True
            else:
                self.mist = self.flood = False
        if 10 in mgroups:
            self.tcp = self.tcp_codes[mgroups[10]]
        if 6 in groups:
            self.units = INCH if groups[6] == 200 else 1.0
        if 8 in groups:
            self._tool_offset(number, groups[8], words)
        if 12 in groups:
            new = _WCS.index(groups[12])
            for k in range(5):
                self._shift(k, self.g5x[self.active][k], self.g5x[new][k])
            self.active = new
        if 3 in groups:
            self.incremental = groups[3] == 910
        if g0 == 100:
            self._g10(words)
        elif g0 is not None:
            self._g92(g0, words)
        if 1 in groups:
            self.motion = groups[1]
        if axis and g0 not in _AXIS_USERS:
            self._move(number, words)
        if 4 in mgroups:
            self.end_code = f"M{mgroups[4]}"
            self.spindle = "off"
            self.mist = self.flood = False

    def _tool_offset(self, number: int, code: int, words) -> None:
        if code == 490:
            new: float | _Sym = 0.0
        else:
            if "h" in words:
                h = words["h"][0]
                if h < 0.0 or abs(h - round(h)) > 1e-6:
                    raise _Refused(f"H{h:g} is not a tool number")
                tool = int(round(h))
            else:
                tool = self.loaded
            new = self._length(tool)
        old = self.tlo
        if isinstance(old, _Sym) or isinstance(new, _Sym):
            if old != new:
                self.z_known = False
                self.tlo_line = number
        else:
            self._shift(2, old, new)
        self.tlo = new

    def _g10(self, words) -> None:
        level, p = words["l"][0], words["p"][0]
        if abs(p - round(p)) > 1e-6:
            raise _Refused(f"G10: P{p:g} is not an integer")
        p = int(round(p))
        values = self._axis_values(words)
        if level == 1:
            if p < 1:
                raise _Refused(f"G10 L1: P{p} is not a tool number")
            if set(values) - {2}:
                raise _Refused("G10 L1: only Z (the tool length) is read")
            if 2 in values:
                self.table[p] = values[2]
            return
        if level not in (2, 20):
            raise _Refused(f"G10 L{level:g} is not supported (L1, L2 and L20 are)")
        if not 0 <= p <= 9:
            raise _Refused(f"G10 L{level:g}: P{p} is out of range (0-9)")
        system = self.active if p == 0 else p - 1
        for k, v in values.items():
            if level == 20:  # the current position gets coordinate v
                if k == 2:
                    self._need_z("G10 L20 Z")
                new = self.pos[k] + self.g5x[self.active][k] - v
            else:
                new = v
            if system == self.active:
                self._shift(k, self.g5x[system][k], new)
            self.g5x[system][k] = new

    def _g92(self, code: int, words) -> None:
        if code == 920:
            for k, v in self._axis_values(words).items():
                if k == 2:
                    self._need_z("G92 Z")
                new = self.pos[k] + self.g92[k] - v
                self.pos[k] = v
                self.g92[k] = new
            self.g92_saved = list(self.g92)
            return
        target = list(self.g92_saved) if code == 923 else [0.0] * 5
        for k in range(5):
            self._shift(k, self.g92[k], target[k])
        self.g92 = target
        if code == 921:
            self.g92_saved = [0.0] * 5

    def _move(self, number: int, words) -> None:
        kind = 0 if self.motion == 0 else 1
        pos = self.pos
        old = list(pos)
        for k, a in enumerate(_AXES):
            if a in words:
                v = words[a][0] * self.units if k < 3 else words[a][0]
                if self.incremental:
                    pos[k] = pos[k] + v
                else:
                    pos[k] = v
                    if k == 2:
                        self.z_known = True
        if not self.z_known:
            raise _Refused(self._z_unknown(f"the move to line {number}"))
        delta = self._delta()
        if delta is None:
            raise _Refused(
                f"the tool tip is unknown: tool {self.loaded} is loaded and the tool length "
                "offset in force is not its length, which is not known (set it with G10 L1 "
                f"P{self.loaded} Z…, or apply it with G43)"
            )
        if self.tcp and delta != 0.0:
            raise _Refused(
                "a TCP move with a tool length offset that is not the loaded tool's length"
            )
        if kind == 1:
            if self.inverse:
                if "f" not in words:
                    raise _Refused("G1 without an F word in inverse time (G93)")
                feed = self.f
            else:
                if not self.f > 0.0:
                    raise _Refused("G1 with zero feed rate (no F word in force)")
                moved = any(abs(self.pos[k] - old[k]) > 1e-7 * self.units for k in range(3))
                feed = self.f * self.units if (moved and self.units != 1.0) else self.f
        else:
            feed = math.nan
        g5x, g92 = self.g5x[self.active], self.g92
        point = [(pos[k] + g5x[k]) + g92[k] for k in range(5)]
        if delta != 0.0:
            point[2] = point[2] + delta
        words5 = [pos[0], pos[1], pos[2], math.radians(pos[3]), math.radians(pos[4])]
        point[3] = math.radians(point[3])
        point[4] = math.radians(point[4])
        self.blocks.add(kind, self.tcp, words5, point, feed, self.inverse, number)


def read_program(
    text: str,
    machine: Machine,
    tool_lengths: dict[int, float] | None = None,
    *,
    origin=None,
    path=None,
) -> ProgramMoves:
    """Interpret a program with LinuxCNC's semantics (the subset in the module docstring).

    Parameters
    ----------
    text : str, the program
    machine : Machine (its TCP switch codes)
    tool_lengths : {tool number: length, mm}, optional; ``G10 L1`` in the
        program sets or overrides lengths
    origin : (3,) float, mm, W; None reads the program's ``(PART_ORIGIN …)`` line
    path : the program file, for messages

    Returns
    -------
    ProgramMoves, with ``end`` saying how (and whether) the program ends

    Raises
    ------
    InputError
        ``"<path>: line <n>: <word>: <problem>"`` for the first line outside the
        subset or one LinuxCNC rejects (exit 2); no PART_ORIGIN line when
        ``origin`` is None.
    """
    if origin is None:
        origin = part_origin_of(text)
    interp = _Interpreter(machine, tool_lengths)
    delimited = False
    seen = False
    last = 0
    end = None
    for number, raw in enumerate(text.splitlines(), start=1):
        try:
            body = _clean(raw)
            if not body.replace("\x00", ""):
                continue
            if body == "%":
                if not seen:
                    delimited = seen = True
                    continue
                if delimited:
                    end = ProgramEnd("%", number, interp.spindle, interp.coolant())
                    break
                raise _Refused("'%' is allowed only as the first line and the last")
            seen = True
            last = number
            parsed = _Line(body, interp.numbered, interp.named).parse()
            interp.line(number, parsed)
        except _Refused as exc:
            raise InputError(str(exc), path, f"line {number}") from None
        for key, value in parsed.assign:
            if isinstance(key, tuple):
                interp.named[key[1]] = value
            else:
                interp.numbered[key] = value
        if interp.end_code is not None:
            end = ProgramEnd(interp.end_code, number, interp.spindle, interp.coolant())
            break
    if end is None:
        end = ProgramEnd(None, last, interp.spindle, interp.coolant())
    return interp.blocks.assemble(machine, origin, end)


# --------------------------------------------------------------------------
# LinuxCNC's rs274


class Rs274Error(SculptcamError):
    """`rs274 -g` rejected a program (its message and offending line)."""


_STUB = """o<{name}>sub
(MSG,{code})
o<{name}>endsub
M2
"""


def write_stub_ini(folder, machine: Machine) -> Path:
    """An INI whose remaps of the TCP switch M-codes only print a marker (``MESSAGE("M428")``)."""
    folder = Path(folder)
    subs = folder / "subs"
    subs.mkdir(parents=True, exist_ok=True)
    lines = ["[RS274NGC]", f"SUBROUTINE_PATH = {subs}"]
    for code in (machine.tcp_on, machine.tcp_off):
        name = f"{code.lower()}stub"
        (subs / f"{name}.ngc").write_text(_STUB.format(name=name, code=code))
        lines.append(f"REMAP = {code} modalgroup=10 ngc={name}")
    lines += ["", "[TRAJ]", "LINEAR_UNITS = mm", "ANGULAR_UNITS = deg", ""]
    ini = folder / "stub.ini"
    ini.write_text("\n".join(lines))
    return ini


def run_rs274(program, machine: Machine, ini=None, timeout: float = 120.0) -> str:
    """Run ``rs274 -g`` on a program file; its canonical-call output.

    Parameters
    ----------
    program : path of the .ngc file
    ini : INI with the stub remaps; None writes one for ``machine`` in a temp folder

    Raises
    ------
    FileNotFoundError
        When ``rs274`` is not installed (Debian package linuxcnc-uspace).
    Rs274Error
        When the interpreter rejects the program (non-zero exit).
    """
    exe = shutil.which("rs274")
    if exe is None:
        raise FileNotFoundError("rs274 not found: install linuxcnc-uspace")
    with tempfile.TemporaryDirectory(prefix="sculptcam-rs274-") as tmp:
        ini_path = Path(ini) if ini is not None else write_stub_ini(tmp, machine)
        p = subprocess.run(
            [exe, "-g", "-i", str(ini_path), str(Path(program).resolve())],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=ini_path.parent,  # the INI's SUBROUTINE_PATH is relative to the working folder
            stdin=subprocess.DEVNULL,
        )
    if p.returncode != 0:
        # stderr: "executing", the message, the offending line: one line of its own
        said = [t.strip() for t in p.stderr.splitlines() if t.strip() and t.strip() != "executing"]
        where = f" (at '{said[-1]}')" if len(said) > 1 else ""
        raise Rs274Error(f"rs274 exit {p.returncode}: {'; '.join(said[:-1] or said)}{where}")
    return p.stdout


#: a canonical call: its number, the block's N word (dots when it has none), the call
_CALL = re.compile(r"^\s*(\d+)\s+N(?:\.+|\d+)\s*([A-Z][A-Z_0-9]*)\((.*)\)\s*$")
_CALL_START = re.compile(r"^\s*\d+\s+N")
#: canonical calls that neither move the tool nor change how a move maps
_QUIET_CALLS = frozenset(
    {
        "ON_RESET",
        "SET_FEED_REFERENCE",
        "SET_FEED_MODE",
        "SELECT_PLANE",
        "SET_MOTION_CONTROL_MODE",
        "SET_NAIVECAM_TOLERANCE",
        "SET_SPINDLE_MODE",
        "SET_SPINDLE_SPEED",
        "SELECT_TOOL",
        "START_CHANGE",
        "ENABLE_FEED_OVERRIDE",
        "ENABLE_SPEED_OVERRIDE",
        "DISABLE_FEED_OVERRIDE",
        "DISABLE_SPEED_OVERRIDE",
    }
)
#: |offset in force − tool length| below this is the tool's own offset (mm): the
#: tool table prints inches with 4 decimals
_RS274_LENGTH_TOL = 0.003


def _rs274_feed(rate: float, inverse: bool, scale: float, moved, feed: bool) -> float:
    """The F of a move from rs274's printed rate (``ProgramMoves.feed``: 1/min or mm/min).

    rs274 prints a G94 rate in the units in force (per minute, degrees for a move
    of A and C only) and a G93 rate as ``max(0.1, length × F)`` with LinuxCNC's
    length (the X Y Z travel in program units when any moves by more than 1e-7,
    else the A C travel): the inverse time of the move as the controller runs it
    is that rate over the length.
    """
    if not feed:
        return math.nan
    linear = max(moved[:3]) > 1e-7
    if inverse:
        length = math.hypot(*moved[:3]) if linear else math.hypot(moved[3], moved[4])
        return rate / length if length > 0.0 else rate
    return rate * scale if linear else rate


def parse_rs274(output: str, machine: Machine, part_origin) -> ProgramMoves:
    """Motion blocks from rs274's canonical calls (angles printed in degrees).

    Positions and offsets are printed in the units in force (``USE_LENGTH_UNITS``)
    and scaled to mm here; the joints are the program position plus the G5X and
    G92 offsets plus (tool length offset − loaded tool's length). rs274 does not
    print which tool a ``G43`` applied, so a loaded tool whose length it never
    printed (``SET_TOOL_TABLE_ENTRY``) is taken to carry its own offset; with no
    offset in force it is refused.

    Raises
    ------
    InputError
        For a canonical call it cannot map (``ARC_FEED``, probing, a B axis,
        rotated coordinates, tool offsets in X or Y), naming the call number.
    """
    scale = 1.0
    g5x = [0.0] * 5
    g92 = [0.0] * 5
    tcp, inv, rate = False, False, math.nan
    table: dict[int, float] = {}
    loaded, tlo = 0, 0.0
    spindle, mist, flood = "off", False, False
    end_code, end_line = None, 0
    last = [0.0] * 5  # the machine position (mm, degrees) before the next move
    out = _Blocks()

    def refuse(number, problem):
        return InputError(problem, None, f"rs274 call {number}")

    def numbers(args, number):
        try:
            return [float(x) for x in args.replace(",", " ").split()]
        except ValueError:
            raise refuse(number, f"cannot read the arguments {args!r}") from None

    for raw in output.splitlines():
        m = _CALL.match(raw)
        if m is None:
            if _CALL_START.match(raw):
                raise InputError(f"cannot read rs274's output line {raw.strip()!r}")
            continue
        number, name, args = int(m.group(1)), m.group(2), m.group(3)
        end_line = number
        if name in _QUIET_CALLS:
            continue
        if name == "COMMENT":
            if "feed mode set to inverse time" in args:
                inv = True
            elif "feed mode set to units per minute" in args:
                inv = False
        elif name == "PALLET_SHUTTLE":  # M30 prints it before PROGRAM_END
            end_code = "M30"
        elif name == "USE_LENGTH_UNITS":
            if "INCHES" in args:
                scale = INCH
            elif "MM" in args:
                scale = 1.0
            else:
                raise refuse(number, f"length units {args} are not supported")
        elif name == "SET_G5X_OFFSET":
            v = numbers(args, number)
            g5x = [v[1] * scale, v[2] * scale, v[3] * scale, v[4], v[6]]
            if v[5] != 0.0:
                raise refuse(number, "a B offset: the machine has no B axis")
        elif name == "SET_G92_OFFSET":
            v = numbers(args, number)
            g92 = [v[0] * scale, v[1] * scale, v[2] * scale, v[3], v[5]]
            if v[4] != 0.0:
                raise refuse(number, "a B offset: the machine has no B axis")
        elif name == "SET_XY_ROTATION":
            if numbers(args, number)[0] != 0.0:
                raise refuse(number, "rotated coordinate systems are not supported")
        elif name == "SET_TOOL_TABLE_ENTRY":
            v = numbers(args, number)
            table[int(v[1])] = v[4] * INCH  # the table prints inches
        elif name in ("CHANGE_TOOL", "CHANGE_TOOL_NUMBER"):
            loaded = int(numbers(args, number)[0])
            spindle = "off" if name == "CHANGE_TOOL" else spindle
        elif name == "USE_TOOL_LENGTH_OFFSET":
            v = numbers(args, number)
            if v[0] != 0.0 or v[1] != 0.0:
                raise refuse(number, "tool length offsets in X or Y are not supported")
            tlo = v[2] * scale
        elif name == "MESSAGE":
            text = args.strip('"')
            if text == machine.tcp_on:
                tcp = True
            elif text == machine.tcp_off:
                tcp = False
        elif name == "SET_FEED_RATE":
            rate = numbers(args, number)[0]
        elif name == "START_SPINDLE_CLOCKWISE":
            spindle = "M3"
        elif name == "START_SPINDLE_COUNTERCLOCKWISE":
            spindle = "M4"
        elif name == "STOP_SPINDLE_TURNING":
            spindle = "off"
        elif name in ("FLOOD_ON", "FLOOD_OFF"):
            flood = name == "FLOOD_ON"
        elif name in ("MIST_ON", "MIST_OFF"):
            mist = name == "MIST_ON"
        elif name == "PROGRAM_END":
            end_code = end_code or "M2"
            spindle, mist, flood = "off", False, False
            break
        elif name == "FINISH":
            end_code = "%"
            break
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            v = numbers(args, number)
            if len(v) != 6:
                raise refuse(number, f"{name} with {len(v)} coordinates (expected 6)")
            x, y, z, a, b, c = v
            if b != 0.0:
                raise refuse(number, "a B axis move: the machine has no B axis")
            length = table.get(loaded, 0.0 if loaded == 0 else None)
            if length is None:
                if tlo == 0.0:
                    raise refuse(
                        number,
                        f"the tool tip is unknown: tool {loaded} is loaded without a tool "
                        "length offset and rs274 never printed its length",
                    )
                delta = 0.0
            else:
                delta = tlo - length
                if abs(delta) < _RS274_LENGTH_TOL:
                    delta = 0.0
            if tcp and delta != 0.0:
                raise refuse(
                    number, "a TCP move with a tool length offset that is not the tool's length"
                )
            feed = name == "STRAIGHT_FEED"
            # rs274 prints program coordinates in the units in force
            p = [x * scale, y * scale, z * scale, a, c]
            point = [(p[k] + g5x[k]) + g92[k] for k in range(5)]
            gauge = [point[0], point[1], point[2] + tlo, point[3], point[4]]
            moved = [abs(gauge[k] - last[k]) / (scale if k < 3 else 1.0) for k in range(5)]
            last = gauge
            point[2] = point[2] + delta
            point[3], point[4] = math.radians(point[3]), math.radians(point[4])
            words = [p[0], p[1], p[2], math.radians(a), math.radians(c)]
            out.add(
                int(feed),
                tcp,
                words,
                point,
                _rs274_feed(rate, inv, scale, moved, feed),
                inv,
                number,
            )
        else:
            raise refuse(number, f"{name} cannot be verified (only straight moves can)")
    coolant = " ".join(c for c, f in (("M7", mist), ("M8", flood)) if f) or "off"
    end = ProgramEnd(end_code, end_line, spindle, coolant)
    return out.assemble(machine, part_origin, end)
