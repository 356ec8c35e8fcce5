"""CDR (XCDR1) encoding and decoding of ROS 2 messages in Python, for the nodes' hot path.

What rclpy does per message in C, a typed subscription pays for in Python: every nested message
of the received type is built through its generated ``__init__`` (an Odometry is 11 objects) and
a typed publish converts the Python object field by field. For the few message types the nodes
exchange every control period, this module compiles, once per type, a decoder from the
serialized bytes (a raw subscription's ``bytes``) to a light *view* object with the same
attribute names as the message (``view.header.stamp.sec``, ``view.pose.pose.position.x``,
``view.name``), and an encoder from any object with those attributes (a view, or the generated
message itself) to the bytes a raw ``publish`` accepts. The wire format is unchanged: the same
standard messages, serialized as rmw_fastrtps serializes them (plain CDR, little-endian
encapsulation 0x0001; big-endian input is decoded too); tests compare both directions with
rclpy.serialization on every type used.

Layout rules implemented (OMG CDR, XCDR1 as used by ROS 2): after the 4-byte encapsulation
header, every primitive is aligned to its size (8 for float64) relative to the start of the data;
a string is a uint32 length including the terminating NUL, then its bytes; a sequence is a
uint32 count, then its elements; a fixed array has no count; nested messages are their fields
in order. Supported field types: bool, int8..int64, uint8..uint64, float32/64, string, fixed
arrays and (bounded or unbounded) sequences of those, nested messages (not inside arrays or
sequences). Views hold fixed arrays and sequences as tuples/lists.

For the messages a node sends or takes every period, :class:`Template` goes further: with the
strings and sequence lengths fixed (a node's frame and joint names), every field has a static
offset, and the message is packed (or read back, constants compared) with one ``struct`` call.

Fields are read from the generated message class (``get_fields_and_field_types``); this module
imports message packages but not rclpy.
"""

from __future__ import annotations

import importlib
import re
import struct
from typing import Any, Sequence

__all__ = ['CdrError', 'Codec', 'Template', 'View', 'codec_for', 'readable', 'try_encode']

_PRIM = {
    'boolean': '?', 'bool': '?', 'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H',
    'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q', 'float': 'f', 'double': 'd',
    'float32': 'f', 'float64': 'd',
}
_ARRAY = re.compile(r'^(.+)\[(\d+)\]$')
_SEQ = re.compile(r'^sequence<([^,>]+)(?:, *\d+)?>$')
_HEADER_LE = b'\x00\x01\x00\x00'


class CdrError(ValueError):
    """Bytes that are not a valid serialization of the type, or a value that cannot be encoded."""


