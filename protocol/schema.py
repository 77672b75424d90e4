"""Protobuf message classes for `rcrs.proto`, built at runtime from the `.proto` text itself.

No `protoc` and no generated module: a small reader for the proto3 subset the schema uses (messages,
nested messages, scalar/message fields, `repeated`, `map<,>`, `oneof`) turns `rcrs.proto` into a
`FileDescriptorProto`, which goes into a private `DescriptorPool` (so it cannot clash with another copy
of the kernel's schema in the default pool). Works with the protobuf runtimes 5.26–7.x.
"""

from __future__ import annotations

import re
from importlib import resources

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PROTO_FILE = "rcrs.proto"

_F = descriptor_pb2.FieldDescriptorProto
_SCALARS = {
    "int32": _F.TYPE_INT32, "int64": _F.TYPE_INT64, "uint32": _F.TYPE_UINT32, "uint64": _F.TYPE_UINT64,
    "sint32": _F.TYPE_SINT32, "sint64": _F.TYPE_SINT64, "bool": _F.TYPE_BOOL, "double": _F.TYPE_DOUBLE,
    "float": _F.TYPE_FLOAT, "string": _F.TYPE_STRING, "bytes": _F.TYPE_BYTES,
}
_TOKEN = re.compile(r"\s*(?:(//[^\n]*)|([A-Za-z_][\w.]*)|(\d+)|(\"[^\"]*\")|(.))", re.S)


class SchemaSyntaxError(ValueError):
    """`rcrs.proto` uses something this reader does not understand (a bug in the shipped schema)."""


def _tokens(text: str) -> list[str]:
    out = []
    for m in _TOKEN.finditer(text):
        if m.group(1):
            continue
        tok = m.group(2) or m.group(3) or m.group(4) or m.group(5)
        if tok and not tok.isspace():
            out.append(tok)
    return out


class _Reader:
    def __init__(self, tokens: list[str]) -> None:
        self.toks = tokens
        self.i = 0

    def peek(self) -> str | None:
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self, expect: str | None = None) -> str:
        if self.i >= len(self.toks):
            raise SchemaSyntaxError(f"unexpected end of {PROTO_FILE}")
        tok = self.toks[self.i]
        if expect is not None and tok != expect:
            raise SchemaSyntaxError(f"{PROTO_FILE}: expected {expect!r}, got {tok!r}")
        self.i += 1
        return tok


def _type_ref(field: descriptor_pb2.FieldDescriptorProto, type_name: str) -> None:
    if type_name in _SCALARS:
        field.type = _SCALARS[type_name]
    else:  # resolved against the enclosing scopes by the pool; keep relative
        field.type = _F.TYPE_MESSAGE
        field.type_name = type_name


def _camel(name: str) -> str:
    return name[:1].upper() + re.sub(r"_(\w)", lambda m: m.group(1).upper(), name[1:])


def _read_message(r: _Reader, msg: descriptor_pb2.DescriptorProto, scope: str) -> None:
    msg.name = r.take()
    full = f"{scope}.{msg.name}"
    r.take("{")
    oneof_index: int | None = None
    while True:
        tok = r.take()
        if tok == "}":
            if oneof_index is not None:
                oneof_index = None
                continue
            return
        if tok == "message":
            _read_message(r, msg.nested_type.add(), full)
            continue
        if tok == "oneof":
            msg.oneof_decl.add().name = r.take()
            oneof_index = len(msg.oneof_decl) - 1
            r.take("{")
            continue
        field = msg.field.add()
        field.label = _F.LABEL_OPTIONAL
        if tok == "repeated":
            field.label = _F.LABEL_REPEATED
            tok = r.take()
        if tok == "map":
            r.take("<")
            key_type = r.take()
            r.take(",")
            value_type = r.take()
            r.take(">")
            field.name = r.take()
            entry = msg.nested_type.add()
            entry.name = _camel(field.name) + "Entry"
            entry.options.map_entry = True
            for number, (fname, ftype) in enumerate((("key", key_type), ("value", value_type)), start=1):
                f = entry.field.add()
                f.name, f.number, f.label = fname, number, _F.LABEL_OPTIONAL
                _type_ref(f, ftype)
                if f.type == _F.TYPE_MESSAGE:
                    f.type_name = "." + ftype
            field.label = _F.LABEL_REPEATED
            field.type = _F.TYPE_MESSAGE
            field.type_name = f"{full}.{entry.name}"
        else:
            _type_ref(field, tok)
            field.name = r.take()
        r.take("=")
        field.number = int(r.take())
        r.take(";")
        field.json_name = field.name
        if oneof_index is not None:
            field.oneof_index = oneof_index


def parse_proto(text: str, name: str = PROTO_FILE) -> descriptor_pb2.FileDescriptorProto:
    """The `FileDescriptorProto` of a proto3 file without package (the subset `rcrs.proto` uses)."""
    r = _Reader(_tokens(text))
    fdp = descriptor_pb2.FileDescriptorProto(name=name, syntax="proto3")
    r.take("syntax")
    r.take("=")
    if r.take() != '"proto3"':
        raise SchemaSyntaxError(f"{name}: only proto3 is supported")
    r.take(";")
    while r.peek() is not None:
        r.take("message")
        _read_message(r, fdp.message_type.add(), "")
    # Message-typed fields name other top-level messages; make the references absolute.
    top = {m.name for m in fdp.message_type}

    def fix(msg: descriptor_pb2.DescriptorProto, scope: str) -> None:
        nested = {n.name for n in msg.nested_type}
        for f in msg.field:
            if f.type == _F.TYPE_MESSAGE and not f.type_name.startswith("."):
                if f.type_name in nested:
                    f.type_name = f".{scope}.{msg.name}.{f.type_name}".replace("..", ".")
                elif f.type_name.split(".")[0] in top:
                    f.type_name = "." + f.type_name
                else:
                    raise SchemaSyntaxError(f"{name}: unknown type {f.type_name!r} in {msg.name}")
        for n in msg.nested_type:
            fix(n, f"{scope}.{msg.name}")

    for m in fdp.message_type:
        fix(m, "")
    return fdp


def load_file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    text = resources.files(__package__).joinpath(PROTO_FILE).read_text(encoding="utf-8")
    return parse_proto(text)


def build_classes(fdp: descriptor_pb2.FileDescriptorProto) -> dict[str, type]:
    """Message classes by full name (``"MessageProto"``, ``"ChangeSetProto.EntityChangeProto"``, …)."""
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    file_desc = pool.FindFileByName(fdp.name)
    classes: dict[str, type] = {}

    def walk(desc) -> None:  # noqa: ANN001 - protobuf Descriptor
        classes[desc.full_name] = message_factory.GetMessageClass(desc)
        for nested in desc.nested_types:
            walk(nested)

    for desc in file_desc.message_types_by_name.values():
        walk(desc)
    return classes


FILE_DESCRIPTOR = load_file_descriptor()
CLASSES = build_classes(FILE_DESCRIPTOR)

MessageProto = CLASSES["MessageProto"]
MessageListProto = CLASSES["MessageListProto"]
MessageComponentProto = CLASSES["MessageComponentProto"]
StrListProto = CLASSES["StrListProto"]
IntListProto = CLASSES["IntListProto"]
FloatListProto = CLASSES["FloatListProto"]
IntMatrixProto = CLASSES["IntMatrixProto"]
ValueProto = CLASSES["ValueProto"]
PropertyProto = CLASSES["PropertyProto"]
Point2DProto = CLASSES["Point2DProto"]
EntityProto = CLASSES["EntityProto"]
EntityListProto = CLASSES["EntityListProto"]
ConfigProto = CLASSES["ConfigProto"]
EdgeListProto = CLASSES["EdgeListProto"]
EdgeProto = CLASSES["EdgeProto"]
ChangeSetProto = CLASSES["ChangeSetProto"]
EntityChangeProto = CLASSES["ChangeSetProto.EntityChangeProto"]