def _message_class(type_name: str) -> type:
    pkg, _, name = type_name.partition('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class View:
    """Base of the generated view classes: attribute access, equality, a readable repr.

    :cvar msg_class: the message class the view stands for
    """

    __slots__ = ()
    msg_class: type = type(None)

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and all(
            getattr(self, f) == getattr(other, f) for f in self.__slots__)

    def __repr__(self) -> str:
        inner = ', '.join(f'{f}={getattr(self, f)!r}' for f in self.__slots__)
        return f'{type(self).__name__}({inner})'


_VIEWS: dict[type, type] = {}
"""View class of each message class (shared by the codecs of both byte orders)."""


class _Gen:
    """Emits the decoder and encoder source of one message type (all nested types inlined).

    Position bookkeeping: the generated code keeps a runtime offset ``o`` (absolute, into the
    buffer) and this generator a static offset ``off`` on top of it, plus ``known``: the
    alignment that (o - 4) is known to have. A primitive of size n with n <= known gets its
    padding statically; otherwise ``o`` is brought up to date and aligned at run time.
    """

    def __init__(self, endian: str) -> None:
        self.endian = endian
        self.dec: list[str] = []
        self.enc: list[str] = []
        self.consts: dict[str, Any] = {}
        self.views = _VIEWS
        self.off = 0
        self.known = 8              # o = 4 at the start: the data start is aligned to anything
        self.run: list[tuple[str, str, int]] = []   # (target/value expr, fmt char, offset)
        self.tmp = 0

    # ---------------------------------------------------------------- helpers
    def _name(self, prefix: str) -> str:
        self.tmp += 1
        return f'{prefix}{self.tmp}'

    def _struct(self, fmt: str) -> str:
        name = self._name('S')
        self.consts[name] = struct.Struct(self.endian + fmt)
        return name

    def _place(self, size: int) -> int:
        """Static offset where a primitive of this size goes (materialising o if needed)."""
        if size > self.known:
            self._runtime_step()
            self.dec.append(f'o += -(o - 4) % {size}')
            self.enc.append(f'out += ZERO[:-(len(out) - 4) % {size}]')
            self.known = size
        self.off += -self.off % size
        return self.off

    def _materialise(self) -> None:
        if self.off:
            self.dec.append(f'o += {self.off}')
            self.enc.append(f'# o += {self.off} (already in out)')
            self.off = 0

    def _flush(self) -> None:
        """Emit the pending run of primitives as one struct call each way."""
        if not self.run:
            return
        start = self.run[0][2]
        fmt, pos = '', start
        for _, ch, at in self.run:
            fmt += 'x' * (at - pos) + ch
            pos = at + struct.calcsize(ch)
        s = self._struct(fmt)
        targets = ', '.join(t for t, _, _ in self.run)
        self.dec.append(f'{targets}, = {s}.unpack_from(b, o + {start})')
        lead = start - self._emitted
        pad = f'ZERO[:{lead}] + ' if lead else ''
        self.enc.append(f'out += {pad}{s}.pack({targets})')
        self._emitted = pos
        self.run = []

    # the encoder writes sequentially: _emitted is the static offset written so far
    _emitted = 0

    def _sync_encoder(self) -> None:
        """Before a run-time step the encoder must have written up to ``off``."""
        if self.off > self._emitted:
            self.enc.append(f'out += ZERO[:{self.off - self._emitted}]')
        self._emitted = 0

    def _runtime_step(self) -> None:
        """Flush, bring o up to date: the next field starts at a run-time offset."""
        self._flush()
        self._sync_encoder()
        self._materialise()

    # ---------------------------------------------------------------- fields
    def message(self, cls: type, target: str) -> None:
        """Decode into the view expression `target`; encode from the object expression `target`
        (the same text names the view being built and the object being encoded)."""
        fields = cls.get_fields_and_field_types()
        view = self.views.get(cls)
        if view is None:
            view = type(f'{cls.__name__}View', (View,), {'__slots__': tuple(fields),
                                                          'msg_class': cls})
            self.views[cls] = view
        vname = self._name('V')
        self.consts[vname] = view
        self.dec.append(f'{target} = {vname}.__new__({vname})')
        for fname, ftype in fields.items():
            self.field(f'{target}.{fname}', ftype)

    def field(self, target: str, ftype: str) -> None:
        if ftype in _PRIM:
            ch = _PRIM[ftype]
            at = self._place(struct.calcsize(ch))
            self.run.append((target, ch, at))
            self.off = at + struct.calcsize(ch)
            return
        if ftype == 'string' or ftype.startswith('string<'):
            self._string(target)
            return
        m = _ARRAY.match(ftype)
        if m:
            elem, n = m.group(1), int(m.group(2))
            if elem not in _PRIM:
                raise NotImplementedError(f'array of {elem}')
            ch = _PRIM[elem]
            at = self._place(struct.calcsize(ch))
            self._flush()
            s = self._struct(f'{n}{ch}')
            self.dec.append(f'{target} = {s}.unpack_from(b, o + {at})')
            lead = at - self._emitted
            pad = f'ZERO[:{lead}] + ' if lead else ''
            self.enc.append(f'out += {pad}{s}.pack(*{target})')
            self.off = at + n * struct.calcsize(ch)
            self._emitted = self.off
            return
        m = _SEQ.match(ftype)
        if m:
            self._sequence(target, m.group(1))
            return
        if '/' in ftype:
            self.message(_message_class(ftype), target)
            return
        raise NotImplementedError(f'field type {ftype!r}')

    def _string(self, target: str) -> None:
        self._place(4)
        self._runtime_step()
        e = self.endian
        self.dec += [f"n, = unpack_from('{e}I', b, o)",
                     'if n == 0 or o + 4 + n > len(b) or b[o + 3 + n] != 0:',
                     "    raise CdrError(f'bad string at {o}')",
                     f"{target} = b[o + 4:o + 3 + n].decode('utf-8')",
                     'o += 4 + n']
        self.enc += [f"s_ = {target}.encode('utf-8') + b'\\x00'",
                     f"out += pack('{e}I', len(s_)) + s_"]
        self.known = 1

    def _sequence(self, target: str, elem: str) -> None:
        e = self.endian
        self._place(4)
        self._runtime_step()
        self.dec += [f"n, = unpack_from('{e}I', b, o)", 'o += 4']
        self.enc.append(f"out += pack('{e}I', len({target}))")
        if elem in _PRIM:
            ch = _PRIM[elem]
            size = struct.calcsize(ch)
            if size > 1:
                self.dec.append(f'if n: o += -(o - 4) % {size}')
                self.enc.append(f'if len({target}): out += ZERO[:-(len(out) - 4) % {size}]')
            self.dec += [f'if o + n * {size} > len(b):',
                         "    raise CdrError(f'sequence of {n} past the end')",
                         f"{target} = list(unpack_from(f'{e}{{n}}{ch}', b, o))",
                         f'o += n * {size}']
            self.enc.append(f"out += pack(f'{e}{{len({target})}}{ch}', *{target})")
        elif elem == 'string':
            self.dec += ['items = []', 'for _ in range(n):',
                         '    o += -(o - 4) % 4',
                         f"    k, = unpack_from('{e}I', b, o)",
                         '    if k == 0 or o + 4 + k > len(b) or b[o + 3 + k] != 0:',
                         "        raise CdrError(f'bad string at {o}')",
                         "    items.append(b[o + 4:o + 3 + k].decode('utf-8'))",
                         '    o += 4 + k',
                         f'{target} = items']
            self.enc += [f'for s_ in {target}:',
                         '    out += ZERO[:-(len(out) - 4) % 4]',
                         "    s_ = s_.encode('utf-8') + b'\\x00'",
                         f"    out += pack('{e}I', len(s_)) + s_"]
        else:
            raise NotImplementedError(f'sequence of {elem}')
        self.known = 1

    def finish(self) -> None:
        self._flush()
        self._sync_encoder()


class Codec:
    """Decoder and encoder of one message type (see the module doc).

    :param msg_class: a generated ROS message class, e.g. nav_msgs.msg.Odometry
    """

    def __init__(self, msg_class: type) -> None:
        self.msg_class = msg_class
        self._decoders: dict[str, Any] = {}
        self._encoders: dict[str, Any] = {}
        self.source: dict[str, str] = {}
        for tag, endian in (('le', '<'), ('be', '>')):
            gen = _Gen(endian)
            gen.message(msg_class, 'm')
            gen.finish()
            dec_src = 'def decode(b):\n    o = 4\n' + ''.join(
                f'    {line}\n' for line in gen.dec) + '    return m\n'
            ns: dict[str, Any] = {'unpack_from': struct.unpack_from, 'pack': struct.pack,
                                  'CdrError': CdrError, 'ZERO': bytes(8), **gen.consts}
            exec(compile(dec_src, f'<cdr decode {msg_class.__name__} {tag}>', 'exec'), ns)
            self._decoders[tag] = ns['decode']
            self.source[f'decode_{tag}'] = dec_src
            enc_src = ('def encode(m):\n    out = bytearray(HEADER)\n' + ''.join(
                f'    {line}\n' for line in gen.enc if not line.startswith('#'))
                + '    return bytes(out)\n')
            ns['HEADER'] = _HEADER_LE if tag == 'le' else b'\x00\x00\x00\x00'
            exec(compile(enc_src, f'<cdr encode {msg_class.__name__} {tag}>', 'exec'), ns)
            self._encoders[tag] = ns['encode']
            self.source[f'encode_{tag}'] = enc_src
        self.view = _VIEWS[msg_class]
        self._encode = self._encoders['le']

    def decode(self, data: bytes) -> Any:
        """Serialized message (a raw subscription's bytes) -> view with the message's fields.

        :raises CdrError: not a serialization of this type (too short, bad strings, unknown
            encapsulation)
        """
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise CdrError(f'{self.msg_class.__name__}: not a plain CDR encapsulation')
        try:
            return self._decoders['le' if data[1] == 1 else 'be'](data)
        except (struct.error, IndexError, UnicodeDecodeError) as err:
            raise CdrError(f'{self.msg_class.__name__}: {err}') from None

    def encode(self, msg: Any, big_endian: bool = False) -> bytes:
        """Object with the message's fields (a view or the message) -> serialized bytes.

        :param big_endian: big-endian encapsulation (what rmw sends is little-endian)
        :raises CdrError: a field of the wrong type or a fixed array of the wrong length
        """
        try:
            return self._encoders['be'](msg) if big_endian else self._encode(msg)
        except (struct.error, TypeError, AttributeError) as err:
            raise CdrError(f'{self.msg_class.__name__}: cannot encode: {err}') from None

    def new(self) -> Any:
        """A view with every field at the message's default (to fill in and encode)."""
        default = getattr(self, '_default', None)
        if default is None:
            default = self._default = self.encode(self.msg_class())
        return self.decode(default)


_CODECS: dict[type, Codec] = {}


def codec_for(msg_class: type) -> Codec:
    """The (cached) Codec of a message class."""
    codec = _CODECS.get(msg_class)
    if codec is None:
        codec = _CODECS[msg_class] = Codec(msg_class)
    return codec


_UNSUPPORTED: set[type] = set()


def try_encode(msg: Any) -> bytes | None:
    """Serialize a view or a generated message object with its type's codec; None for a type
    with a field kind this module does not handle (e.g. diagnostic_msgs' sequences of
    messages): publish the message object itself then.

    :raises CdrError: as Codec.encode
    """
    cls = msg.msg_class if isinstance(msg, View) else type(msg)
    codec = _CODECS.get(cls)
    if codec is None:
        if cls in _UNSUPPORTED or not hasattr(cls, 'get_fields_and_field_types'):
            return None          # not a message: the publisher refuses it
        try:
            codec = codec_for(cls)
        except NotImplementedError:
            _UNSUPPORTED.add(cls)
            return None
    return codec.encode(msg)


# ---------------------------------------------------------------- fixed-layout templates

class Template:
    """Encoder of one message type whose layout is fixed: every string, and the length of
    every sequence, is known in advance (a node's frame names, joint names, array sizes), so
    every field sits at a static offset and the whole message is one ``struct.Struct``.

    The bytes of everything that does not change (the encapsulation header, the strings, the
    padding, the fields left at a constant) are computed once; :meth:`pack` takes only the
    changing fields, in the order given, and packs them with the constant runs in one call.
    The output is the same CDR :class:`Codec` writes for a message with those values (the
    tests compare with rclpy.serialization).

    :param msg_class: a generated message class, e.g. sensor_msgs.msg.JointState
    :param fields: dotted paths of the changing fields, in :meth:`pack` order (primitives,
        fixed arrays and sequences of primitives; a nested message's primitives by their
        path, e.g. ``'header.stamp.sec'``); an array or sequence is passed as one iterable
    :param fixed: dotted path -> constant value (strings, sequences, numbers, arrays);
        every other field keeps the message's default
    :param lengths: dotted path of a changing sequence -> its fixed length
    :raises ValueError: a path that names no field, a sequence without a length, a kind of
        field this module does not encode (see the module doc)
    """

    def __init__(self, msg_class: type, fields: Sequence[str], fixed: dict | None = None,
                 lengths: dict | None = None) -> None:
        self.msg_class = msg_class
        self.fields = tuple(fields)
        self._fixed = dict(fixed or {})
        self._lengths = dict(lengths or {})
        self._vars = {f: i for i, f in enumerate(self.fields)}
        if len(self._vars) != len(self.fields):
            raise ValueError(f'{msg_class.__name__}: a field named twice in {self.fields}')
        self._seen: set[str] = set()
        self._fmt = ['<']
        self._args: list[str] = []
        self._slots: list[tuple[str, int]] = []    # ('C<k>' or 'v<i>', items in unpack)
        self._consts: dict[str, bytes] = {}
        self._const = bytearray(_HEADER_LE)
        self._off = 0
        self._walk(msg_class, msg_class(), '')
        unknown = (set(self._vars) | set(self._fixed) | set(self._lengths)) - self._seen
        if unknown:
            raise ValueError(f'{msg_class.__name__}: no field {sorted(unknown)}')
        self._flush()
        self.struct = struct.Struct(''.join(self._fmt))
        names = ', '.join(f'v{i}' for i in range(len(self.fields)))
        src = (f'def pack({names}):\n'
               f'    return S.pack({", ".join(self._args)})\n')
        ns: dict[str, Any] = {'S': self.struct, **self._consts}
        exec(compile(src, f'<cdr template {msg_class.__name__}>', 'exec'), ns)
        self._pack = ns['pack']
        self.source = src
        # the reader: one unpack, the constant runs compared, the changing fields picked out
        checks, picks, at = [], {}, 0
        for name, count in self._slots:
            if name.startswith('C'):
                checks.append(f't[{at}] != {name}')
                at += 1
            elif count:
                picks[name] = f't[{at}:{at + count}]'
                at += count
            else:
                picks[name] = f't[{at}]'
                at += 1
        out = ', '.join(picks[f'v{i}'] for i in range(len(self.fields)))
        src = (f'def unpack(b):\n'
               f'    if len(b) != {self.struct.size}:\n'
               f'        return None\n'
               f'    t = S.unpack(b)\n'
               f'    if {" or ".join(checks) or "False"}:\n'
               f'        return None\n'
               f'    return ({out}{"," if len(self.fields) == 1 else ""})\n')
        exec(compile(src, f'<cdr template reader {msg_class.__name__}>', 'exec'), ns)
        self.unpack = ns['unpack']
        self.unpack.__doc__ = (
            'Serialized bytes -> the values of :attr:`fields` (arrays and sequences as '
            'tuples), or None when the bytes do not have this layout and these constants '
            '(another length, other strings or constant fields, big-endian): decode those '
            'with :class:`Codec`.')

    def pack(self, *values: Any) -> bytes:
        """The serialized message with ``values`` for :attr:`fields` (in that order).

        :raises CdrError: a wrong number of values, of elements of an array or sequence, or
            a value the field's type cannot hold
        """
        try:
            return self._pack(*values)
        except (struct.error, TypeError) as err:
            raise CdrError(f'{self.msg_class.__name__}: cannot encode: {err}') from None

    # ------------------------------------------------------------ layout
    def _flush(self) -> None:
        if self._const:
            name = f'C{len(self._consts)}'
            self._consts[name] = bytes(self._const)
            self._fmt.append(f'{len(self._const)}s')
            self._args.append(name)
            self._slots.append((name, 1))
            self._const = bytearray()

    def _align(self, size: int) -> None:
        pad = -self._off % size
        self._const += bytes(pad)
        self._off += pad

    def _constant(self, fmt: str, *values: Any) -> None:
        data = struct.pack('<' + fmt, *values)
        self._const += data
        self._off += len(data)

    def _variable(self, path: str, fmt: str, size: int, splat: bool) -> None:
        self._flush()
        self._fmt.append(fmt)
        self._args.append(('*' if splat else '') + f'v{self._vars[path]}')
        self._slots.append((f'v{self._vars[path]}', int(fmt[:-1]) if splat else 0))
        self._off += size

    def _walk(self, cls: type, default: Any, prefix: str) -> None:
        for fname, ftype in cls.get_fields_and_field_types().items():
            path = prefix + fname
            value = getattr(default, fname)
            if '/' in ftype and '<' not in ftype and '[' not in ftype:
                self._seen.add(path)
                self._walk(_message_class(ftype), self._fixed.get(path, value), path + '.')
                continue
            self._field(path, ftype, self._fixed.get(path, value))

    def _field(self, path: str, ftype: str, value: Any) -> None:
        self._seen.add(path)
        variable = path in self._vars
        if ftype in _PRIM:
            ch = _PRIM[ftype]
            size = struct.calcsize(ch)
            self._align(size)
            if variable:
                self._variable(path, ch, size, False)
            else:
                self._constant(ch, value)
            return
        if ftype == 'string' or ftype.startswith('string<'):
            if variable:
                raise ValueError(f'{path}: a string must be fixed in a Template')
            raw = str(value).encode('utf-8') + b'\x00'
            self._align(4)
            self._constant('I', len(raw))
            self._const += raw
            self._off += len(raw)
            return
        m = _ARRAY.match(ftype)
        seq = _SEQ.match(ftype)
        if m and m.group(1) in _PRIM:
            elem, n = m.group(1), int(m.group(2))
        elif seq and seq.group(1) in _PRIM:
            elem = seq.group(1)
            if variable:
                if path not in self._lengths:
                    raise ValueError(f'{path}: a changing sequence needs its length')
                n = int(self._lengths[path])
            else:
                n = len(value)
            self._align(4)
            self._constant('I', n)
        elif seq and seq.group(1) == 'string' and not variable:
            self._align(4)
            self._constant('I', len(value))
            for item in value:
                self._field(path, 'string', item)
            return
        else:
            raise ValueError(f'{path}: field type {ftype!r} is not supported in a Template')
        ch = _PRIM[elem]
        size = struct.calcsize(ch)
        if n:
            self._align(size)
        if variable:
            self._variable(path, f'{n}{ch}', n * size, True)
        else:
            self._constant(f'{n}{ch}', *value)


def readable(msg_class: type, msg: Any) -> Any:
    """A message as a node published it -> something with the message's fields: a view of
    serialized bytes (:class:`Codec`), anything else unchanged (also bytes of a type this
    module does not decode). For tests and tools that look at what a node sent."""
    if not isinstance(msg, bytes):
        return msg
    try:
        return codec_for(msg_class).decode(msg)
    except NotImplementedError:
        return msg
